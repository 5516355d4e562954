"""The paper's simulation study as one linear, piecewise time-invariant closed loop, propagated exactly.

Plant, reference filter, disturbance (a harmonic oscillator switched on at its start time), held measurement
noise and the observer are stacked in one state ``X`` with ``X' = M X``. ``M`` changes once (controller switched
on at ``t_on``); between events (switch-on, disturbance start, reference step, each new noise sample) the solution
is ``X(t_a + i dt) = expm(M dt)^i X(t_a)``: exact, whatever the observer bandwidth. The time step ``dt`` only
sets the grid on which outputs are sampled for the cost integrals.

Sequential work is one small matrix product per chunk of up to ``CHUNK`` samples; the samples inside the chunks
come from one batched product with the precomputed powers, for all noise seeds at once.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from .observers import Observer, Unstable
from .scenarios import LinearScenario

CHUNK = 256
OUTPUTS = ("q", "q_d", "e", "y", "tau", "tau_star", "f", "f_ref", "f_hat", "e_hat", "e_dot_hat")


@dataclass(frozen=True)
class ClosedLoop:
    """``X' = M[mode] X`` (mode 0: controller off, 1: on) and the output rows ``Y = rows[mode] X``."""

    M: tuple[np.ndarray, np.ndarray]
    rows: tuple[np.ndarray, np.ndarray]
    index: dict  # state name -> slice or int


def closed_loop(scn: LinearScenario, obs: Observer) -> ClosedLoop:
    p, ref, dist, ctl = scn.plant, scn.reference, scn.disturbance, scn.controller
    nr, m = ref.order, obs.size
    ix = {"q": 0, "qd": 1, "ref": slice(2, 2 + nr), "r": 2 + nr, "s": 3 + nr, "c": 4 + nr, "w": 5 + nr,
          "obs": slice(6 + nr, 6 + nr + m)}
    n = 6 + nr + m
    unit = np.eye(n)

    M_exo = np.zeros((n, n))  # exogenous part: reference filter 1/(tau s + 1)^order, oscillator, held r and w
    first = ix["ref"].start
    M_exo[first, ix["r"]] = 1.0 / ref.tau
    for k in range(first, first + nr):
        M_exo[k, k] = -1.0 / ref.tau
        if k > first:
            M_exo[k, k - 1] = 1.0 / ref.tau
    M_exo[ix["s"], ix["c"]] = dist.omega
    M_exo[ix["c"], ix["s"]] = -dist.omega

    qd0 = unit[first + nr - 1]
    qd1 = qd0 @ M_exo
    qd2 = qd1 @ M_exo
    y = qd0 - unit[ix["q"]] - unit[ix["w"]]  # measured control error: noise w on the position
    xo = np.zeros((3, n))
    xo[:, ix["obs"]] = obs.C  # [e_hat, e_dot_hat, f_hat]
    tau_star = dist.amplitude * unit[ix["s"]]
    tau_on = ctl.law(y, xo[1], xo[2])  # eq. (3) with h_m_hat = 0, on the measured error

    Ms, rows = [], []
    for tau in (np.zeros(n), tau_on):
        u = tau / ctl.J_hat
        M = M_exo.copy()
        M[ix["q"], ix["qd"]] = 1.0
        M[ix["qd"]] = (tau - p.a1 * unit[ix["qd"]] - p.a0 * unit[ix["q"]] - tau_star) / p.J
        M[ix["obs"]] = obs.F @ unit[ix["obs"]] + np.outer(obs.G[:, 0], y) + np.outer(obs.G[:, 1], u)
        f = qd2 - M[ix["qd"]] + u  # eq. (2): f = q_d'' - q'' + (tau - h_m_hat) / J_hat
        outputs = dict(q=unit[ix["q"]], q_d=qd0, e=qd0 - unit[ix["q"]], y=y, tau=tau, tau_star=tau_star, f=f,
                       f_ref=f - qd2, f_hat=xo[2], e_hat=xo[0], e_dot_hat=xo[1])
        Ms.append(M)
        rows.append(np.array([outputs[k] for k in OUTPUTS]))
    return ClosedLoop(tuple(Ms), tuple(rows), ix)


def _grid_index(t: float, dt: float, what: str) -> int:
    k = round(t / dt)
    if abs(k * dt - t) > 1e-9 * max(1.0, abs(t)):
        raise ValueError(f"{what}={t} is not a multiple of the output step dt={dt}; choose a dt that divides it")
    return k


def _check_stable(loop: ClosedLoop, obs_name: str):
    ix = loop.index
    sys_ = np.r_[ix["q"], ix["qd"], np.arange(loop.M[1].shape[0])[ix["obs"]]]
    poles = np.linalg.eigvals(loop.M[1][np.ix_(sys_, sys_)])
    if np.any(poles.real >= 0):
        worst = poles[np.argmax(poles.real)]
        raise Unstable(f"closed loop with {obs_name} is unstable (unstable parameter set): pole {worst:.4g}")


@dataclass(frozen=True)
class Schedule:
    """The run's events on the output grid: ``N`` steps, controller on from ``k_on``, deterministic state resets
    ``resets[k] = [(index, value), ...]`` and the grid indices ``holds`` at which a new noise sample is drawn."""

    N: int
    k_on: int
    resets: dict
    holds: np.ndarray


