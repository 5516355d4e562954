"""The paper's simulation study as one linear, piecewise time-invariant closed loop, propagated exactly, and its
cost integrals.

Plant, reference filter, disturbance (a harmonic oscillator switched on at its start time), held measurement
noise and the observer are stacked in one state ``X`` with ``X' = M X``. ``M`` changes once (controller switched
on at ``t_on``); between events (switch-on, disturbance start, reference step, each new noise sample) the solution
is ``X(t_a + s) = expm(M s) X(t_a)``: exact, whatever the observer bandwidth.

The run is cut into chunks of constant dynamics, at every event and every ``CHUNK`` output steps. Sequential work
is one small matrix product per chunk, for all noise seeds at once: it gives the state at each chunk start, after
the chunk's resets. Everything else comes from those states by batched products with precomputed rows:

* :func:`trace`, the time histories on the output grid ``t = 0, dt, ..., T`` (right-continuous at events);
* :func:`costs`, integrated chunk by chunk by Simpson's rule on a cost grid ``h = dt / m``, with ``m``
  (:func:`substeps`) set by the loop's fastest mode; ``dt`` itself is only the output grid. No rule spans a
  discontinuity: a chunk's last sample is the one-sided limit before the next chunk's resets. The integrals of
  ``|.|`` have no closed form. ``int tau^2`` has one per chunk (``X^T Q X`` with the torque's Gramian ``Q``), but
  in the observers' high-gain coordinates ``tau`` is a small difference of large terms that the quadratic form
  loses (2 % off for ESO n=3 at omega_o = 1e4 in sim-clean); samples, ``tau`` first and its square after, keep it.

An observer that is not LTI (TESO, NESO, a user's :class:`~adrc_mj.core.observers.NonlinearObserver`) has no
``expm``: :func:`integrate` steps the same loop, chunk by chunk and with the same events, by RK4 on the cost grid
(:func:`adrc_mj.core.nonlinear.loop_steps`), and integrates the same costs by the same rule from its states.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm

from adrc_mj.core import metrics
from adrc_mj.core.observers import NonlinearObserver, Observer, Unstable
from adrc_mj.core.validation import check_budget, check_time
from adrc_mj.study.scenarios import LinearScenario

CHUNK = 256
OUTPUTS = ("q", "q_d", "e", "y", "tau", "tau_star", "f", "f_ref", "f_hat", "e_hat", "e_dot_hat")
# Largest |lambda| h on the cost grid, for the loop's fastest mode. Each new noise sample starts a transient of
# the fastest modes, across which |f - f_hat| (and its expectation, through a standard deviation) varies faster
# than those modes: Simpson's rule converges there only about as h^3. At |lambda| h = H_MAX the worst of the six
# observers in sim-noisy (ESO n=3's J_f) is 2e-4 from its converged value, the others within 2e-5; on the old
# 1 ms output grid (|lambda| h = 0.67) the trapezoid was 4 % off.
H_MAX = 0.1
_TAU = metrics.COSTS.index("J_u")  # the one cost of a square; the others integrate |.|
_BATCH = 1 << 16  # values per batched product on the cost grid: half a megabyte, which stays in the cache


@dataclass(frozen=True)
class ClosedLoop:
    """``X' = M[mode] X`` (mode 0: controller off, 1: on), the output rows ``Y = rows[mode] X`` and the cost
    signals' rows ``cost_rows[mode]`` (in the order of :data:`metrics.COSTS`)."""

    M: tuple[np.ndarray, np.ndarray]
    rows: tuple[np.ndarray, np.ndarray]
    index: dict  # state name -> slice or int
    cost_rows: tuple[np.ndarray, np.ndarray]


def closed_loop(scn: LinearScenario, obs: Observer) -> ClosedLoop:
    obs = obs.continuous("the exact propagation")  # a nonlinear observer is stepped instead (integrate)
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

    Ms, rows, cost_rows = [], [], []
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
        cost_rows.append(np.array(metrics.cost_signals(outputs)))
    return ClosedLoop(tuple(Ms), tuple(rows), ix, tuple(cost_rows))


def _grid_index(t: float, dt: float, what: str) -> int:
    k = round(t / dt)
    if abs(k * dt - t) > 1e-9 * max(1.0, abs(t)):
        raise ValueError(f"{what}={t} is not a multiple of the output step dt={dt}; choose a dt that divides it")
    return k


