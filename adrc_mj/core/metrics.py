"""Cost criteria of the paper (section 5), the quadrature rule they are integrated with, and the error spectrum.

The paper prints ``J = (1/T) integral ...``; its Tables 1-2 hold the plain integrals over [0, T] (with the 1/T
every J_e and J_u would be 20x below the tables), so the costs are integrals. ``J_f`` compares ``f_hat`` with
``f_ref = f - q_d''``, the total disturbance without the reference-acceleration term, which is what the tables
report; ``J_f_true`` compares it with the full ``f`` of eq. (2).
"""
from __future__ import annotations

import numpy as np

ARCSEC = 180.0 / np.pi * 3600.0  # arcseconds per radian
COSTS = ("J_e", "J_u", "J_f", "J_f_true")


def cost_signals(o: dict) -> list:
    """The signals the costs integrate, in the order of COSTS, from outputs (or their state-space rows) by name:
    ``J_e = int |e|``, ``J_u = int tau^2``, ``J_f = int |f_ref - f_hat|``, ``J_f_true = int |f - f_hat|``."""
    return [o["e"], o["tau"], o["f_ref"] - o["f_hat"], o["f"] - o["f_hat"]]


def simpson_weights(K: int) -> np.ndarray:
    """Weights of the K + 1 equally spaced samples of one smooth piece (unit spacing): composite Simpson, with
    Simpson's 3/8 rule on the last three intervals when K is odd (both exact for cubics), the trapezoid for K = 1.

    Pieces end at the events of a run (a reset, a new noise sample, switch-on), their last sample the one-sided
    limit before it, so no rule ever spans a discontinuity."""
    if K < 1:
        raise ValueError(f"a piece of K={K} intervals cannot be integrated: K >= 1")
    w = np.zeros(K + 1)
    if K == 1:
        w[:] = 0.5
        return w
    even = K if K % 2 == 0 else K - 3
    if even:
        w[0:even + 1:2] = 2.0 / 3.0
        w[1:even:2] = 4.0 / 3.0
        w[[0, even]] = 1.0 / 3.0
    if even != K:
        w[even:] += np.array([3.0, 9.0, 9.0, 3.0]) / 8.0
    return w


def amplitude_spectrum(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One-sided amplitude spectrum of a uniformly sampled signal: angular frequencies (rad/s) and amplitudes
    (a sinusoid of amplitude A on a bin shows as A). A Hann window keeps leakage from hiding small peaks."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size < 8 or x.shape != np.shape(t):
        raise ValueError(f"amplitude_spectrum needs matching 1-D t and x of at least 8 samples; got {x.shape}")
    dt = float(t[1] - t[0])
    window = np.hanning(x.size)
    X = np.abs(np.fft.rfft((x - x.mean()) * window)) * 2.0 / window.sum()
    return 2.0 * np.pi * np.fft.rfftfreq(x.size, dt), X