def schedule(scn: LinearScenario, loop: ClosedLoop) -> Schedule:
    dt, ix = scn.dt, loop.index
    N = _grid_index(scn.T, dt, "T")
    resets: dict[int, list] = {}

    def at(k, idx, value):
        if k < N:
            resets.setdefault(k, []).append((idx, value))

    at(_grid_index(scn.reference.step_time, dt, "reference.step_time"), ix["r"], scn.reference.amplitude)
    k_dist = _grid_index(scn.disturbance.start, dt, "disturbance.start")
    at(k_dist, ix["s"], math.sin(scn.disturbance.omega * k_dist * dt))
    at(k_dist, ix["c"], math.cos(scn.disturbance.omega * k_dist * dt))
    holds = np.arange(0, N, _grid_index(scn.noise.hold, dt, "noise.hold")) if scn.noise.variance > 0 else \
        np.zeros(0, dtype=int)
    return Schedule(N, min(_grid_index(scn.controller.t_on, dt, "controller.t_on"), N), resets, holds)


def step_matrices(loop: ClosedLoop, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The exact one-step transitions ``expm(M dt)`` with the controller off and on."""
    return expm(loop.M[0] * dt), expm(loop.M[1] * dt)


def matrix_powers(Phi: np.ndarray, K: int = CHUNK) -> np.ndarray:
    """``Phi^0 .. Phi^K``, shape (K + 1, n, n): the steps inside one chunk."""
    P = np.empty((K + 1,) + Phi.shape)
    P[0] = np.eye(Phi.shape[0])
    for i in range(1, K + 1):
        P[i] = Phi @ P[i - 1]
    return P


def chunk_starts(N: int, events, k_on: int) -> list[int]:
    """Where a chunk of constant dynamics starts: every CHUNK samples, at each event and at switch-on."""
    return sorted(set(range(0, N, CHUNK)) | set(events) | {k_on} - {N})


def noise_samples(scn: LinearScenario, sched: Schedule, seeds) -> np.ndarray:
    """The held noise samples of each seed, shape (len(holds), len(seeds)): seed s draws them from
    ``default_rng(s)``, so a run is reproducible from its seed alone."""
    sigma = math.sqrt(scn.noise.variance)
    return np.column_stack([np.random.default_rng(s).normal(0.0, sigma, len(sched.holds)) for s in seeds])


def propagate(scn: LinearScenario, obs: Observer, seeds=(0,), noise: np.ndarray | None = None
              ) -> tuple[np.ndarray, dict]:
    """Exact response on the grid ``t = 0, dt, ..., T``; returns ``t`` and outputs of shape (len(t), S).

    ``noise`` (shape (len(holds), S)) replaces the seeded noise samples, one column per run; with ``noise``
    given, ``seeds`` is ignored.
    """
    loop = closed_loop(scn, obs)
    _check_stable(loop, obs.name)
    dt, ix = scn.dt, loop.index
    sched = schedule(scn, loop)
    N, k_on = sched.N, sched.k_on
    if noise is None:
        noise = noise_samples(scn, sched, seeds)
    noise = np.asarray(noise, dtype=float)
    if noise.ndim != 2 or noise.shape[0] != len(sched.holds):
        raise ValueError(f"noise must have shape ({len(sched.holds)}, runs): one sample per hold instant; "
                         f"got shape {noise.shape}")
    S = noise.shape[1]
    resets = {k: list(v) for k, v in sched.resets.items()}
    for k, wk in zip(sched.holds, noise):
        resets.setdefault(int(k), []).append((ix["w"], wk))

    powers = [matrix_powers(Phi) for Phi in step_matrices(loop, dt)]
    out = [np.einsum("on,knm->kom", rows, P[:CHUNK]) for rows, P in zip(loop.rows, powers)]

    starts = chunk_starts(N, resets, k_on)
    ends = starts[1:] + [N]
    X = np.zeros((loop.M[0].shape[0], S))
    X_start = np.empty((len(starts),) + X.shape)
    for c, (a, b) in enumerate(zip(starts, ends)):
        for idx, value in resets.get(a, ()):
            X[idx] = value
        X_start[c] = X
        X = powers[int(a >= k_on)][b - a] @ X

    Y = np.empty((N + 1, len(OUTPUTS), S))
    starts, ends = np.array(starts), np.array(ends)
    for mode in (0, 1):
        sel = np.flatnonzero((starts >= k_on) == bool(mode))
        if sel.size == 0:
            continue
        lengths = ends[sel] - starts[sel]
        K = int(lengths.max())
        block = np.einsum("kon,cns->ckos", out[mode][:K], X_start[sel])
        keep = np.arange(K)[None, :] < lengths[:, None]
        Y[(starts[sel][:, None] + np.arange(K)[None, :])[keep]] = block[keep]
    Y[N] = loop.rows[int(N >= k_on)] @ X
    if not np.all(np.isfinite(Y)):
        bad = np.argmax(~np.isfinite(Y).all(axis=(1, 2)))
        raise FloatingPointError(f"simulation with {obs.name} diverged: non-finite values from t={bad * dt:.4g} s")
    tau = np.abs(Y[:, OUTPUTS.index("tau")]).max(axis=1)
    if tau.max() > scn.controller.tau_max:  # the exact propagation is valid only while the torque is unsaturated
        k = int(np.argmax(tau > scn.controller.tau_max))
        raise ValueError(f"|tau| reaches {tau.max():.4g} > controller.tau_max={scn.controller.tau_max} at "
                         f"t={k * dt:.4g} s: the linear scenario's exact propagation does not model saturation")
    t = np.arange(N + 1) * dt
    return t, {name: Y[:, i, :] for i, name in enumerate(OUTPUTS)}
