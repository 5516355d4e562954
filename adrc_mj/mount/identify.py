"""Identify the mount's unknowns (:data:`UNKNOWNS`) from the paper's experiment.

The data are Table 3 (J_e and J_u of each observer at the authors' omega_o) and two qualitative findings about
AM RESO: at omega_o = 450 it works, with a closed-loop peak of the error spectrum near 75 rad/s, and for some
other gains it destabilises the loop. The residuals, in units of their scatter:

* ``log(J_model / J_paper) / SIGMA`` for every J_e and J_u of the fitted observers (a run that does not finish
  counts :data:`FAIL` per cell);
* the distance of AM RESO's error-spectrum peak (largest amplitude in 50-110 rad/s, t >= t_from) from the band
  70-80 rad/s, over 2.5 rad/s;
* 2 if AM RESO at neither probe bandwidth (:data:`PROBES`, where the observer alone is stable) destabilises:
  diverges, saturates, or triples its J_e at 450; else 0;
* the prior, ``(x - x_nominal) / prior`` per unknown in its fitted coordinate (log where marked).

The loss is half their sum of squares. The optimiser is scipy's ``differential_evolution`` (bounded, a
population, so in effect many starts; the nominal model is one of its members), each generation one batch of
replays on the compiled engine, then ``least_squares`` (trust region reflective, bounded) from the best three
distinct members, its finite-difference Jacobian one batch too. Replays run :data:`FIT_T` = 10 s during the fit
(t >= 5 s is one period of the reference: the costs differ by 1-3 % from 20 s runs, well inside SIGMA); the
reported model is re-run at the scenario's own 20 s. Every evaluation is appended to a JSON Lines log: a killed
identification reruns the same optimiser path and takes each known evaluation from the log, so it resumes to the
same result.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from adrc_mj.core.backends import BACKENDS
from adrc_mj.core.metrics import amplitude_spectrum
from adrc_mj.core.observers import OBSERVERS, parse_name
from adrc_mj.core.overrides import with_overrides
from adrc_mj.core.paper import paper_row
from adrc_mj.core.validation import check_number, check_time
from adrc_mj.mount.replay import SECONDS_PER_PERIOD, replay_chunks, replay_many
from adrc_mj.mount.scenario import ESTIMATED, MountScenario

@dataclass(frozen=True)
class Unknown:
    """One parameter of the experiment that the paper does not give: its nominal value, physical bounds, the
    prior's width (in the fitted coordinate: log for ``log=True``, else the value itself) and why."""

    nominal: float
    low: float
    high: float
    prior: float
    log: bool
    reason: str


