"""Frequency-domain view of the regulated loop: responses against independent computations, the structural
properties (disturbance rejection, RESO's notch, the kp feed-through) and the held-sample H2 norm against a
brute-force integral and the closed-form expected costs."""
import dataclasses
import math
import sys

import numpy as np
import pytest
from scipy import integrate, signal
from scipy.linalg import expm

from adrc_mj import OBSERVERS, simulate
from adrc_mj.study.expectation import expected_costs
from adrc_mj.frequency import freqresp, h2_held, h2_table, loop_lti
from adrc_mj.scenarios import get_scenario
from adrc_mj.front.plots import bode_figure
from adrc_mj.core.observers import Unstable, luenberger_gains
from adrc_mj.core.paper import paper_omega


@pytest.mark.parametrize("out", ["f_hat", "tau"])
def test_freqresp_matches_scipy_transfer_function(out):
    lti = loop_lti("sim-clean", "eso3")
    w = np.logspace(-1, 4, 60)
    i = lti.outputs.index(out)
    num, den = signal.ss2tf(lti.A, lti.B, lti.C, lti.D, input=lti.inputs.index("w"))
    _, want = signal.freqs(num[i], den, worN=w)
    got = freqresp(lti, w)[:, i, 0]
    np.testing.assert_allclose(got, want, rtol=1e-8, atol=0)


@pytest.mark.parametrize("obs", OBSERVERS)
def test_constant_disturbance_is_rejected(obs):
    lti = loop_lti("sim-clean", obs)
    a0 = 1.0  # the plant's open-loop static gain tau* -> e is 1/a0
    T = freqresp(lti, 1e-3)[0, lti.outputs.index("e"), lti.inputs.index("tau_star")]
    assert abs(T) < 1e-3 / a0


@pytest.mark.parametrize("scenario, omega_r", [("sim-clean", 15.0), ("mount", 46.9)])
def test_resonant_observers_notch_the_disturbance_at_omega_r(scenario, omega_r):
    def gain(obs):
        lti = loop_lti(scenario, obs)
        return abs(freqresp(lti, omega_r)[0, lti.outputs.index("e"), lti.inputs.index("tau_star")])

    # the internal model s (s^2 + omega_r^2) puts a zero of tau* -> e at j omega_r; an ESO only attenuates
    for reso in ("reso", "am-reso"):
        assert gain(reso) < 1e-9 * gain("eso3")


def test_noise_feeds_through_to_torque_by_kp():
    lti = loop_lti("sim-clean", "eso3")
    i, j = lti.outputs.index("tau"), lti.inputs.index("w")
    kp_J = 4.0 * 1.0  # kp * J_hat of eq. (3)
    assert lti.D[i, j] == pytest.approx(-kp_J, rel=1e-15)
    G = freqresp(lti, [1e11, 1e12])[:, i, j]
    assert abs(abs(G[1]) - kp_J) < 1e-3 * kp_J
    # the rest is strictly proper, J_hat (l_3 + kd l_2) / omega: the innovation's direct path into f_hat, e_dot_hat
    rest = np.abs(G - lti.D[i, j])
    assert rest[0] / rest[1] == pytest.approx(10.0, rel=1e-3)
    l = luenberger_gains(3, paper_omega("eso3", "sim-clean"))
    assert rest[1] * 1e12 == pytest.approx(1.0 * (l[2] + 4.0 * l[1]), rel=1e-6)


def _brute_h2(lti, i, j, per_segment=400):
    """(1/hold) int g^2 from expm at each point of a graded grid (Simpson), no Gramian."""
    A, b, c, d, h = lti.A, lti.B[:, j], lti.C[i], lti.D[i, j], lti.hold
    n = len(b)
    Aa = np.zeros((n + 1, n + 1))
    Aa[:n, :n], Aa[:n, n] = A, b
    x = lambda t: expm(Aa * t)[:n, n]  # noqa: E731  state under the held unit sample
    t = np.linspace(0, h, per_segment + 1)
    total = integrate.simpson([(c @ x(s) + d) ** 2 for s in t], x=t)
    xh = x(h)
    decay = -np.max(np.linalg.eigvals(A).real)
    a, tail = 0.0, []
    while a < 25 / decay:  # segments [a, 2a] after the hold, doubling: fine where the fast poles act
        lo, hi = a, max(2 * a, h)
        s = np.linspace(lo, hi, per_segment + 1)
        tail.append(integrate.simpson([(c @ expm(A * u) @ xh) ** 2 for u in s], x=s))
        a = hi
    return math.sqrt((total + sum(tail)) / h)


@pytest.mark.parametrize("scenario, obs, out", [("sim-noisy", "eso3", "tau"), ("sim-noisy", "am-reso", "f_hat"),
                                                ("mount", "eso5", "tau")])
def test_h2_held_matches_brute_force_integral(scenario, obs, out):
    lti = loop_lti(scenario, obs)
    i = lti.outputs.index(out)
    assert h2_held(lti, out, "w") == pytest.approx(_brute_h2(lti, i, 0, 200), rel=1e-3)


