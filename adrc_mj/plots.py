"""Figures: the paper's Figures 1-2 (control error and control signal of all six observers, with a zoomed inset)."""
from __future__ import annotations

import os

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .observers import OBSERVERS  # noqa: E402



def simulation_figure(results, path, zoom=(5.0, 5.6), title=None):
    """Control error and control signal of each Result in ``results`` over time, with an inset on ``zoom``."""
    fig, axes = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    for ax, (key, label) in zip(axes, (("e", "control error e [rad]"), ("tau", "control signal tau [N m]"))):
        inset = ax.inset_axes([0.55, 0.52, 0.42, 0.43])
        for r in results:
            line, = ax.plot(r.t, r.signals[key][:, 0], lw=0.9, label=f"{r.observer} (omega_o={r.omega_o:g})")
            k = (r.t >= zoom[0]) & (r.t <= zoom[1])
            inset.plot(r.t[k], r.signals[key][k, 0], lw=0.9, color=line.get_color())
        inset.set_xlim(*zoom)
        inset.tick_params(labelsize=7)
        ax.indicate_inset_zoom(inset, edgecolor="0.5")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="upper left", ncol=1)
    axes[1].set_xlabel("t [s]")
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def mount_figure(results, path, t_from=5.0, marks=(46.9, 75.0), notes=()):
    """Figure 4: tracking error, control signal and the error's amplitude spectrum (log scale, marked
    frequencies), for each mount Result over ``t >= t_from``."""
    from .metrics import amplitude_spectrum
    from .metrics import ARCSEC
    fig, axes = plt.subplots(3, 1, figsize=(9, 9))
    for r in results:
        k = r.t >= t_from
        label = f"{r.observer} (omega_o={r.omega_o:g})"
        axes[0].plot(r.t[k], r.e[k] * ARCSEC, lw=0.7, label=label)
        axes[1].plot(r.t[k], r.tau[k], lw=0.7, label=label)
        w, A = amplitude_spectrum(r.t[k], r.e[k])
        axes[2].semilogy(w, A * ARCSEC, lw=0.8, label=label)
    for m in marks:
        axes[2].axvline(m, color="0.4", ls="--", lw=0.8)
        axes[2].text(m, 1.0, f" {m:g} rad/s", transform=axes[2].get_xaxis_transform(), va="top", fontsize=8)
    axes[0].set_ylabel("tracking error e [arcsec]")
    axes[1].set_ylabel("control signal tau [N m]")
    for ax in axes[:2]:
        ax.set_xlabel("t [s]")
    axes[2].set_xlabel("angular frequency [rad/s]")
    axes[2].set_ylabel("|E| [arcsec]")
    axes[2].set_xlim(0, 150)
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=3, loc="upper right")
    title = "mount replay: tracking error, control signal and error spectrum"
    if notes:
        title += "\n" + "; ".join(notes)
    axes[0].set_title(title, fontsize=9)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def sweep_figure(rows, path, title=None):
    """The noise trade-off curves of a sweep: J_u and J_e against omega_o per observer (one curve per set of
    overrides), the mean over seeds with a band from the least to the largest; runs without costs (unstable,
    diverged) as crosses on the axis, where the curve breaks; runs that hit the torque limit ringed."""
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["observer"], tuple(sorted(r.get("overrides", {}).items()))), []).append(r)
    fig, axes = plt.subplots(2, 1, figsize=(9, 7.5), sharex=True)
    for (obs, sets), members in sorted(groups.items()):
        label = obs + "".join(f", {k}={v}" for k, v in sets)
        omegas = sorted({r["omega_o"] for r in members})  # with the failed points, where the curve breaks
        color = None
        for ax, key in zip(axes, ("J_u", "J_e")):
            values = [[r[key] for r in members if r["omega_o"] == w and r.get(key) is not None] for w in omegas]
            if any(values):
                mean, low, high = (np.array([f(v) if v else np.nan for v in values]) for f in (np.mean, min, max))
                line, = ax.plot(omegas, mean, marker=".", lw=1.0, label=label, color=color)
                color = line.get_color()
                ax.fill_between(omegas, low, high, alpha=0.2, color=color, lw=0)
                saturated = [i for i, w in enumerate(omegas)  # mount runs in a limit cycle at the torque limit
                             if any(r.get("saturated") for r in members if r["omega_o"] == w)]
                ax.plot(np.array(omegas)[saturated], mean[saturated], "o", mfc="none", ms=8, color=color)
            bad = sorted({r["omega_o"] for r in members if r.get("J_e") is None})
            if bad:
                ax.plot(bad, np.zeros(len(bad)), "x", color=color or "k", ms=5,
                        transform=ax.get_xaxis_transform(), clip_on=False)
    for ax, label in zip(axes, ("J_u (control effort)", "J_e (tracking error)")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
    axes[1].set_xlabel("observer bandwidth omega_o [rad/s]")
    axes[0].legend(fontsize=7, ncol=2)
    axes[0].set_title(title or "sweep: mean over seeds, band from least to largest; x: no costs (unstable)",
                      fontsize=9)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _marks(scn) -> dict:
    from .frequency import FLEX_MODE
    from .scenarios import MountScenario
    marks = {scn.observer.omega_r: ["omega_r"]}
    if isinstance(scn, MountScenario):
        marks.setdefault(scn.mount.disturbance.omega, []).append("disturbance")
        marks.setdefault(FLEX_MODE, []).append("flexible mode")
    return {w: f"{', '.join(names)} {w:g}" for w, names in marks.items()}


def bode_figure(scenario, path, omegas=None, observers=None, overrides: dict | None = None) -> dict:
    """Magnitude and phase of w -> f_hat, w -> tau and tau* -> e for every observer (paper omega_o), with
    omega_r (and for the mount the disturbance and the flexible mode) marked; writes a PNG at ``path`` and
    returns ``{observer: h2_held(w -> tau)}``."""
    from .frequency import CHANNELS, UNITS, freqresp, h2_held, loop_lti, omega_grid
    from .scenarios import MountScenario, get_scenario
    w = omega_grid(np.logspace(-1, 4, 600) if omegas is None else omegas)
    scn = get_scenario(scenario, overrides)
    fig, axes = plt.subplots(len(CHANNELS), 2, figsize=(12, 10), sharex=True)
    norms = {}
    for name in observers or OBSERVERS:
        lti = loop_lti(scn, name)
        norms[name] = h2_held(lti)
        G = freqresp(lti, w)
        label = f"{name} (omega_o={lti.omega_o:g})"
        for row, (inp, out) in zip(axes, CHANNELS):
            g = G[:, lti.outputs.index(out), lti.inputs.index(inp)]
            with np.errstate(divide="ignore"):  # an exact zero (RESO's notch on a grid point) plots as a gap
                row[0].semilogx(w, 20 * np.log10(np.abs(g)), lw=0.9, label=label)
            row[1].semilogx(w, np.degrees(np.unwrap(np.angle(g))), lw=0.9, label=label)
    for row, channel in zip(axes, CHANNELS):
        row[0].set_ylabel(f"|{channel[0]} -> {channel[1]}| [dB, {UNITS[channel]}]")
        row[1].set_ylabel(f"phase {channel[0]} -> {channel[1]} [deg]")
        for ax in row:
            for m, text in _marks(scn).items():
                ax.axvline(m, color="0.4", ls="--", lw=0.8)
                ax.text(m, 0.98, f" {text}", transform=ax.get_xaxis_transform(), va="top", fontsize=7,
                        rotation=90)
            ax.grid(alpha=0.3, which="both")
    for ax in axes[-1]:
        ax.set_xlabel("angular frequency [rad/s]")
    axes[0, 0].legend(fontsize=7, loc="upper left")
    model = ("rigid axis (J=J_hat, viscous s2), continuous: valid well below pi/Ts; the flexible mode is not "
             "modelled" if isinstance(scn, MountScenario) else "linear plant, continuous")
    fig.suptitle(f"{scn.name}: regulated closed loop, controller on; {model}", fontsize=9)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return norms