#: Every parameter of the experiment's replay that the paper does not give (issue 10), with its bounds and prior.
UNKNOWNS = {
    "J": Unknown(30.0, 27.0, 33.0, 0.05, True,
                 "total vertical inertia (kg m^2): the authors identified J_hat = 30; an identification of a large "
                 "mount is good to about 10 %"),
    "load_share": Unknown(0.2, 0.16, 0.6, 0.5, True,
                          "share of the inertia past the compliance (fork and tube): at least the fork's own parts "
                          "(4.03 kg m^2, 0.15 of the least J); a direct-drive rotor and turntable usually carry "
                          "most of a fork mount's azimuth inertia"),
    "mode": Unknown(75.0, 40.0, 150.0, 0.5, True,
                    "free (two-mass) mode of the vertical axis (rad/s): 6-24 Hz brackets 0.5 m class fork mounts; "
                    "the paper's 75 rad/s is a closed-loop error peak, not this mode"),
    "zeta": Unknown(0.03, 0.005, 0.2, 1.0, True,
                    "damping ratio of that mode: 0.5-5 % is usual for bolted steel structures, up to 20 % with "
                    "bearing and cable damping"),
    "dist_amplitude": Unknown(0.2, 0.02, 2.0, 1.0, True,
                              "amplitude of the 46.9 rad/s disturbance (N m): its source is unknown; 1-100 % of "
                              "the Coulomb friction torque"),
    "dist_load_share": Unknown(0.0, 0.0, 1.0, 0.5, False,
                               "share of the disturbance that acts on the load (past the compliance) rather than "
                               "on the motor: 0 for motor torque ripple, 1 for wind or tube-mounted machinery"),
    "noise_std": Unknown(0.0, 0.0, 5e-8, 2.5e-8, False,
                         "encoder noise (rad RMS): the paper found the experiment consistent with noise-free "
                         "simulation; a 32-bit encoder's quantum is 1.5e-9 rad, interpolation noise rarely tops "
                         "5e-8"),
    "delay": Unknown(0.0, 0.0, 1.0, 0.5, False,
                     "computation delay as a fraction of the 1 ms sample: 0 for a command applied at once, 1 for a "
                     "full sample of computation and communication"),
    "tau_i": Unknown(0.0, 0.0, 1e-3, 5e-4, False,
                     "current-loop time constant (s): the paper calls the current loop much faster than the "
                     "mechanics and neglects it; a PI current loop of a large torque motor closes within 1 ms"),
    "friction_level": Unknown(1.0, 0.7, 1.4, 0.15, True,
                              "the mount's Coulomb, static and bristle friction relative to the controller's LuGre "
                              "model: a model identified on another day is good to about 20 %"),
    "friction_viscous": Unknown(1.0, 0.3, 3.0, 0.5, True,
                                "the mount's viscous friction relative to the model's s2: at 3.6e-4 rad/s it is "
                                "hard to identify, so a factor of 3 either way"),
    "kp": Unknown(4.0, 1.0, 400.0, 1.5, True,
                  "the experiment's kp (unpublished): error poles from 1 to 20 rad/s, below the 46.9 rad/s "
                  "disturbance and the observers; nominal the paper's simulation value"),
    "kd": Unknown(4.0, 1.0, 40.0, 1.0, True,
                  "the experiment's kd (unpublished), same reasoning; nominal the paper's simulation value"),
}


#: the scenario key of each unknown (``delay`` is a fraction of the 1 ms control period)
KEYS = {"J": "mount.axis.J", "load_share": "mount.axis.load_share", "mode": "mount.axis.mode",
        "zeta": "mount.axis.zeta", "dist_amplitude": "mount.disturbance.amplitude",
        "dist_load_share": "mount.disturbance.load_share", "noise_std": "mount.encoder.noise_std",
        "delay": "mount.delay", "tau_i": "mount.tau_i", "friction_level": "mount.friction_az.level",
        "friction_viscous": "mount.friction_az.viscous", "kp": "controller.kp", "kd": "controller.kd"}


@dataclass(frozen=True)
class MountUnknowns:
    """Values of :data:`UNKNOWNS` (defaults: the nominal values); :meth:`scenario` writes them into the
    hand-estimated mount. The controller keeps the nominal LuGre model; the mount's friction is that model
    scaled by ``friction_level`` and ``friction_viscous``."""

    J: float = UNKNOWNS["J"].nominal
    load_share: float = UNKNOWNS["load_share"].nominal
    mode: float = UNKNOWNS["mode"].nominal
    zeta: float = UNKNOWNS["zeta"].nominal
    dist_amplitude: float = UNKNOWNS["dist_amplitude"].nominal
    dist_load_share: float = UNKNOWNS["dist_load_share"].nominal
    noise_std: float = UNKNOWNS["noise_std"].nominal
    delay: float = UNKNOWNS["delay"].nominal
    tau_i: float = UNKNOWNS["tau_i"].nominal
    friction_level: float = UNKNOWNS["friction_level"].nominal
    friction_viscous: float = UNKNOWNS["friction_viscous"].nominal
    kp: float = UNKNOWNS["kp"].nominal
    kd: float = UNKNOWNS["kd"].nominal

    def __post_init__(self):
        for name in UNKNOWNS:
            check_number(f"unknown {name}", getattr(self, name))

    def overrides(self) -> dict:
        """The scenario's dotted keys for these values (the mount's physics is checked where they are set)."""
        return {KEYS[name]: getattr(self, name) * (1e-3 if name == "delay" else 1.0) for name in UNKNOWNS}

    def scenario(self, base: MountScenario | None = None) -> MountScenario:
        """``base`` (default: the hand-estimated mount) with these values."""
        return with_overrides(base or ESTIMATED, self.overrides())

    def vector(self) -> np.ndarray:
        """The values in the fitted coordinates (log where :data:`UNKNOWNS` says so), in :data:`UNKNOWNS` order."""
        return np.array([math.log(getattr(self, n)) if u.log else getattr(self, n) for n, u in UNKNOWNS.items()])

    @classmethod
    def from_vector(cls, x) -> MountUnknowns:
        return cls(**{n: float(math.exp(v) if u.log else v) for (n, u), v in zip(UNKNOWNS.items(), x)})