def check_stable(loop: ClosedLoop, obs_name: str):
    """Unstable unless plant and observer under the controller are Hurwitz."""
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


def check_request(scn: LinearScenario, n_seeds: int, seconds_per_sample: float = 1e-8,
                  bytes_per_sample: float = 0.0) -> None:
    """Refuse a run out of proportion (a huge T, a tiny dt) before anything is allocated or run: ValueError
    naming T, dt and the estimate (:func:`validation.check_time`, :func:`validation.check_budget`). The costs
    per output sample are lower bounds, so that only the surely too large is refused."""
    n = scn.T / scn.dt * n_seeds
    what = f"T={scn.T:g}, dt={scn.dt:g} with {n_seeds} seed(s) ({n:.3g} output samples)"
    check_time(what, n, seconds_per_sample)
    check_budget(what, n, bytes_per_sample)


def schedule(scn: LinearScenario, loop: ClosedLoop) -> Schedule:
    dt, ix = scn.dt, loop.index
    N = _grid_index(scn.T, dt, "T")
    resets: dict[int, list] = {}

    def event(t, what):  # the grid index of an event at time t; N (never) for one at or after T
        return _grid_index(t, dt, what) if t < scn.T else N

    def at(k, idx, value):
        if k < N:
            resets.setdefault(k, []).append((idx, value))

    at(event(scn.reference.step_time, "reference.step_time"), ix["r"], scn.reference.amplitude)
    k_dist = event(scn.disturbance.start, "disturbance.start")
    at(k_dist, ix["s"], math.sin(scn.disturbance.omega * k_dist * dt))
    at(k_dist, ix["c"], math.cos(scn.disturbance.omega * k_dist * dt))
    holds = np.zeros(0, dtype=int)
    if scn.noise.variance > 0:
        if scn.noise.hold < dt:
            raise ValueError(f"noise.hold={scn.noise.hold!r} is not allowed: at least the output step dt={dt} "
                             f"(each noise sample is held for a whole number of output steps)")
        holds = np.arange(0, N, event(scn.noise.hold, "noise.hold") if scn.noise.hold < scn.T else N)
    return Schedule(N, event(scn.controller.t_on, "controller.t_on"), resets, holds)


def chunk_starts(N: int, events, k_on: int) -> list[int]:
    """Where a chunk of constant dynamics starts: every CHUNK samples, at each event and at switch-on."""
    return sorted(set(range(0, N, CHUNK)) | set(events) | {k_on} - {N})


def noise_samples(scn: LinearScenario, sched: Schedule, seeds) -> np.ndarray:
    """The held noise samples of each seed, shape (len(holds), len(seeds)): seed s draws them from
    ``default_rng(s)``, so a run is reproducible from its seed alone."""
    sigma = math.sqrt(scn.noise.variance)
    return np.column_stack([np.random.default_rng(s).normal(0.0, sigma, len(sched.holds)) for s in seeds])


@functools.cache
def _blas():
    from threadpoolctl import ThreadpoolController  # made once: it inspects every loaded library

    return ThreadpoolController()


def one_blas_thread():
    """Context that runs BLAS on one thread. The products here are of 10-20 state matrices: a second thread
    only adds hand-over (expm stalled up to 15 ms at random on two) and takes the core a parallel sweep needs."""
    return _blas().limit(limits=1, user_api="blas")


@dataclass(frozen=True)
class Run:
    """A propagated run: its chunks (start on the output grid, length in output steps, mode) and the state at
    each chunk start after its resets, ``X[c, :, s]`` for chunk c of run s; ``X_end`` is the state at ``T``.
    ``jumps[(mode, L)]`` is the transition over ``L`` output steps, ``step`` the one over one; ``grid`` the
    quadrature of its costs."""

    scn: LinearScenario
    loop: ClosedLoop
    sched: Schedule
    starts: np.ndarray
    lengths: np.ndarray
    modes: np.ndarray
    X: np.ndarray
    X_end: np.ndarray
    step: tuple[np.ndarray, np.ndarray]
    jumps: dict = field(repr=False)
    grid: CostGrid = field(repr=False)

    def groups(self):
        """``(mode, L, chunks)`` for each set of chunks with one mode and one length: they share every row."""
        key = self.modes * (int(self.lengths.max()) + 1) + self.lengths
        for k in np.unique(key):
            sel = np.flatnonzero(key == k)
            yield int(self.modes[sel[0]]), int(self.lengths[sel[0]]), sel


