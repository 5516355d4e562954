"""The figures read well: one style per observer across all of them, legends and tick labels clear of the data,
the mount spectrum's y-axis near its peak, the mount's Bode plot within its model's bound, units on the sweep's
axes. Results and sweep rows are synthetic, so that the figures alone are under test."""
import itertools
from types import SimpleNamespace

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.colors import to_hex
from matplotlib.transforms import Bbox

from adrc_mj import OBSERVERS
from adrc_mj.frequency import loop_lti
from adrc_mj.front.plots import SPECTRUM_DECADES, bode_figure, mount_figure, simulation_figure, sweep_figure

MARK = to_hex("0.4")  # the colour of the marked frequencies, not an observer's


def _results(omega, scale):
    """One result per observer: a sinusoid at ``omega`` over 20 s at 1 kHz, with a trace of noise far under it
    that leaves the spectrum a floor many decades down."""
    t = np.arange(0, 20, 1e-3)
    noise = np.random.default_rng(0).normal(size=t.size)
    return [SimpleNamespace(observer=o, omega_o=1000.0 / 7 * (i + 1), t=t,  # labels as long as the paper's
                            e=scale * ((1 + i / 6) * np.sin(omega * t + i) + 1e-9 * noise),
                            tau=np.cos(omega * t + i))
            for i, o in enumerate(OBSERVERS)]


def _rows(scenario):
    return [{"scenario": scenario, "observer": o, "omega_o": w, "seed": s, "overrides": {},
             "J_e": 1.0 / w + 0.01 * s, "J_u": w**2 * (1 + 0.1 * s), "saturated": 0.0}
            for o in OBSERVERS for w in (10.0, 30.0, 100.0) for s in range(2)]


@pytest.fixture(scope="module")
def figures():
    figs = {"sim": simulation_figure(_results(15.0, 1e-3), None, title="sim"),
            "mount": mount_figure(_results(46.9, 5e-6), None),
            "sweep": sweep_figure(_rows("sim-noisy"), None),
            "bode-mount": bode_figure("mount", None),
            "bode-sim": bode_figure("sim-noisy", None)}
    for fig in figs.values():
        fig.canvas.draw()
    yield figs
    for fig in figs.values():
        plt.close(fig)


def _style(line):
    return to_hex(line.get_color()), line.get_linestyle()


def _legend_styles(fig):
    """``{observer: (colour, linestyle)}`` from the figure's legend, in its order."""
    (legend,) = fig.legends
    return {text.get_text().split()[0]: _style(line) for text, line in zip(legend.get_texts(), legend.get_lines())}


def test_each_observer_has_one_style_in_every_figure(figures):
    styles = {name: _legend_styles(fig) for name, fig in figures.items()}
    first = styles["sim"]
    assert sorted(first) == sorted(OBSERVERS)
    assert len(set(first.values())) == len(OBSERVERS)  # six looks, none shared
    for name, fig in figures.items():
        assert styles[name] == first, name
        for ax in fig.axes:  # each panel draws the observers' curves in their order, in the legend's styles
            drawn = [_style(line) for line in ax.get_lines()
                     if line.get_linestyle() != "None" and to_hex(line.get_color()) != MARK]
            assert drawn == [first[o] for o in OBSERVERS], (name, ax.get_ylabel(), ax.get_title())


def test_legend_puts_each_luenberger_observer_above_its_am_counterpart(figures):
    (legend,) = figures["sim"].legends
    at = {t.get_text().split()[0]: t.get_window_extent() for t in legend.get_texts()}
    for luenberger in ("eso3", "eso5", "reso"):
        above, below = at[luenberger], at["am-" + luenberger]
        assert above.x0 == pytest.approx(below.x0) and above.y0 > below.y1


def _overlap(a: Bbox, b: Bbox) -> bool:
    both = Bbox.intersection(a, b)
    return both is not None and both.width * both.height > 1.0  # a shared edge is not an overlap


