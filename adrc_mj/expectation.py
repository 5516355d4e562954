"""Expected costs of a linear scenario under measurement noise, in closed form: no Monte Carlo.

The linear scenarios are linear-Gaussian: every output is the noise-free run (the mean ``mu``) plus a zero-mean
Gaussian part, linear in the held noise samples. The state covariance ``P`` is propagated with the simulation's
own exact step matrices. The held sample ``w`` is a state of the loop (``w' = 0``), so its cross-covariance with
the plant and observer over its hold interval is carried; at each hold instant its row and column are reset to
a fresh, independent sample (``P_ww = sigma^2``). The measured error feeds through into ``tau`` (the ``kp e``
term of eq. 3), and the output rows carry that too. With ``s^2 = r P r^T`` on the output grid,

    E[x^2] = mu^2 + s^2,      E|x| = s sqrt(2/pi) exp(-mu^2 / 2 s^2) + mu erf(mu / (sqrt(2) s)),

and the trapezoidal cost integrals of :mod:`metrics` are linear, so ``E[J]`` is the integral of those: exact,
the mean of infinitely many runs of :func:`simulation.simulate`.

The one-run standard deviation needs the covariance between samples at different times, ``C_ij``. By Mehler's
expansion, ``Cov(g(x_i), g(x_j)) = a_i a_j C_ij + b_i b_j C_ij^2 + ...`` with ``a = E g'(x)``,
``b = E g''(x) / sqrt(2)``; the double sums over ``i, j`` are carried by backward (adjoint) recursions, a vector
one for the ``C`` term and a matrix one for the ``C^2`` term. For ``J_u`` (``g = x^2``) the expansion stops there
and the standard deviation is exact; for ``J_e`` and ``J_f`` (``g = |x|``) it is truncated after the second
term, a lower bound that misses at most 1 - (1/pi) / (1 - 2/pi) = 12 % of the variance (6 % of the standard
deviation), reached only where the mean error crosses zero while the samples are fully correlated.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.special import erf

from . import linear, metrics
from .observers import make_observer, parse_name
from .paper import paper_omega
from .scenarios import LinearScenario, get_scenario

COSTS = ("J_e", "J_u", "J_f", "J_f_true")
_ABS = np.array([True, False, True, True])  # g = |x| for J_e, J_f, J_f_true; g = x^2 for J_u


def _cost_signals(o: dict) -> list:
    """The signals the costs integrate, from outputs (or their rows) by name: e, tau, f_ref - f_hat, f - f_hat."""
    return [o["e"], o["tau"], o["f_ref"] - o["f_hat"], o["f"] - o["f_hat"]]


def moments(scn: LinearScenario, obs, covariance: bool = False):
    """Mean and variance of the cost signals on the output grid.

    Returns ``t``, ``mu`` and ``var`` (shape (len(t), 4): e, tau, f_ref - f_hat, f - f_hat) and, with
    ``covariance``, what :func:`_std` needs: the post-reset state covariances ``P`` (noise-driven states only),
    the cost rows per grid point, the one-step transitions and the hold instants.
    """
    loop = linear.closed_loop(scn, obs)
    sched = linear.schedule(scn, loop)
    t, sig = linear.propagate(scn, obs, noise=np.zeros((len(sched.holds), 1)))
    mu = np.column_stack(_cost_signals({name: x[:, 0] for name, x in sig.items()}))
    ix, N, k_on = loop.index, sched.N, sched.k_on
    # Noise reaches only the plant, the observer and w itself; the reference and disturbance states never depend
    # on them, so the covariance lives on this block and the transitions restricted to it are exact.
    sub = np.r_[ix["q"], ix["qd"], ix["w"], np.arange(loop.M[0].shape[0])[ix["obs"]]]
    iw = 2
    Phi = [F[np.ix_(sub, sub)] for F in linear.step_matrices(loop, scn.dt)]
    R = np.array([np.array(_cost_signals(dict(zip(linear.OUTPUTS, rows))))[:, sub] for rows in loop.rows])
    n = len(sub)
    mode = (np.arange(N + 1) >= k_on).astype(int)
    hold = np.zeros(N + 1, dtype=bool)
    hold[sched.holds] = True
    sigma2 = scn.noise.variance

    P = np.zeros((N + 1, n, n))
    starts = linear.chunk_starts(N, sched.holds.tolist(), k_on)
    Pk = np.zeros((n, n))
    powers = [linear.matrix_powers(F) for F in Phi]
    for a, b in zip(starts, starts[1:] + [N + 1]):
        if hold[a]:
            Pk[iw, :] = Pk[:, iw] = 0.0
            Pk[iw, iw] = sigma2
        G = powers[mode[a]][: b - a + 1]
        block = G @ Pk @ G.transpose(0, 2, 1)  # P_{a+i} = Phi^i P_a Phi^iT
        P[a:b] = block[: b - a]
        Pk = block[b - a] if b <= N else Pk
    Rk = R[mode]  # (N+1, 4, n)
    var = np.maximum(np.einsum("kon,knm,kom->ko", Rk, P, Rk), 0.0)
    if not covariance:
        return t, mu, var
    return t, mu, var, dict(P=P, R=Rk, Psi=(Phi, mode, hold, iw))


def _expected(mu: np.ndarray, var: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """E g(x), a = E g'(x) and b = E g''(x) / sqrt(2) per sample, g = |x| or x^2 per column (see module doc)."""
    s = np.sqrt(var)
    pos = s > 0
    z = np.divide(mu, s, out=np.zeros_like(mu), where=pos)
    pdf = np.exp(-0.5 * z**2) / math.sqrt(2 * math.pi)
    folded = np.where(pos, s * 2 * pdf + mu * erf(z / math.sqrt(2)), np.abs(mu))
    g_abs = (folded, np.where(pos, erf(z / math.sqrt(2)), np.sign(mu)),
             math.sqrt(2) * np.divide(pdf, s, out=np.zeros_like(mu), where=pos))
    g_sq = (mu**2 + var, 2 * mu, np.full_like(mu, math.sqrt(2)))
    return tuple(np.where(_ABS, ga, gs) for ga, gs in zip(g_abs, g_sq))


