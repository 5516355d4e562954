"""The paper's experiment replayed on the MuJoCo mount: each simulation's :class:`ADRCPolicy` in closed loop on
:class:`adrc_mj.mount.engine.MountEngine`, N replays in one compiled batch.

Each control period: the controller reads the encoder, runs eq. (3) from its observer's estimates, the engine holds
the torque over the physics substeps (LuGre friction through ``qfrc_applied``, disturbance, current loop,
saturation), reads the encoder, and the observer is fed the torque actually applied. ``adrc-mj table 3``, the
sweeps, :func:`adrc_mj.simulate` and the gymnasium envs all run this engine, so their numbers cannot drift apart.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from adrc_mj.core.observers import Unstable, check_omega, parse_name
from adrc_mj.core.overrides import with_overrides
from adrc_mj.core.validation import check_budget, check_time
from adrc_mj.mount import engine
from adrc_mj.mount.layout import DIVERGED, FAILED, S_K, S_STATUS, SIGNALS
from adrc_mj.mount.params import TORQUE_LIMIT
from adrc_mj.mount.policy import ADRCPolicy
from adrc_mj.mount.scenario import MountScenario, mount_scenario

COSTS = ("J_e", "J_u", "J_e_arcsec", "J_e_int", "J_u_int", "saturated")
STATUSES = ("ok", "saturated", "diverged", "unstable", "failed")
#: least wall time of one simulation-period on the engine (one RK4 substep, all cores of a fast machine): a request
#: refused at this speed would surely run past the time limit
SECONDS_PER_PERIOD = 1e-6
#: replays per compiled batch on a cluster: enough to keep a worker's core busy, few enough to lose on a kill
MOUNT_BATCH = 64


class Diverged(FloatingPointError):
    """The closed loop lost the reference: |e| passed the scenario's divergence limit."""

    def __init__(self, observer, omega_o, t, message):
        super().__init__(f"mount replay with {observer} at omega_o={omega_o:g} {message}")
        self.t = t


@dataclass
class ReplayResult:
    """One replay: its run, ``status`` (one of :data:`STATUSES`), Table 3's ``costs`` (None unless the run
    finished: status ok or saturated), ``error`` (why it did not), the control ``periods`` it ran, and with
    ``record`` the time ``t`` (end of each control period) and the ``signals`` of
    :data:`adrc_mj.mount.layout.SIGNALS`."""

    run: dict
    status: str
    costs: dict | None = None
    error: str | None = None
    periods: int = 0
    t: np.ndarray | None = field(default=None, repr=False)
    signals: dict | None = field(default=None, repr=False)


def replay_scenario(scenario="mount", overrides: dict | None = None) -> MountScenario:
    """The mount scenario with ``overrides``, its torque limit made finite (:data:`TORQUE_LIMIT` where the
    scenario has none): the policy's actions are fractions of it."""
    scn = mount_scenario(scenario, overrides)
    if math.isinf(scn.mount.torque_limit):
        scn = with_overrides(scn, {"mount.torque_limit": TORQUE_LIMIT})
    return scn


def noise_seed(seed: int) -> int:
    """The encoder-noise seed of a replay with ``seed``: what the gymnasium env's ``reset(seed=seed)`` draws,
    so that a replay and an env episode with the same seed see the same noise."""
    return int(np.random.default_rng(seed).integers(2**63))


def _check_run(run, k: int) -> dict:
    if not isinstance(run, dict):
        raise ValueError(f"runs[{k}] = {run!r} is not allowed: a dict with keys observer, omega_o and optional "
                         f"overrides, seed")
    unknown = set(run) - {"observer", "omega_o", "overrides", "seed", "scenario", "record", "observer_el",
                          "omega_o_el"}
    if unknown or "observer" not in run or "omega_o" not in run:
        raise ValueError(f"runs[{k}] = {run!r}: keys observer and omega_o are required, overrides, seed, "
                         f"scenario, record, observer_el and omega_o_el optional"
                         + (f"; unknown {sorted(unknown)}" if unknown else ""))
    parse_name(run["observer"])
    w, seed = run["omega_o"], run.get("seed", 0)
    check_omega(w, f"runs[{k}]: omega_o")
    el = {"observer_el": run.get("observer_el", run["observer"]), "omega_o_el": run.get("omega_o_el", w)}
    parse_name(el["observer_el"])
    check_omega(el["omega_o_el"], f"runs[{k}]: omega_o_el")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"runs[{k}]: seed={seed!r} is not allowed: an integer >= 0")
    overrides = run.get("overrides") or {}
    if not isinstance(overrides, dict):
        raise ValueError(f"runs[{k}]: overrides={overrides!r} is not allowed: a dict of dotted keys")
    out = {"observer": run["observer"], "omega_o": float(w), "overrides": dict(overrides), "seed": int(seed)}
    if "observer_el" in run or "omega_o_el" in run:  # both axes: the elevation's observer (default: the azimuth's)
        out.update(observer_el=el["observer_el"], omega_o_el=float(el["omega_o_el"]))
    if "scenario" in run:
        out["scenario"] = run["scenario"]
    if run.get("record"):
        out["record"] = True
    return out