def test_legends_sit_outside_every_axes(figures):
    for name, fig in figures.items():
        assert all(ax.get_legend() is None for ax in fig.axes), name
        box = fig.legends[0].get_window_extent()
        assert fig.bbox.containsx(box.x0) and fig.bbox.containsx(box.x1) and box.y0 >= 0, name  # not cut off
        for ax in fig.axes:  # the axes with their tick labels and axis labels
            assert not _overlap(box, ax.get_tightbbox()), (name, ax.get_ylabel())


def _drawn_tick_labels(ax):
    """The boxes of the tick labels drawn on ``ax``: the axis also holds labels for ticks beyond its limits."""
    for axis, limits, i in ((ax.xaxis, ax.get_xlim(), 0), (ax.yaxis, ax.get_ylim(), 1)):
        low, high = sorted(limits)
        for label in axis.get_ticklabels():
            if label.get_visible() and label.get_text() and low <= label.get_position()[i] <= high:
                yield label.get_window_extent()


def test_tick_labels_do_not_overlap(figures):
    for name, fig in figures.items():
        for ax in fig.axes:
            for a, b in itertools.combinations(list(_drawn_tick_labels(ax)), 2):
                assert not _overlap(a, b), (name, ax.get_ylabel(), ax.get_title())


def test_mount_figure_zooms_on_the_oscillation(figures):
    zooms = [ax for ax in figures["mount"].axes if ax.get_title().startswith("zoom")]
    assert len(zooms) == 2
    for ax in zooms:
        low, high = ax.get_xlim()
        assert 0.3 <= high - low <= 1.0  # a few periods of 46.9 rad/s (0.134 s), each one legible


def test_mount_spectrum_spans_a_few_decades_below_its_peak(figures):
    (ax,) = [ax for ax in figures["mount"].axes if ax.get_yscale() == "log"]
    high_w = ax.get_xlim()[1]
    peak = max(line.get_ydata()[line.get_xdata() <= high_w].max() for line in ax.get_lines()
               if to_hex(line.get_color()) != MARK)
    low, high = ax.get_ylim()
    assert peak <= high <= 10 * peak
    assert peak * 10.0 ** -SPECTRUM_DECADES * (1 - 1e-9) <= low < peak / 10


def test_mount_bode_stays_where_its_model_holds(figures):
    omega_max = loop_lti("mount", "eso3").omega_max
    assert omega_max == pytest.approx(np.pi / 1e-3 / 10)  # a decade below pi / Ts, Ts = 1 ms
    for ax in figures["bode-mount"].axes:
        assert ax.get_xlim()[1] <= omega_max * (1 + 1e-9)
    assert f"{omega_max:.0f} rad/s" in figures["bode-mount"].get_suptitle()
    # the continuous linear plant has no such bound
    assert all(ax.get_xlim()[1] == pytest.approx(1e4) for ax in figures["bode-sim"].axes)


@pytest.mark.parametrize("scenario, J_u, J_e", [("sim-noisy", "[N^2 m^2 s]", "[rad s]"),
                                                ("mount", "[N^2 m^2]", "[rad]")])
def test_sweep_axes_carry_units(scenario, J_u, J_e):
    fig = sweep_figure(_rows(scenario), None)
    try:
        top, bottom = fig.axes
        assert top.get_ylabel().startswith("J_u") and top.get_ylabel().endswith(J_u)
        assert bottom.get_ylabel().startswith("J_e") and bottom.get_ylabel().endswith(J_e)
        assert bottom.get_xlabel().endswith("[rad/s]")
        assert fig.get_suptitle().startswith(f"{scenario}: J_u and J_e against omega_o")
    finally:
        plt.close(fig)


def test_figures_write_png(tmp_path):
    path = tmp_path / "sub" / "sweep.png"
    open_before = plt.get_fignums()
    assert sweep_figure(_rows("sim-noisy"), str(path)) == str(path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert plt.get_fignums() == open_before  # a saved figure is closed