def propagate(scn: LinearScenario, obs: Observer, seeds=(0,), noise: np.ndarray | None = None) -> Run:
    """The exact run of ``obs`` in ``scn`` for each seed (or each column of ``noise``, shape (len(holds), runs),
    which replaces the seeded samples; ``seeds`` is then ignored)."""
    loop = closed_loop(scn, obs)
    check_stable(loop, obs.name)
    sched = schedule(scn, loop)
    if noise is None:
        noise = noise_samples(scn, sched, seeds)
    noise = np.asarray(noise, dtype=float)
    if noise.ndim != 2 or noise.shape[0] != len(sched.holds):
        raise ValueError(f"noise must have shape ({len(sched.holds)}, runs): one sample per hold instant; "
                         f"got shape {noise.shape}")
    return propagate_loop(scn, loop, sched, noise, obs.name)


def propagate_loop(scn: LinearScenario, loop: ClosedLoop, sched: Schedule, noise: np.ndarray,
                   name: str = "the loop") -> Run:
    """The chunk-start states of ``loop`` under ``sched``, one run per column of ``noise``."""
    dt, N = scn.dt, sched.N
    starts = np.array(chunk_starts(N, set(sched.resets) | set(sched.holds.tolist()), sched.k_on))
    lengths = np.diff(np.r_[starts, N])
    modes = (starts >= sched.k_on).astype(int)
    drawn = np.searchsorted(sched.holds, starts)  # the noise sample a chunk starting at a hold instant draws
    drawn = np.where(np.isin(starts, sched.holds), drawn, -1).tolist()
    grid = CostGrid(loop, dt)
    step = tuple(np.linalg.matrix_power(sub, grid.m) for sub in grid.step)  # the output step: m cost-grid steps
    keys = list(zip(modes.tolist(), lengths.tolist()))
    jumps = {key: np.linalg.matrix_power(step[key[0]], key[1]) for key in set(keys)}
    iw = loop.index["w"]
    Xs = np.zeros((len(starts), loop.M[0].shape[0], noise.shape[1]))
    # the one sequential loop of a run: the chunk's resets in place, then one product into the next chunk
    for c, (a, key, j) in enumerate(zip(starts.tolist(), keys, drawn)):
        X = Xs[c]
        for idx, value in sched.resets.get(a, ()):
            X[idx] = value
        if j >= 0:
            X[iw] = noise[j]
        if c + 1 < len(starts):
            np.matmul(jumps[key], X, out=Xs[c + 1])
    X_end = jumps[keys[-1]] @ Xs[-1]
    finite = np.isfinite(Xs).all(axis=(1, 2))
    if not (finite.all() and np.isfinite(X_end).all()):
        t = starts[np.argmin(finite)] * dt if not finite.all() else scn.T
        raise FloatingPointError(f"simulation with {name} diverged: non-finite values from t={t:.4g} s")
    return Run(scn, loop, sched, starts, lengths, modes, Xs, X_end, step, jumps, grid)


def row_powers(rows: np.ndarray, step: np.ndarray, K: int) -> np.ndarray:
    """``rows @ step^i`` for i = 0..K, shape (K + 1, p, n) for rows (p, n), by doubling: log2(K) products."""
    p, n = rows.shape
    out = np.empty((K + 1, p, n))
    out[0] = rows
    flat = out.reshape(-1, n)  # the stack as one matrix: each doubling is a single product
    done, power = 1, step
    while done <= K:
        take = min(done, K + 1 - done)
        np.matmul(flat[:take * p], power, out=flat[done * p:(done + take) * p])
        done += take
        power = power @ power
    return out


def trace(run: Run) -> tuple[np.ndarray, dict]:
    """``t = 0, dt, ..., T`` and the outputs on it, each of shape (len(t), runs)."""
    loop, N, k_on = run.loop, run.sched.N, run.sched.k_on
    out = {mode: row_powers(loop.rows[mode], run.step[mode], int(run.lengths[run.modes == mode].max()))
           for mode in np.unique(run.modes).tolist()}
    _, n, S = run.X.shape
    Y = np.empty((N + 1, len(OUTPUTS), S))
    for c, (a, L, mode) in enumerate(zip(run.starts.tolist(), run.lengths.tolist(), run.modes.tolist())):
        # one product per chunk, written in place: (L outputs x n) @ (n x runs) into Y's contiguous rows a..a+L
        np.matmul(out[mode][:L].reshape(-1, n), run.X[c], out=Y[a:a + L].reshape(-1, S))
    Y[N] = loop.rows[int(N >= k_on)] @ run.X_end
    return np.arange(N + 1) * run.scn.dt, {name: Y[:, i] for i, name in enumerate(OUTPUTS)}