def replay_many(runs, nthread: int | None = None, record: bool = False, scenario="mount",
                progress=None) -> list[ReplayResult]:
    """Replay every run of ``runs`` (dicts with ``observer``, ``omega_o``, optional ``overrides``, the mount's
    dotted keys, ``seed``, ``scenario``, a name or :class:`MountScenario` in place of the ``scenario`` argument,
    ``record``, a trace for this run alone, and on the sky ``observer_el``, ``omega_o_el``, the elevation's, by
    default the azimuth's) as one compiled batch on ``nthread`` threads (None: one per core); the results come in
    the same order. Each simulation gets bit for bit what it gets alone. A two-axis run's costs add
    :data:`adrc_mj.mount.layout.SKY_COSTS`.

    A run whose observer is unstable has status ``unstable``; one that loses the reference, ``diverged``; one that
    MuJoCo reset, ``failed``: their ``costs`` are None. ``progress(n)`` is called with the control periods done.
    A request beyond the time or memory limits (:mod:`adrc_mj.core.validation`: ``ADRC_MJ_MAX_SECONDS``,
    ``ADRC_MJ_MAX_MEMORY``) is refused before anything is built.
    """
    if isinstance(runs, dict) or not hasattr(runs, "__len__"):
        raise ValueError("runs must be a list of dicts" + (", got one dict: wrap it in a list"
                                                            if isinstance(runs, dict) else f", got {runs!r}"))
    if progress is not None and not callable(progress):
        raise ValueError(f"progress={progress!r} is not allowed: a function of the control periods done, or None")
    engine.check_memory(len(runs), 1)  # a million runs is refused here, not after a million policies
    runs = [_check_run(r, k) for k, r in enumerate(runs)]
    scenarios = [replay_scenario(run.get("scenario", scenario), run["overrides"]) for run in runs]
    traces = [bool(record or run.get("record")) for run in runs]
    periods = [int(round(scn.T / scn.mount.Ts)) for scn in scenarios]
    check_time("the replay request (T / Ts summed over the runs)", sum(periods), SECONDS_PER_PERIOD)
    check_budget("the replays' traces", sum(n for n, tr in zip(periods, traces) if tr), len(SIGNALS) * 8)
    results: list[ReplayResult | None] = [None] * len(runs)
    groups: dict = {}  # one batch per (Ts, periods, trace): the engine steps its simulations in lockstep
    for k, (run, scn) in enumerate(zip(runs, scenarios)):
        try:
            policy = [ADRCPolicy.for_scenario(scn, run["observer"], run["omega_o"])]
            if scn.both_axes:
                policy.append(ADRCPolicy.for_scenario(scn, run.get("observer_el", run["observer"]),
                                                      run.get("omega_o_el", run["omega_o"]), axis="el"))
        except Unstable as err:
            results[k] = ReplayResult(run, "unstable", error=str(err))
            continue
        groups.setdefault((scn.mount.Ts, periods[k], traces[k], scn.both_axes), []).append((k, scn, policy))
    with engine.threads(nthread):
        for (Ts, n, trace, both), members in groups.items():
            eng = engine.MountEngine([scn for _, scn, _ in members], record=n if trace else 0)
            eng.reset(seeds=[noise_seed(runs[k]["seed"]) for k, _, _ in members])
            rows = [p[0] for _, _, p in members] + ([p[1] for _, _, p in members] if both else [])
            eng.run(ADRCPolicy.stack(rows).rows, n, progress)
            t = np.arange(1, n + 1) * Ts
            for i, (k, _, _) in enumerate(members):
                results[k] = _result(eng, i, runs[k], t if trace else None)
    return results


def _result(eng, i: int, run: dict, t) -> ReplayResult:
    status = int(eng.S[i, S_STATUS])
    periods = int(eng.S[i, S_K])
    signals = eng.trace(i) if t is not None else None
    tt = t[: len(signals["q"])] if t is not None else None
    if status in (DIVERGED, FAILED):
        return ReplayResult(run, "diverged" if status == DIVERGED else "failed", error=eng.failure(i),
                            periods=periods, t=tt, signals=signals)
    costs = {k: float(v[i]) for k, v in eng.costs().items()}
    if eng.scenarios[i].both_axes:
        costs.update({k: float(v[i]) for k, v in eng.sky_costs().items()})
    saturated = costs["saturated"] > 0 or costs.get("saturated_el", 0.0) > 0
    return ReplayResult(run, "saturated" if saturated else "ok", costs, periods=periods, t=tt, signals=signals)


def replay_chunks(runs: list[dict], backend: str = "local") -> list:
    """:func:`replay_many` of ``runs`` under the active backend (inside
    :func:`adrc_mj.core.backends.parallel_backend`), in order: in this process on every core (``local``), or in
    batches of :data:`MOUNT_BATCH`, one per task on one thread each (``dask``, ``ray``)."""
    if backend == "local":
        return replay_many(runs)
    chunks = [runs[i:i + MOUNT_BATCH] for i in range(0, len(runs), MOUNT_BATCH)]
    if backend == "ray":
        import ray
        task = ray.remote(num_cpus=1)(replay_many)
        parts = ray.get([task.remote(c, nthread=1) for c in chunks])
    else:
        import joblib
        parts = joblib.Parallel()(joblib.delayed(replay_many)(c, nthread=1) for c in chunks)
    return [r for part in parts for r in part]
