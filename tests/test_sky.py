"""Star tracks: the closed form against astropy, its derivatives against its positions, the zenith's azimuth rate
in closed form, slews within their limits, and bad input."""
import math
import socket

import numpy as np
import pytest

from adrc_mj.mount.sky import SIDEREAL_RATE, slew, track, track_astropy, track_closed_form

ARCSEC = math.pi / 180 / 3600
# (ra, dec, lat, lon, start): a star rising in the east, a transit 1 degree from the zenith, a southern target
CASES = {"rising": (83.63, 22.01, 37.2, -7.6, "2026-12-21T18:00:00Z"),
         "near zenith": (279.23, 39.78, 38.78, 20.0, "2026-07-15T21:30:00Z"),
         "south": (201.30, -11.16, -24.63, -70.40, "2027-03-10T04:00:00Z")}


@pytest.mark.parametrize("case", CASES)
def test_the_closed_form_is_within_an_arcminute_of_astropy(case):
    pytest.importorskip("astropy")
    ra, dec, lat, lon, start = CASES[case]
    a = track_closed_form(ra, dec, lat, lon, start, 600.0, dt=1.0)
    b = track_astropy(ra, dec, lat, lon, start, 600.0, dt=1.0)
    assert a.source == "closed form" and b.source == "astropy"
    daz = np.angle(np.exp(1j * (a.az - b.az)))  # the unwrapped azimuths may differ by whole turns
    on_sky = np.hypot(daz * np.cos(b.el), a.el - b.el) / ARCSEC
    assert on_sky.max() < 60.0  # measured: 25" rising, 16" near the zenith, 22" south
    # the rates on the sky to 0.01"/s (measured 0.0004-0.0017), 0.1"/s one degree from the zenith (measured 0.05),
    # where az' is 57 times the sidereal rate and amplifies the position's difference
    rate = np.hypot((a.az_dot - b.az_dot) * np.cos(b.el), a.el_dot - b.el_dot) / ARCSEC
    assert rate.max() < (0.1 if case == "near zenith" else 0.01)


def test_astropy_never_reaches_for_the_network(monkeypatch):
    pytest.importorskip("astropy")

    def refuse(*args, **kwargs):
        raise AssertionError("a network connection was attempted")
    monkeypatch.setattr(socket.socket, "connect", refuse)
    ra, dec, lat, lon, start = CASES["south"]
    assert np.isfinite(track_astropy(ra, dec, lat, lon, start, 30.0, dt=0.5).az).all()


def test_the_closed_forms_rates_are_its_positions_derivatives():
    ra, dec, lat, lon, start = CASES["near zenith"]
    tr = track_closed_form(ra, dec, lat, lon, start, 3600.0, dt=0.5)
    for pos, vel, acc in ((tr.az, tr.az_dot, tr.az_ddot), (tr.el, tr.el_dot, tr.el_ddot)):
        assert np.allclose(np.gradient(pos, 0.5)[2:-2], vel[2:-2], rtol=1e-4, atol=1e-10)
        assert np.allclose(np.gradient(vel, 0.5)[2:-2], acc[2:-2], rtol=1e-3, atol=1e-11)


def test_the_azimuth_rate_at_a_transit_one_degree_from_the_zenith():
    # at the meridian az' = Omega cos(dec) / sin(lat - dec): 57 times the sidereal rate one degree from the zenith
    lat, dec = 40.0, 39.0
    tr = track_closed_form(0.0, dec, lat, 0.0, "2000-01-01T12:00:00Z", 86400.0, dt=10.0)
    k = np.argmax(tr.el)
    assert tr.el[k] == pytest.approx(math.radians(89.0), abs=1e-5)  # the transit, to the grid's 10 s
    expected = SIDEREAL_RATE * math.cos(math.radians(dec)) / math.sin(math.radians(lat - dec))
    assert abs(tr.az_dot[k]) == pytest.approx(expected, rel=1e-3) and abs(tr.az_dot).max() <= expected * (1 + 1e-6)


def test_a_slew_keeps_its_limits_and_both_axes_arrive_together_at_rest():
    start, end = (0.2, 0.4), (-0.5, 1.1)
    tr = slew(start, end, v_max=(0.1, 0.05), a_max=0.02, dt=1e-2)
    assert np.abs(tr.az_dot).max() <= 0.1 + 1e-12 and np.abs(tr.el_dot).max() <= 0.05 + 1e-12
    assert np.abs(tr.az_ddot).max() <= 0.02 and np.abs(tr.el_ddot).max() <= 0.02
    assert (tr.az[-1], tr.el[-1]) == pytest.approx(end, abs=1e-9)
    assert tr.az_dot[-1] == pytest.approx(0.0, abs=1e-12) and tr.el_dot[-1] == pytest.approx(0.0, abs=1e-12)
    assert np.allclose(np.gradient(tr.el, 1e-2)[1:-1], tr.el_dot[1:-1], atol=2e-4)  # positions and rates agree
    # el needs 0.7 rad at 0.05 rad/s: 14 s cruising plus 2.5 s of ramps; az is slowed to the same 16.5 s
    assert tr.t[-1] == pytest.approx(0.7 / 0.05 + 0.05 / 0.02, abs=1e-2)


def test_without_astropy_the_closed_form_serves_with_one_line(monkeypatch):
    import sys
    monkeypatch.setitem(sys.modules, "astropy", None)  # import astropy -> ImportError
    notes = []
    tr = track(*CASES["rising"], 10.0, dt=1.0, note=notes.append)
    assert tr.source == "closed form" and len(notes) == 1 and "astropy is not installed" in notes[0]


@pytest.mark.parametrize("kwargs, word", [
    ({"lat": 91.0}, "latitude"), ({"dec": -95.0}, "dec"), ({"start": "yesterday"}, "ISO 8601"),
    ({"seconds": -1.0}, "seconds"), ({"seconds": 86400.0 * 30, "dt": 1e-3}, "samples")])
def test_bad_input_is_refused_by_name(kwargs, word):
    args = dict(zip(("ra", "dec", "lat", "lon", "start"), CASES["rising"]), seconds=60.0, dt=1.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=word):
        track_closed_form(**args)
    with pytest.raises(ValueError, match="v_max"):
        slew((0, 0), (1, 1), v_max=0.0, a_max=1.0)