SIGMA = 0.1
FAIL = 10.0
FIT_T = 10.0
PROBES = (380.0, 600.0)
PEAK_BAND = (70.0, 80.0)
PEAK_SEARCH = (50.0, 110.0)


def paper_targets(observers=OBSERVERS) -> dict:
    """Table 3's J_e (rad) and J_u (N^2 m^2) and the omega_o of each observer."""
    rows = {o: paper_row(3, o) for o in observers}
    return {o: {"omega_o": r["omega_o"], "J_e": r["J_e_1e-6"] * 1e-6, "J_u": r["J_u"]} for o, r in rows.items()}


def _peak(t, e, t_from) -> float:
    k = t >= t_from
    w, amp = amplitude_spectrum(t[k], e[k])
    band = (w >= PEAK_SEARCH[0]) & (w <= PEAK_SEARCH[1])
    return float(w[band][np.argmax(amp[band])])


class Problem:
    """The residuals of the unknowns ``free`` (the others at ``fixed``, default nominal) against ``targets``
    (default Table 3) for the observers ``fit``; evaluations are batched, cached and logged."""

    def __init__(self, fit=OBSERVERS, free=None, fixed: dict | None = None, targets: dict | None = None,
                 T: float = FIT_T, qualitative: bool = True, use_prior: bool = True, log=None, nthread=None,
                 backend: str = "local"):
        self.fit = _names("fit", fit, "observer names")
        for o in self.fit:
            parse_name(o)
            if o not in OBSERVERS:
                raise ValueError(f"--fit observer {o!r} is not allowed: one of Table 3's {', '.join(OBSERVERS)}")
        if not self.fit:
            raise ValueError("--fit is empty: name at least one of Table 3's observers")
        self.free = list(UNKNOWNS) if free is None else _names("free", free, "unknowns")
        bad = [n for n in self.free if n not in UNKNOWNS]
        if bad or not self.free:
            raise ValueError(f"unknown parameter(s) {bad}: known {', '.join(UNKNOWNS)}" if bad else
                             f"--free is empty: name at least one of {', '.join(UNKNOWNS)}")
        self.fixed = MountUnknowns(**(fixed or {}))
        self.targets = targets if targets is not None else paper_targets(self.fit)
        for o in self.fit:
            row = self.targets.get(o) if isinstance(self.targets, dict) else None
            if not isinstance(row, dict) or not all(isinstance(row.get(k), (int, float)) and row[k] > 0
                                                    for k in ("omega_o", "J_e", "J_u")):
                raise ValueError(f"targets must give omega_o, J_e and J_u > 0 for every fitted observer; "
                                 f"{o!r} has {row!r}")
        if backend not in BACKENDS:
            raise ValueError(f"backend={backend!r} is not allowed: one of {', '.join(BACKENDS)}")
        self.T, self.nthread, self.backend = check_number("T", T, 0, strict=True), nthread, backend
        self.qualitative = qualitative and "am-reso" in self.fit
        self.use_prior = bool(use_prior)
        u = [UNKNOWNS[n] for n in self.free]
        self.lower = np.array([math.log(v.low) if v.log else v.low for v in u])
        self.upper = np.array([math.log(v.high) if v.log else v.high for v in u])
        self.x0 = np.array([math.log(v.nominal) if v.log else v.nominal for v in u])
        self.prior = np.array([v.prior for v in u])
        self.cache: dict = {}
        self.visited: dict = {}  # the evaluations this identification asked for, from the log or new, in order
        self.evaluations = 0
        self.log_path = Path(log) if log is not None else None
        if self.log_path is not None:
            self._open_log()

    # ------------------------------------------------------------------ parameters
    def unknowns(self, x) -> MountUnknowns:
        values = {n: getattr(self.fixed, n) for n in UNKNOWNS}
        for n, v in zip(self.free, x):
            values[n] = float(math.exp(v) if UNKNOWNS[n].log else v)
            u = UNKNOWNS[n]  # exp(log(high)) can round just past the bound
            values[n] = min(max(values[n], u.low), u.high)
        return MountUnknowns(**values)

    def config(self) -> dict:
        return {"fit": self.fit, "free": self.free, "fixed": vars(self.fixed), "targets": self.targets,
                "T": self.T, "qualitative": self.qualitative, "prior": self.use_prior, "sigma": SIGMA,
                "probes": PROBES, "bounds": [self.lower.tolist(), self.upper.tolist()]}

    # ------------------------------------------------------------------ the log
    def _open_log(self) -> None:
        path = self.log_path
        if path.exists() and not path.is_file():
            raise ValueError(f"--log {path} is not a regular file (a folder, a pipe or a device): give a file")
        if path.exists() and path.stat().st_size:
            try:
                lines = path.read_text().splitlines()
            except (OSError, UnicodeDecodeError) as err:
                raise ValueError(f"{path}: not an identification log ({err})") from None
            try:
                head = json.loads(lines[0])
            except ValueError:
                raise ValueError(f"{path}: not an identification log (its first line is no JSON)") from None
            if not isinstance(head, dict) or head.get("config") != json.loads(json.dumps(self.config())):
                raise ValueError(f"{path} is the log of another identification (other --fit, parameters or "
                                 f"targets), or no identification log: give a new --log, or delete it to start over")
            for number, line in enumerate(lines[1:], 2):
                try:
                    row = json.loads(line)
                except ValueError:  # a line cut short by a kill: that evaluation is simply redone
                    if number == len(lines):
                        continue
                    raise ValueError(f"{path}: line {number} is no JSON: not an identification log") from None
                if not self._is_row(row):
                    raise ValueError(f"{path}: line {number} is not an evaluation of this identification")
                self.cache[tuple(row["x"])] = row
            path.write_text("".join(line + "\n" for line in lines if _is_json(line)))
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps({"config": self.config()}) + "\n")

    def _is_row(self, row) -> bool:
        """Whether ``row`` is an evaluation as :meth:`evaluate` logs them."""
        return (isinstance(row, dict) and isinstance(row.get("x"), list) and len(row["x"]) == len(self.free)
                and all(isinstance(v, (int, float)) and math.isfinite(v) for v in row["x"])
                and isinstance(row.get("loss"), (int, float)) and isinstance(row.get("residuals"), list))

    def _append(self, rows: list[dict]) -> None:
        if self.log_path is not None:
            with open(self.log_path, "a") as fh:
                for row in rows:
                    fh.write(json.dumps(row) + "\n")
                fh.flush()

    # ------------------------------------------------------------------ evaluation
    def runs(self, u: MountUnknowns, T: float | None = None) -> list[dict]:
        """The replays that evaluate ``u``: each fitted observer at its omega_o (AM RESO with its trace), and AM
        RESO at the probe bandwidths."""
        scn = u.scenario()
        ov = {"T": T or self.T}
        runs = [{"observer": o, "omega_o": self.targets[o]["omega_o"], "scenario": scn, "overrides": ov,
                 "record": o == "am-reso" and self.qualitative} for o in self.fit]
        if self.qualitative:
            runs += [{"observer": "am-reso", "omega_o": w, "scenario": scn, "overrides": ov} for w in PROBES]
        return runs

    def evaluate(self, X) -> list[dict]:
        """Rows (residuals, loss, costs) for the parameter vectors ``X`` (one per row), one batch of replays for
        those not yet known."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        if X.ndim != 2 or X.shape[1] != len(self.free) or not np.isfinite(X).all():
            raise ValueError(f"parameter vectors of shape {X.shape} are not allowed: finite rows of "
                             f"{len(self.free)} values ({', '.join(self.free)})")
        keys = [tuple(float(v) for v in x) for x in X]
        todo = [k for k in dict.fromkeys(keys) if k not in self.cache]
        if todo:
            runs, rows = {}, []
            for k in todo:
                try:
                    runs[k] = self.runs(self.unknowns(k))
                except ValueError as err:  # a model the bounds allow but MuJoCo's physics does not: recorded
                    n = len(_residual_names(self))
                    rows.append({"x": list(k), "costs": {}, "error": str(err), "loss": 0.5 * FAIL**2 * n,
                                 "residuals": [FAIL] * n})
            flat = self._replay([r for rs in runs.values() for r in rs]) if runs else []
            j = 0
            for k, rs in runs.items():
                rows.append(self._row(k, flat[j:j + len(rs)]))
                j += len(rs)
            self.evaluations += len(todo)
            for row in rows:
                self.cache[tuple(row["x"])] = row
            self._append(rows)
        for k in keys:
            self.visited.setdefault(k, self.cache[k])
        return [self.cache[k] for k in keys]

    def _replay(self, runs: list[dict]) -> list:
        if self.backend == "local":
            return replay_many(runs, nthread=self.nthread)
        return replay_chunks(runs, self.backend)

    def _row(self, x, results) -> dict:
        r, costs = [], {}
        base = None
        for o, res in zip(self.fit, results):
            tgt = self.targets[o]
            if res.costs is None:
                r += [FAIL, FAIL]
                costs[o] = {"status": res.status}
                continue
            c = res.costs
            r += [math.log(c["J_e"] / tgt["J_e"]) / SIGMA, math.log(c["J_u"] / tgt["J_u"]) / SIGMA]
            costs[o] = {"J_e": c["J_e"], "J_u": c["J_u"], "status": res.status}
            if o == "am-reso":
                base = res
        row = {"x": list(x), "costs": costs}
        if self.qualitative:
            if base is not None and base.status == "ok":
                peak = _peak(base.t, base.signals["e"], base.run["scenario"].t_from)
                r.append(max(0.0, PEAK_BAND[0] - peak, peak - PEAK_BAND[1]) / 2.5)
                row["peak"] = peak
            else:
                r.append(FAIL)
            probes = results[len(self.fit):]
            j450 = costs.get("am-reso", {}).get("J_e", math.inf)
            destab = any(p.status != "ok" or p.costs["J_e"] > 3.0 * j450 for p in probes)
            r.append(0.0 if destab else 2.0)
            row["destabilised"] = destab
            row["probes"] = [p.status if p.costs is None else p.costs["J_e"] for p in probes]
        if self.use_prior:
            r += list((np.asarray(x) - self.x0) / self.prior)
        row["residuals"] = r
        row["loss"] = 0.5 * float(np.dot(r, r))
        return row

    def residuals(self, x) -> np.ndarray:
        return np.array(self.evaluate(x)[0]["residuals"])

    def jacobian(self, x, step: float = 1e-2) -> np.ndarray:
        """Finite differences, every column in one batch; the step is a share of each parameter's range (the
        friction makes the costs rough on a fine scale), backwards where a forward step would leave the bounds."""
        x = np.asarray(x, dtype=float)
        h = step * (self.upper - self.lower)
        h = np.where(x + h <= self.upper, h, -h)
        r = np.array([row["residuals"] for row in self.evaluate(np.vstack([x, x + np.diag(h)]))])
        return (r[1:] - r[0]).T / h


def _names(what: str, names, kind: str) -> list[str]:
    """``names`` as a list, each once: a string would be its letters, a name twice one parameter fitted twice."""
    if isinstance(names, str) or not hasattr(names, "__iter__"):
        raise ValueError(f"{what}={names!r} is not allowed: a list of {kind}")
    names = [str(n) for n in names]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"--{what} names {', '.join(twice)} more than once: each at most once")
    return names


def _is_json(line: str) -> bool:
    try:
        json.loads(line)
        return True
    except ValueError:
        return False


def identify(problem: Problem, maxiter: int = 30, popsize: int = 3, seed: int = 0, starts: int = 2,
             polish_nfev: int = 6, progress: bool = True) -> dict:
    """Run the identification; returns the report (see :func:`report`). A search whose replays would run past
    the time limit (:func:`adrc_mj.core.validation.check_time`) is refused before it starts."""
    from scipy.optimize import differential_evolution, least_squares

    maxiter = check_number("maxiter", maxiter, 0, integer=True)
    popsize = check_number("popsize", popsize, 1, integer=True)
    starts = check_number("starts", starts, 0, integer=True)
    polish_nfev = check_number("polish_nfev", polish_nfev, 1, integer=True)
    n = len(problem.free)
    evaluations = (maxiter + 1) * max(popsize * n, 5) + starts * polish_nfev * (n + 1)
    periods = len(problem.runs(problem.unknowns(problem.x0))) * round(problem.T / ESTIMATED.mount.Ts)
    check_time(f"identify with maxiter={maxiter}, popsize={popsize} (about {evaluations:,} evaluations of "
               f"{periods:,} control periods)", evaluations * periods, SECONDS_PER_PERIOD)
    t0 = time.perf_counter()
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=maxiter + 1 + starts, desc="identify", unit="gen", disable=None)

    def loss(X):  # differential_evolution's vectorised form: parameters down the rows
        return np.array([row["loss"] for row in problem.evaluate(np.asarray(X).T)])

    def step(*_):
        if bar is not None:
            bar.update(1)
            bar.set_postfix(best=f"{min(r['loss'] for r in problem.visited.values()):.3g}",
                            evals=len(problem.visited))

    de = differential_evolution(loss, list(zip(problem.lower, problem.upper)), x0=problem.x0, maxiter=maxiter,
                                popsize=popsize, seed=seed, polish=False, vectorized=True, updating="deferred",
                                tol=1e-3, callback=step)
    step()
    ranked = sorted(problem.visited.values(), key=lambda r: r["loss"])  # not the log's: a resume takes this path
    seeds = []
    for row in ranked:  # the best distinct members: at least 5 % of the range apart
        x = np.array(row["x"])
        if all(np.max(np.abs(x - s) / (problem.upper - problem.lower)) > 0.05 for s in seeds):
            seeds.append(x)
        if len(seeds) == starts:
            break
    polished = []
    for x in seeds:
        ls = least_squares(problem.residuals, x, jac=problem.jacobian, bounds=(problem.lower, problem.upper),
                           max_nfev=polish_nfev, x_scale=problem.upper - problem.lower, method="trf")
        polished.append({"start": x.tolist(), "x": ls.x.tolist(), "cost": float(ls.cost), "status": ls.status,
                         "message": ls.message, "nfev": ls.nfev})
        step()
    if bar is not None:
        bar.close()
    best = min(problem.visited.values(), key=lambda r: r["loss"])
    return {"best": best, "de": {"nit": int(de.nit), "nfev": int(de.nfev), "message": str(de.message),
                                 "fun": float(de.fun)}, "polish": polished,
            "evaluations": len(problem.visited), "simulated": problem.evaluations,
            "wall_s": time.perf_counter() - t0}


def report(problem: Problem, result: dict, margin: float | None = None) -> dict:
    """The identification file: the best unknowns, their residuals, Table 3 at the scenario's own T for all six
    observers (fitted or predicted), the optimiser's report, and the uncertainty: every evaluated vector whose
    loss is within ``margin`` of the best (default: half the 68 % quantile of chi-square with as many degrees of
    freedom as free parameters), with the parameters' and Table 3's ranges over that set (at the fit's T; the
    held-out rows replayed for every member) and the share in which AM RESO at 450 runs without saturating."""
    from scipy.stats import chi2

    best = result["best"]
    u = problem.unknowns(best["x"])
    margin = 0.5 * float(chi2.ppf(0.68, len(problem.free))) if margin is None else margin
    T = ESTIMATED.T
    targets = paper_targets()
    runs = [{"observer": o, "omega_o": targets[o]["omega_o"], "scenario": u.scenario(), "overrides": {"T": T},
             "record": o == "am-reso"} for o in OBSERVERS]
    table = {}
    for o, res in zip(OBSERVERS, replay_many(runs, nthread=problem.nthread)):
        row = {"status": res.status, "fitted": o in problem.fit, "paper_J_e": targets[o]["J_e"],
               "paper_J_u": targets[o]["J_u"]}
        if res.costs is not None:
            row.update(J_e=res.costs["J_e"], J_u=res.costs["J_u"],
                       J_e_error=res.costs["J_e"] / targets[o]["J_e"] - 1,
                       J_u_error=res.costs["J_u"] / targets[o]["J_u"] - 1)
            if o == "am-reso" and res.status == "ok":
                row["spectrum_peak"] = _peak(res.t, res.signals["e"], ESTIMATED.t_from)
        table[o] = row
    near = [r for r in problem.visited.values() if r["loss"] <= best["loss"] + margin]
    costs = [dict(r["costs"]) for r in near]
    held_out = [o for o in OBSERVERS if o not in problem.fit]
    if held_out:  # the plausible models' predictions of the rows they were not fitted to
        runs = [{"observer": o, "omega_o": targets[o]["omega_o"], "scenario": problem.unknowns(r["x"]).scenario(),
                 "overrides": {"T": problem.T}} for r in near for o in held_out]
        results = iter(replay_many(runs, nthread=problem.nthread))
        for c in costs:
            for o in held_out:
                res = next(results)
                c[o] = {"status": res.status, **({k: res.costs[k] for k in ("J_e", "J_u")} if res.costs else {})}
    ranges = {}
    for o in OBSERVERS:
        for key in ("J_e", "J_u"):
            vals = [c[o][key] for c in costs if key in c.get(o, {})]
            if vals:
                ranges[f"{o} {key}"] = [min(vals), max(vals)]
    params = {n: [min(getattr(problem.unknowns(r["x"]), n) for r in near),
                  max(getattr(problem.unknowns(r["x"]), n) for r in near)] for n in problem.free}
    stable = [c.get("am-reso", {}).get("status") == "ok" for c in costs]
    return {"unknowns": {n: getattr(u, n) for n in UNKNOWNS}, "overrides": u.overrides(), "free": problem.free,
            "fit": problem.fit,
            "loss": best["loss"], "residuals": dict(zip(_residual_names(problem), best["residuals"])),
            "table3": table, "optimiser": {k: v for k, v in result.items() if k != "best"},
            "uncertainty": {"margin": margin, "members": len(near), "parameters": params, "table3_fit_T": ranges,
                            "am_reso_450_stable_share": (sum(stable) / len(stable)) if stable else None},
            "fit_T": problem.T, "sigma": SIGMA, "bounds": {n: [UNKNOWNS[n].low, UNKNOWNS[n].high] for n in UNKNOWNS}}


def _residual_names(problem: Problem) -> list[str]:
    names = [f"{o} {k}" for o in problem.fit for k in ("J_e", "J_u")]
    if problem.qualitative:
        names += ["am-reso spectrum peak", "am-reso destabilises somewhere"]
    return names + ([f"prior {n}" for n in problem.free] if problem.use_prior else [])