def substeps(loop: ClosedLoop, dt: float) -> int:
    """Cost-grid steps per output step: enough that the loop's fastest mode has ``|lambda| h <= H_MAX``."""
    fastest = max(float(np.abs(np.linalg.eigvals(M)).max()) for M in loop.M)
    return max(1, math.ceil(fastest * dt / H_MAX * (1 - 1e-12)))  # an exact multiple is not rounded up


class CostGrid:
    """The quadrature of one loop's costs: ``m`` sub-steps of ``h = dt / m`` per output step, and per mode the rows
    of the cost signals at sub-steps 0..K, built on first use."""

    def __init__(self, loop: ClosedLoop, dt: float):
        self.loop, self.m = loop, substeps(loop, dt)
        self.h = dt / self.m
        self.step = tuple(expm(M * self.h) for M in loop.M)
        self._rows: dict = {}  # mode -> rows at sub-steps 0..K for the largest K asked, shape (4, K + 1, n)

    def rows(self, mode: int, K: int) -> np.ndarray:
        """The cost signals' rows (in the order of :data:`metrics.COSTS`) at sub-steps 0..K, shape (4, K + 1, n):
        signal-major, so that each signal's rows are one matrix and its samples come out contiguous."""
        rows = self._rows.get(mode)
        if rows is None or rows.shape[1] <= K:
            p, n = self.loop.cost_rows[mode].shape  # a loop as fast as omega_o = 1e8 needs ~1e8 sub-steps a second
            check_budget(f"the cost grid of {K + 1:,} sub-steps of h = {self.h:.3g} s (the loop's fastest mode "
                         f"resolved)", K + 1, 2 * p * n * 8)  # the powers and their transposed copy
            powers = row_powers(self.loop.cost_rows[mode], self.step[mode], K)
            self._rows[mode] = rows = np.ascontiguousarray(powers.transpose(1, 0, 2))
        return rows[:, :K + 1]

    def weights(self, L: int) -> np.ndarray:
        """Quadrature weights of the ``L m + 1`` cost-grid samples of a chunk of ``L`` output steps."""
        return self.h * metrics.simpson_weights(L * self.m)

    def batches(self, run: Run, width: int | None = None):
        """``(mode, L, chunks)`` for groups of chunks of one mode and length small enough for one batched
        product on the cost grid, of ``width`` values per sample and chunk (default: every cost of every run)."""
        width = width or len(metrics.COSTS) * run.X.shape[2]
        for mode in np.unique(run.modes).tolist():  # rows for the longest chunk first: the others are its slices
            self.rows(mode, int(run.lengths[run.modes == mode].max()) * self.m)
        for mode, L, sel in run.groups():
            size = max(1, _BATCH // ((L * self.m + 1) * width))
            for i in range(0, len(sel), size):
                yield mode, L, sel[i:i + size]


def costs(run: Run) -> dict:
    """``J_e, J_u, J_f, J_f_true`` of each run, arrays of shape (runs,); see the module doc for the quadrature.
    ValueError where |tau| reaches ``controller.tau_max``: the exact propagation does not model saturation."""
    grid, (_, n, S) = run.grid, run.X.shape
    J = np.zeros((len(metrics.COSTS), S))
    tau_max, first, peak = run.scn.controller.tau_max, math.inf, 0.0
    for mode, L, sel in grid.batches(run):
        rows = grid.rows(mode, L * grid.m)
        X = run.X[sel].transpose(1, 0, 2).reshape(n, -1)  # (n, chunks x runs): one product for the batch
        V = np.abs(np.matmul(rows, X))  # (signals, samples, chunks x runs): one product per signal
        if math.isfinite(tau_max):  # checked on the cost grid, which sees the peaks between output samples
            tau = V[_TAU].reshape(-1, len(sel), S).max(axis=2)
            i, c = np.nonzero(tau > tau_max)
            if i.size:
                first = min(first, float(((run.starts[sel[c]] + i / grid.m) * run.scn.dt).min()))
                peak = max(peak, float(tau.max()))
        V[_TAU] *= V[_TAU]
        J += (grid.weights(L) @ V).reshape(len(metrics.COSTS), len(sel), S).sum(axis=1)
    if first < math.inf:
        raise ValueError(f"|tau| reaches controller.tau_max={tau_max} at t={first:.4g} s (and up to {peak:.4g}): "
                         f"the linear scenario's exact propagation does not model saturation")
    return dict(zip(metrics.COSTS, J))


def integrate(scn: LinearScenario, obs: NonlinearObserver, seeds=(0,), want_trace: bool = True):
    """The run of a nonlinear or time-varying observer, stepped: ``(costs, t, outputs, h)`` as :func:`costs` and
    :func:`trace` give them for an LTI one (``t`` None and ``outputs`` empty without ``want_trace``), ``h`` the
    step of its RK4 and cost grid, ``|lambda| h <= H_MAX`` for the observer's ``rate`` and the rest of the loop."""
    from adrc_mj.core import nonlinear

    m = obs.size
    frozen = Observer(obs.name, m, obs.omega_o, np.zeros((m, m)), np.zeros((m, 2)), obs.C)  # rows set by rhs
    loop = closed_loop(scn, frozen)
    sched = schedule(scn, loop)
    noise = noise_samples(scn, sched, seeds)
    dt, N, ix = scn.dt, sched.N, loop.index
    fastest = max([obs.rate] + [float(np.abs(np.linalg.eigvals(M)).max()) for M in loop.M])
    sub = max(1, math.ceil(fastest * dt / H_MAX * (1 - 1e-12)))
    h = dt / sub
    iy, itau = OUTPUTS.index("y"), OUTPUTS.index("tau")
    ry = [np.ascontiguousarray(r[iy]) for r in loop.rows]
    ru = [np.ascontiguousarray(r[itau] / scn.controller.J_hat) for r in loop.rows]
    M = [np.ascontiguousarray(Mi) for Mi in loop.M]
    addr, io = obs.address(), ix["obs"].start
    starts = np.array(chunk_starts(N, set(sched.resets) | set(sched.holds.tolist()), sched.k_on))
    lengths, held = np.diff(np.r_[starts, N]), set(sched.holds.tolist())
    runs = noise.shape[1]
    X = np.zeros((M[0].shape[0], runs))
    J = np.zeros((len(metrics.COSTS), runs))
    Y = np.empty((N + 1, len(OUTPUTS), runs)) if want_trace else None
    tau_max, first = scn.controller.tau_max, math.inf
    for a, L in zip(starts.tolist(), lengths.tolist()):
        mode = int(a >= sched.k_on)
        for idx, value in sched.resets.get(a, ()):
            X[idx] = value
        if a in held:
            X[ix["w"]] = noise[np.searchsorted(sched.holds, a)]
        out = np.empty((L * sub + 1, X.shape[0], runs))
        nonlinear.loop_steps(addr, obs.params, M[mode], ry[mode], ru[mode], io, m, X, a * dt, h, out)
        if not np.isfinite(out).all():
            t = (a + np.argmin(np.isfinite(out).all(axis=(1, 2))) / sub) * dt
            raise FloatingPointError(f"simulation with {obs.name} diverged: non-finite values from t={t:.4g} s")
        V = np.abs(np.einsum("cn,knr->ckr", loop.cost_rows[mode], out))
        if math.isfinite(tau_max) and (V[_TAU] > tau_max).any():
            first = min(first, (a + np.argmax((V[_TAU] > tau_max).any(axis=1)) / sub) * dt)
        V[_TAU] *= V[_TAU]
        J += np.einsum("k,ckr->cr", h * metrics.simpson_weights(L * sub), V)
        if want_trace:
            Y[a:a + L] = np.einsum("on,knr->kor", loop.rows[mode], out[:L * sub:sub])
        X = out[-1]
    if first < math.inf:
        raise ValueError(f"|tau| reaches controller.tau_max={tau_max} at t={first:.4g} s: the linear scenario "
                         f"does not model saturation")
    if not want_trace:
        return dict(zip(metrics.COSTS, J)), None, {}, h
    Y[N] = loop.rows[int(N >= sched.k_on)] @ X
    return dict(zip(metrics.COSTS, J)), np.arange(N + 1) * dt, {n: Y[:, i] for i, n in enumerate(OUTPUTS)}, h