@pytest.mark.parametrize("obs, omega_o", [("eso5", 76.94), ("eso3", 586.76)])
def test_h2_held_predicts_the_expected_noise_part_of_J_u(obs, omega_o):
    """E[J_u] - J_u(noise-free) = int Var(tau) dt ~ (T - t_on) sigma^2 h2^2: the noise reaches tau only once the
    controller is on (t_on = 1 s). On the default cost grid eso3's fast transients are resolved (the 1 ms output
    grid alone missed 5 % of them)."""
    noisy = expected_costs("sim-noisy", obs, omega_o, std=False)["J_u"]
    clean = simulate("sim-clean", obs, omega_o, trace=False).costs["J_u"]
    h2 = h2_held(loop_lti("sim-noisy", obs, omega_o))
    assert noisy - clean == pytest.approx((20.0 - 1.0) * 1e-8 * h2**2, rel=2e-4)


def test_mount_rigid_model_for_all_observers():
    for obs in OBSERVERS:
        lti = loop_lti("mount", obs)
        assert lti.omega_o == paper_omega(obs, "mount") and lti.hold == 1e-3
        assert np.all(np.linalg.eigvals(lti.A).real < 0)
        G = freqresp(lti, [1.0, 46.9, 75.0])
        assert np.all(np.isfinite(G)) and np.all(np.abs(G[:, lti.outputs.index("tau"), 0]) > 0)
        kp = get_scenario("mount").controller.kp
        assert lti.D[lti.outputs.index("tau"), 0] == pytest.approx(-kp * 30.0)  # kp J_hat
    # the rigid axis has no stiffness: tau* -> e rises like 1/(J s^2) above the loop's bandwidth
    lti = loop_lti("mount", "am-reso")
    hi = abs(freqresp(lti, 1e5)[0, lti.outputs.index("e"), 1])
    assert hi == pytest.approx(1 / (30.0 * 1e10), rel=1e-2)


def test_h2_table_rows():
    rows = h2_table("sim-noisy")
    assert [r["observer"] for r in rows] == list(OBSERVERS)
    by = {r["observer"]: r for r in rows}
    # the resonant observers pass the least noise into the torque: their omega_o is the lowest for J_e = 0.01
    assert max(by["reso"]["h2_tau"], by["am-reso"]["h2_tau"]) < min(by[o]["h2_tau"] for o in OBSERVERS
                                                                     if "reso" not in o)
    assert all(r["h2_tau"] > r["h2_f_hat"] > 0 for r in rows)


@pytest.mark.parametrize("scenario", ["sim-clean", "mount"])
def test_bode_figure_writes_png(tmp_path, scenario):
    path = tmp_path / f"bode-{scenario}.png"
    assert bode_figure(scenario, str(path), omegas=np.logspace(-1, 4, 200)) == str(path)
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


@pytest.mark.parametrize("scenario, obs", [("sim-noisy", "eso3"), ("sim-clean", "am-reso"), ("mount", "reso"),
                                           ("mount", "am-eso5")])
def test_to_control_has_the_same_frequency_response(scenario, obs):
    pytest.importorskip("control")
    lti = loop_lti(scenario, obs)
    ss = lti.to_control()
    assert ss.input_labels == ["w", "tau_star"] and ss.output_labels == ["f_hat", "tau", "e"]
    assert ss.isctime(strict=True)
    w = np.array([0.3, 7.0, 120.0, 2000.0])  # clear of the notches at omega_r, where both are rounding noise
    np.testing.assert_allclose(np.moveaxis(ss(1j * w), -1, 0), freqresp(lti, w), rtol=1e-9, atol=0)


def test_to_control_without_python_control_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "control", None)  # what import sees when the package is not installed
    with pytest.raises(ImportError, match=r"pip install 'adrc-mj\[control\]'"):
        loop_lti("sim-clean", "eso3").to_control()


def test_bad_input():
    lti = loop_lti("sim-clean", "eso3")
    with pytest.raises(ValueError, match="unknown output 'q'.*f_hat, tau, e"):
        h2_held(lti, output="q")
    with pytest.raises(ValueError, match="unknown input 'v'"):
        h2_held(lti, input="v")
    with pytest.raises(ValueError, match="> 0"):
        freqresp(lti, [1.0, 0.0])
    with pytest.raises(ValueError, match="> 0"):
        bode_figure("sim-clean", "/tmp/never.png", omegas=[-1.0, 1.0])
    with pytest.raises(ValueError, match="unknown observer 'eso'"):
        loop_lti("sim-clean", "eso")
    with pytest.raises(ValueError, match="unknown scenario 'nope'"):
        loop_lti("nope", "eso3")
    with pytest.raises(Unstable, match="unstable"):
        h2_held(dataclasses.replace(lti, A=-lti.A))  # every pole mirrored into the right half-plane