def _std(t: np.ndarray, a: np.ndarray, b: np.ndarray, cov: dict) -> np.ndarray:
    """Standard deviation of ``sum_k c_k g(x_k)`` (trapezoid weights c) from the a C + b C^2 expansion."""
    P, R = cov["P"], cov["R"]
    Phi, mode, hold, iw = cov["Psi"]
    N = len(t) - 1
    c = np.full(N + 1, t[1] - t[0])  # trapezoid weights: dt inside, dt/2 at the ends
    c[[0, -1]] /= 2
    u = (c[:, None] * a)[:, :, None] * R  # (N+1, 4, n): weighted linear rows
    v = c[:, None] * b  # (N+1, 4)
    RR = R[:, :, :, None] * R[:, :, None, :]  # r^T r per sample and cost
    lam = np.zeros_like(u)  # lam_j = sum_{i>j} u_i T(i, j)
    Lam = np.zeros_like(RR)  # Lam_j = sum_{i>j} v_i T(i, j)^T r_i^T r_i T(i, j)
    D = [F.copy() for F in Phi]
    for F in D:
        F[iw] = 0.0  # across a hold instant the new sample is independent of the past
    for j in range(N - 1, -1, -1):
        Psi = D[mode[j]] if hold[j + 1] else Phi[mode[j]]
        lam[j] = (u[j + 1] + lam[j + 1]) @ Psi
        Lam[j] = Psi.T @ (v[j + 1][:, None, None] * RR[j + 1] + Lam[j + 1]) @ Psi
    Pu = np.einsum("knm,kom->kon", P, u)
    term1 = np.einsum("kon,kon->o", u + 2 * lam, Pu)
    p = np.einsum("knm,kom->kon", P, R)  # P_j r_j^T
    rPr = np.einsum("kon,kon->ko", R, p)
    term2 = np.sum(v**2 * rPr**2, axis=0) + 2 * np.einsum("ko,kon,kon->o", v, p,
                                                                np.einsum("konm,kom->kon", Lam, p))
    return np.sqrt(np.maximum(term1 + term2, 0.0))


def expected_costs(scenario="sim-noisy", observer="am-eso5", omega_o: float | None = None,
                   overrides: dict | None = None, std: bool = True) -> dict:
    """``E[J_e], E[J_u], E[J_f], E[J_f_true]`` of ``observer`` in a linear ``scenario`` and, with ``std``, each
    cost's one-run standard deviation (``J_u_std`` exact, the others a lower bound within 6 %; module doc)."""
    scn = get_scenario(scenario, overrides)
    if not isinstance(scn, LinearScenario):
        raise ValueError(f"expected costs are for the linear scenarios; {scn.name!r} is not linear-Gaussian "
                         f"(friction, saturation): use Monte Carlo seeds there")
    parse_name(observer)
    omega_o = paper_omega(observer, scn.name) if omega_o is None else omega_o
    obs = make_observer(observer, omega_o, omega_r=scn.observer.omega_r)
    t, mu, var, *cov = moments(scn, obs, covariance=std)
    g, a, b = _expected(mu, var)
    values = metrics.integral(t, g)
    row = {"observer": observer, "omega_o": float(omega_o)}
    row.update({k: float(x) for k, x in zip(COSTS, values)})
    if std:
        row.update({k + "_std": float(x) for k, x in zip(COSTS, _std(t, a, b, cov[0]))})
    return row
