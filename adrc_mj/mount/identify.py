"""Identify the mount's unknowns from the paper's experiment: Table 3 and the paper's findings about AM RESO.

**The data.** Table 3's J_e and J_u of each observer at the authors' omega_o (12 numbers, printed to two decimals),
and two findings: AM RESO at omega_o = 450 works, its error spectrum peaking "around 75 rad/s", and for some other
gains it destabilises the loop. The residuals, in units of their scatter:

* ``log(J_model / J_paper) / SIGMA`` for every J_e and J_u of the fitted observers, over the replay's own window
  (T = 20 s, t >= 5 s: what Table 3 reports); a run that does not finish counts :data:`FAIL` per cell, and no cell
  counts more (a limit cycle at the torque limit would otherwise weigh as a hundred failures);
* how far AM RESO's error spectrum is from peaking around 75 rad/s: ``log(A_range / A_band) / log 2``, with
  ``A_range`` its largest amplitude in 50-110 rad/s and ``A_band`` in 70-80 (0 when the peak is in the band; one
  sigma when the band's largest is half the range's, a peak no longer seen "around 75");
* how far AM RESO is from destabilising at either probe bandwidth (:data:`PROBES`, where the observer alone is
  stable): 0 if a probe diverges or saturates, else ``2 log(3 J_e,450 / J_e,probe) / log 3`` for the larger
  probe J_e, floored at 0 (destabilised: J_e tripled), 2 where the probes' J_e are the one at 450.

Both findings are measured continuously: a peak's frequency or a yes/no jumps between parameter vectors a step
apart, and a local search reads such a jump as a slope of thousands.
* the priors of :data:`PARAMETERS`, ``(x - centre) / width`` in the fitted coordinate (log where marked), each
  from physics or the paper; a parameter with no prior (``width`` None) is flat within its box.

The loss is half their sum of squares. The inertia the paper gives and four unknowns the data cannot determine
are held at physical values (:data:`FIXED`, each with its reason). The mount's free (two-mass) mode has two
readings (:data:`HYPOTHESES`): the card's and the paper's (the structure resonates near 75 rad/s), a prior of
5 % around 75; or free, flat in 6-24 Hz. AM RESO's cells and spectrum are means over the disturbance's phase
(:data:`PHASES`): its loop can be chaotic, and the experiment's phase is unknown.

**The search.** Under mode-free, a profile over the mode, which chooses the basin: the mode held at five values
across its box, the other unknowns fitted there by least squares from the priors' centres (a batch of replays per
Jacobian on the compiled engine); under mode-75, whose prior confines the mode, CMA-ES from the priors' centres.
Then ``least_squares`` (trust region reflective, bounded) over every unknown to its tolerances from the global
stage's best point; the best is the fit. After the posterior, a refit from its chains' lowest state where that is
lower (:func:`refit_from_posterior`). How each stage ended is recorded.

**The uncertainty.** The Gauss-Newton (Laplace) covariance at the optimum, the singular values of the Jacobian in
prior units and the parameter combinations they belong to; and a sampled posterior by Metropolis, 4 chains side
by side (one batch of replays per round): a burn-in of random-walk steps shaped by the Laplace covariance and
scaled to a target acceptance, then differential-evolution steps from an archive (DE-MCz) that starts with the
search's states in the optimum's typical set and grows by the chains' own, so the steps take the shape of the
ridge the search and the chains walk. Its size, acceptance, distinct samples, R-hat and effective size are
recorded, and each of the paper's findings is evaluated on every sample.

Every evaluation is appended to a JSON Lines log: a killed identification reruns the same path (the search, the
chains) and takes each known evaluation from the log, so it resumes to the same result.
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

SIGMA = 0.1
FAIL = 10.0
PROBES = (380.0, 600.0)
PROBE_T = 8.0  # s: a destabilised loop shows within it; its J_e is over t >= 5 s, as at 450
#: the disturbance's phases at which AM RESO at 450 is replayed, its cells and spectrum the mean over them: its loop
#: can be chaotic (at an earlier mode-free fit, 149 rad/s, a 1e-4 change of any parameter or of the phase moved one
#: phase's J_e by 7-23 %, the four phases' mean by 0.3-8 %; at the committed one, 136 rad/s, by at most 0.13 % and
#: 0.06 %, but one phase of the four sits 40 % below the others), and the experiment's phase is unknown
PHASES = (0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi)
PEAK_BAND = (70.0, 80.0)
PEAK_SEARCH = (50.0, 110.0)
#: the paper's rounding: every cell of Table 3 is printed to two decimals
ROUNDING = 0.005
#: a search reaches the best when its loss is within 1 % or this of it (a likelihood ratio of 0.9: no difference)
AT_BEST = 0.1


@dataclass(frozen=True)
class Parameter:
    """An unknown the identification fits: its search box ``[low, high]``, its prior (a normal in the fitted
    coordinate, log where ``log``; ``width`` None: flat within the box), its unit and the prior's reason."""

    low: float
    high: float
    centre: float
    width: float | None
    log: bool
    unit: str
    reason: str

    def to_fit(self, value: float) -> float:
        return math.log(value) if self.log else value

    def from_fit(self, x: float) -> float:
        return min(max(math.exp(x) if self.log else x, self.low), self.high)  # exp(log(high)) may round past it


#: every unknown the identification fits, with its prior's physical reason
PARAMETERS = {
    "friction_level": Parameter(
        0.5, 2.0, 1.0, 0.2, True, "",
        "the mount's LuGre torques (Fc, Fs, s0, s1) against the controller's model of them: a model identified on "
        "another day (Piasek et al. 2019) is good to about 20 %"),
    "dist_amplitude": Parameter(
        0.01, 2.0, 0.2, 1.0, True, "N m",
        "the 46.9 rad/s disturbance the paper saw, of unknown source: a factor of e either way of a tenth of the "
        "Coulomb torque"),
    "omega_c": Parameter(
        1.0, 100.0, 10.9, 0.55, True, "rad/s",
        "the experiment's PD bandwidth (kp = omega_c^2, kd = 2 zeta_c omega_c; unpublished): main-drive position "
        "loops of telescopes close at about 1-3 Hz (Zago, ESO), the prior's one-sigma range"),
    "zeta_c": Parameter(
        0.3, 3.0, 1.0, 0.5, True, "",
        "the PD's damping ratio: critical damping, a factor of 1.6 either way"),
    "mode": Parameter(
        38.0, 150.0, 75.0, None, True, "rad/s",
        "the azimuth's free (two-mass) mode: 6-24 Hz brackets 0.5 m class fork mounts; its prior is the "
        "hypothesis's (HYPOTHESES)"),
    "zeta": Parameter(
        0.002, 0.2, 0.02, 0.8, True, "",
        "that mode's damping ratio: 0.5-5 % is usual for bolted steel structures"),
    "load_share": Parameter(
        0.15, 0.6, 0.25, 0.4, True, "",
        "the share of the axis's inertia past the compliance (fork and tube): at least the fork's own parts (0.14 "
        "of 30 kg m^2); a direct-drive rotor and turntable carry most of a fork mount's"),
    "delay": Parameter(
        0.0, 1.0, 0.5, None, False, "Ts",
        "the computation delay, a fraction of the 1 ms sample (and the current loop's lag beyond its 0.1 ms, which "
        "the data cannot tell from it): within one sample, nothing says where (flat)"),
}


@dataclass(frozen=True)
class Fixed:
    """An unknown the data cannot determine, held at a physical value, and why."""

    value: float
    reason: str


#: the unknowns the identification holds: Table 3 moves under them by far less than its scatter, or the paper says
FIXED = {
    "J": Fixed(30.0, "the authors identified J_hat = 30 kg m^2: the mount has the inertia its controller assumes"),
    "friction_viscous": Fixed(1.0, "a 5 % change of the viscous term s2 moves no cell by 0.2 % (the axis turns at "
                                   "3.6e-4 rad/s at most): the model's own"),
    "dist_load_share": Fixed(0.0, "a periodic torque at 46.9 rad/s on a direct-drive axis comes through the drive "
                                  "(torque ripple, a current-loop beat): it acts on the motor"),
    "noise_std": Fixed(0.0, "the paper: the experiment agreed with the noise-free simulation (32-bit encoder, "
                            "whose 1.5e-9 rad quantum the encoder model keeps)"),
    "tau_i": Fixed(1e-4, "the current loop lags the torque as the computation delay does: 50 us more of either "
                         "moves every cell alike (their Jacobian columns agree within 6 %), so the delay carries "
                         "both; the paper's current loop is 'much faster than the mechanics': 0.1 ms, a PI loop at "
                         "1.6 kHz"),
}

#: the two readings of the paper's 75 rad/s: a prior on the free mode (centre, width in log), or none
HYPOTHESES = {
    "mode-75": (75.0, 0.05, "the design card's 'flexible mode near 75 rad/s' and the paper's 'resonant frequency of "
                            "the mechanical structure' (omega ~ 75 rad/s, read off a spectrum peak: 5 %)"),
    "mode-free": (None, None, "the mode free in 6-24 Hz: the 75 rad/s peak may be the closed loop's"),
}


def scenario_overrides(values: dict) -> dict:
    """The scenario's dotted keys for a full set of unknowns (:data:`PARAMETERS` and :data:`FIXED`)."""
    return {"mount.axis.J": values["J"], "mount.axis.load_share": values["load_share"],
            "mount.axis.mode": values["mode"], "mount.axis.zeta": values["zeta"],
            "mount.disturbance.amplitude": values["dist_amplitude"],
            "mount.disturbance.load_share": values["dist_load_share"], "mount.encoder.noise_std": values["noise_std"],
            "mount.delay": values["delay"] * ESTIMATED.mount.Ts, "mount.tau_i": values["tau_i"],
            "mount.friction_az.level": values["friction_level"],
            "mount.friction_az.viscous": values["friction_viscous"],
            "controller.kp": values["omega_c"] ** 2, "controller.kd": 2.0 * values["zeta_c"] * values["omega_c"]}


def nominal() -> dict:
    """Every unknown at its prior's centre (the fixed ones at their values)."""
    return {**{n: p.centre for n, p in PARAMETERS.items()}, **{n: f.value for n, f in FIXED.items()}}


def paper_targets(observers=OBSERVERS, rounding_seed: int | None = None) -> dict:
    """Table 3's J_e (rad) and J_u (N^2 m^2) and the omega_o of each observer; with ``rounding_seed``, each cell
    moved by a uniform draw within its printed rounding (+-0.005 of the printed unit)."""
    rng = np.random.default_rng(rounding_seed) if rounding_seed is not None else None
    out = {}
    for o in observers:
        row = paper_row(3, o)
        shift = rng.uniform(-ROUNDING, ROUNDING, 2) if rng is not None else (0.0, 0.0)
        out[o] = {"omega_o": row["omega_o"], "J_e": (row["J_e_1e-6"] + shift[0]) * 1e-6, "J_u": row["J_u"] + shift[1]}
    return out


def _peak(results, t_from) -> tuple[float, float]:
    """The peak in :data:`PEAK_SEARCH` (rad/s) of the error's amplitude spectrum, averaged over ``results`` (runs
    with their traces), and how many times the band's (:data:`PEAK_BAND`) largest amplitude it is (1: the peak is
    in the band)."""
    spectra = []
    for res in results:
        k = res.t >= t_from
        w, amp = amplitude_spectrum(res.t[k], res.signals["e"][k])
        spectra.append(amp)
    amp = np.mean(spectra, axis=0)
    search = (w >= PEAK_SEARCH[0]) & (w <= PEAK_SEARCH[1])
    band = (w >= PEAK_BAND[0]) & (w <= PEAK_BAND[1])
    top = float(amp[search].max())
    return float(w[search][np.argmax(amp[search])]), top / max(float(amp[band].max()), 1e-300)


def findings(costs: dict) -> dict:
    """The paper's findings that the project claims, on one evaluation's costs (None where a run it needs did not
    finish): RESO halves the ESOs' J_e; AM RESO works at 450 and destabilises at another gain; the ESOs' J_e are
    equal; the paper's J_u spread is out of reach."""
    def je(o):
        return costs.get(o, {}).get("J_e")
    out = {}
    if None not in (je("reso"), je("eso3"), je("eso5")):
        out["RESO halves the ESOs' J_e (ratio <= 0.6)"] = je("reso") / (0.5 * (je("eso3") + je("eso5"))) <= 0.6
    am = costs.get("am-reso", {})
    if "destabilised" in costs:
        out["AM RESO works at 450 and destabilises at 380 or 600"] = am.get("status") == "ok" and costs["destabilised"]
    esos = [je(o) for o in ("eso3", "eso5", "am-eso3", "am-eso5")]
    if None not in esos:
        out["the ESOs' J_e are equal (within 10 %)"] = max(esos) / min(esos) <= 1.1
    ju = [costs.get(o, {}).get("J_u") for o in OBSERVERS]
    if None not in ju:
        paper = [paper_row(3, o)["J_u"] for o in OBSERVERS]
        out["the paper's J_u spread is out of reach (the model's is under half of it)"] = (
            max(ju) / min(ju) - 1 < 0.5 * (max(paper) / min(paper) - 1))
    return out


def cell_overrides(observer: str, overrides: dict) -> list[dict]:
    """The overrides of each replay of a Table 3 cell: AM RESO's loop can be chaotic, so its cell is replayed once
    per phase of the disturbance in :data:`PHASES` (unless ``overrides`` set the phase), every other cell once."""
    if observer != "am-reso" or "mount.disturbance.phase" in overrides:
        return [dict(overrides)]
    return [{**overrides, "mount.disturbance.phase": p} for p in PHASES]


def cell_runs(scn: MountScenario, observers, targets: dict, T: float, traces: bool) -> list[dict]:
    """Table 3's replays of ``observers`` on ``scn``, each at its omega_o over ``T`` (:func:`cell_overrides`),
    AM RESO's with its traces if ``traces``."""
    return [{"observer": o, "omega_o": targets[o]["omega_o"], "scenario": scn, "overrides": ov,
             "record": traces and o == "am-reso"} for o in observers for ov in cell_overrides(o, {"T": T})]


def cell_costs(observers, results) -> dict:
    """Each observer's cell from the results of :func:`cell_runs` (in its order; more may follow): J_e and J_u,
    the means over AM RESO's phases (where every phase finished), the status (the first that is not ``ok``, if
    one is not) and ``results``, the runs it is made of."""
    out, k = {}, 0
    for o in observers:
        n = len(PHASES) if o == "am-reso" else 1
        runs, k = results[k:k + n], k + n
        worst = next((res for res in runs if res.status != "ok"), runs[0])
        out[o] = {"status": worst.status, "results": runs}
        if all(res.costs is not None for res in runs):
            out[o].update(J_e=float(np.mean([res.costs["J_e"] for res in runs])),
                          J_u=float(np.mean([res.costs["J_u"] for res in runs])))
    return out


class Problem:
    """The residuals of the unknowns ``free`` (default: all of :data:`PARAMETERS`; the others at ``fixed``, default
    their priors' centres and :data:`FIXED`) against ``targets`` (default Table 3) for the observers ``fit``, under
    the ``hypothesis`` on the mode; evaluations are batched, cached and logged."""

    def __init__(self, fit=OBSERVERS, free=None, hypothesis: str = "mode-75", fixed: dict | None = None,
                 targets: dict | None = None, T: float = ESTIMATED.T, qualitative: bool = True,
                 use_prior: bool = True, log=None, nthread=None, backend: str = "local"):
        self.fit = _names("fit", fit, "observer names")
        for o in self.fit:
            parse_name(o)
            if o not in OBSERVERS:
                raise ValueError(f"--fit observer {o!r} is not allowed: one of Table 3's {', '.join(OBSERVERS)}")
        if not self.fit:
            raise ValueError("--fit is empty: name at least one of Table 3's observers")
        self.free = list(PARAMETERS) if free is None else _names("free", free, "unknowns")
        bad = [n for n in self.free if n not in PARAMETERS]
        if bad or not self.free:
            raise ValueError(f"unknown parameter(s) {bad}: the fitted ones are {', '.join(PARAMETERS)}" if bad else
                             f"--free is empty: name at least one of {', '.join(PARAMETERS)}")
        if hypothesis not in HYPOTHESES:
            raise ValueError(f"hypothesis={hypothesis!r} is not allowed: one of {', '.join(HYPOTHESES)}")
        self.hypothesis = hypothesis
        self.fixed = {**nominal(), **(fixed or {})}
        unknown = sorted(set(self.fixed) - set(nominal()))
        if unknown:
            raise ValueError(f"fixed={unknown} are no unknowns: {', '.join(nominal())}")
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
        params = [PARAMETERS[n] for n in self.free]
        self.lower = np.array([p.to_fit(p.low) for p in params])
        self.upper = np.array([p.to_fit(p.high) for p in params])
        self.x0 = np.array([p.to_fit(p.centre) for p in params])
        centre, width, _ = HYPOTHESES[hypothesis]
        self.prior = [(p.to_fit(centre), width) if n == "mode" and centre is not None else
                      (p.to_fit(p.centre), p.width) for n, p in zip(self.free, params)]
        if "mode" in self.free and centre is not None:
            self.x0[self.free.index("mode")] = PARAMETERS["mode"].to_fit(centre)
        self.cache: dict = {}
        self.visited: dict = {}  # the evaluations this identification asked for, from the log or new, in order
        self.evaluations = 0
        self.log_path = Path(log) if log is not None else None
        if self.log_path is not None:
            self._open_log()

    # ------------------------------------------------------------------ parameters
    def values(self, x) -> dict:
        """Every unknown's value at the fitted vector ``x``."""
        return {**self.fixed, **{n: PARAMETERS[n].from_fit(v) for n, v in zip(self.free, x)}}

    def scenario(self, x) -> MountScenario:
        return with_overrides(ESTIMATED, scenario_overrides(self.values(x)))

    def config(self) -> dict:
        return {"fit": self.fit, "free": self.free, "hypothesis": self.hypothesis, "fixed": self.fixed,
                "targets": self.targets, "T": self.T, "qualitative": self.qualitative, "prior": self.use_prior,
                "sigma": SIGMA, "probes": PROBES, "probe_T": PROBE_T, "phases": PHASES,
                "substeps": ESTIMATED.mount.substeps,
                "bounds": [self.lower.tolist(), self.upper.tolist()]}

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
    def runs(self, x) -> list[dict]:
        """The replays that evaluate ``x``: Table 3's cells of the fitted observers (:func:`cell_runs`), and AM
        RESO at the probe bandwidths."""
        scn = self.scenario(x)
        runs = cell_runs(scn, self.fit, self.targets, self.T, self.qualitative)
        if self.qualitative:
            runs += [{"observer": "am-reso", "omega_o": w, "scenario": scn, "overrides": {"T": PROBE_T}}
                     for w in PROBES]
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
                    runs[k] = self.runs(k)
                except ValueError as err:  # a model the box allows but MuJoCo's physics does not: recorded
                    n = len(residual_names(self))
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
        cells = cell_costs(self.fit, results)
        for o in self.fit:
            tgt, c = self.targets[o], cells[o]
            costs[o] = {k: c[k] for k in ("J_e", "J_u", "status") if k in c}
            if "J_e" not in c:
                r += [FAIL, FAIL]
                continue  # a cell beyond FAIL (a limit cycle at the torque limit) counts as one that failed
            r += [max(-FAIL, min(FAIL, math.log(c[k] / tgt[k]) / SIGMA)) for k in ("J_e", "J_u")]
        if self.qualitative:
            am = cells["am-reso"]
            if am["status"] == "ok":
                peak, ratio = _peak(am["results"], self.scenario(x).t_from)
                r.append(min(FAIL, math.log(ratio) / math.log(2.0)))
                costs["peak"], costs["peak_ratio"] = peak, ratio
                costs["am-reso"]["J_e_phases"] = [res.costs["J_e"] for res in am["results"]]
            else:
                r.append(FAIL)
            probes = results[-len(PROBES):]
            j450 = am.get("J_e", math.inf)
            if any(p.status != "ok" for p in probes):
                r.append(0.0)
            else:
                worst = max(p.costs["J_e"] for p in probes)
                r.append(min(FAIL, max(0.0, 2.0 * math.log(3.0 * j450 / worst) / math.log(3.0))))
            costs["destabilised"] = r[-1] == 0.0
            costs["probes"] = [p.status if p.costs is None else p.costs["J_e"] for p in probes]
        if self.use_prior:
            r += [(v - c) / w for v, (c, w) in zip(x, self.prior) if w is not None]
        return {"x": list(x), "costs": costs, "residuals": r, "loss": 0.5 * float(np.dot(r, r))}

    def residuals(self, x) -> np.ndarray:
        return np.array(self.evaluate(x)[0]["residuals"])

    def widths(self) -> np.ndarray:
        """Each parameter's prior width in the fitted coordinate, a quarter of its box where the prior is flat."""
        return np.array([w if w is not None else (self.upper[k] - self.lower[k]) / 4.0
                         for k, (_, w) in enumerate(self.prior)])

    def steps(self, x, step: float = 1e-2) -> np.ndarray:
        """The finite-difference steps at ``x``: a share of each parameter's box (the friction makes the costs rough
        on a fine scale), backwards where a forward step would leave it."""
        h = step * (self.upper - self.lower)
        return np.where(np.asarray(x) + h <= self.upper, h, -h)

    def jacobian(self, x, step: float = 1e-2, columns=None) -> np.ndarray:
        """Finite differences, every column (or those of the indices ``columns``) in one batch (:meth:`steps`)."""
        x = np.asarray(x, dtype=float)
        h = self.steps(x, step)
        cols = np.arange(len(x)) if columns is None else np.asarray(columns, dtype=int)
        r = np.array([row["residuals"] for row in self.evaluate(np.vstack([x, x + np.diag(h)[cols]]))])
        return (r[1:] - r[0]).T / h[cols]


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


def residual_names(problem: Problem) -> list[str]:
    names = [f"{o} {k}" for o in problem.fit for k in ("J_e", "J_u")]
    if problem.qualitative:
        names += ["am-reso spectrum peak", "am-reso destabilises somewhere"]
    return names + ([f"prior {n}" for n, (_, w) in zip(problem.free, problem.prior) if w is not None]
                    if problem.use_prior else [])


def data_residuals(problem: Problem, residuals) -> list[float]:
    """The data's residuals of an evaluation's ``residuals`` (Table 3's cells and the findings), not the priors'."""
    return [r for r, name in zip(residuals, residual_names(problem)) if not name.startswith("prior ")]


# ---------------------------------------------------------------------------------------------- the search
#: the global stage's profile: the mode held at this many values over the range its prior allows, the other unknowns
#: refitted at each (its own spacing, 1.4x in frequency across mode-free's box, resolves the profile's basins:
#: ``scripts/profile_mode.py`` found them 1.3-2x apart)
GRID = 5
#: under a prior on the mode, the profile spans its centre +- this many widths (within the box)
GRID_WIDTHS = 3.0


def mode_grid(problem: Problem, points: int = GRID) -> np.ndarray:
    """The modes (fitted coordinate) the global stage holds: ``points`` evenly over the range the mode's prior
    allows, its whole box where flat (mode-free), its centre +- :data:`GRID_WIDTHS` widths within the box under a
    prior (mode-75)."""
    k = problem.free.index("mode")
    lo, hi = problem.lower[k], problem.upper[k]
    centre, width = problem.prior[k]
    if width is not None:
        lo, hi = max(lo, centre - GRID_WIDTHS * width), min(hi, centre + GRID_WIDTHS * width)
    return np.linspace(lo, hi, points)


def identify(problem: Problem, global_stage: str | None = None, grid: int = GRID, generations: int = 20,
             population: int = 16, starts: int = 1, seed: int = 0, polish_nfev: int = 32, start=None,
             progress: bool = True) -> dict:
    """The search. Global (``global_stage``): ``"profile"`` (the default where the mode is fitted with a flat prior,
    mode-free) holds the mode at each of ``grid`` values (:func:`mode_grid`) and fits the other unknowns there by
    least squares from the priors' centres; ``"cma"`` (the default otherwise: mode-75's prior confines the mode) is
    CMA-ES (pycma) on the loss from the priors' centres, the priors' widths its first spread
    (a flat prior: a quarter of its box), ``population`` vectors a generation as one batch, until its own criterion
    (:func:`_cma_stop`) or ``generations``. Local: least squares over every unknown (trust region reflective,
    bounded) to its tolerances from the best ``starts`` of the global stage's points (the profile's optima; CMA-ES's
    evaluations that lie 5 % of the box apart), each at most ``polish_nfev`` Jacobians. The best is the fit, and
    how many starts reach it (within 1 % of its loss, or :data:`AT_BEST`) says whether there was one basin or
    several (one start by default: the profile maps the basins, and under mode-free a second start, from the
    profile's next basin at 54 rad/s, ended at 12.80 after 13 Jacobians, the best start at 7.27). ``start`` (a
    fitted vector) replaces the global stage: a local refit from there. A search whose replays would run past the
    time limit is refused before it starts.

    Why a profile over the mode: the mode chooses the basin. The loss has basins at about 40, 70 and 140 rad/s
    under mode-free, and between them AM RESO saturates over most of the other unknowns' range (the loss is 100 and
    more), so a search that moves the mode with the others does not cross: CMA-ES from the priors' centres ended
    in the lower basins under three seeds (``scripts/search_seeds.py``), having drawn 2-4 of its 400-470 vectors
    above 120 rad/s; the profile reaches the 140 rad/s basin from the priors' centres. Why CMA-ES under a prior on
    the mode: mode-75's confines it to 65-87 rad/s, where the other unknowns decide, and from the priors' centres
    AM RESO saturates at every profile point from 69.6 rad/s up: the profile's search ended at 17.58 against
    CMA-ES's 16.32-17.17 under three seeds."""
    import cma
    from scipy.optimize import least_squares

    n = len(problem.free)
    if global_stage is None:  # the profile where the mode's range spans basins: its prior flat over the box
        global_stage = ("profile" if "mode" in problem.free and problem.prior[problem.free.index("mode")][1] is None
                        else "cma")
    if global_stage not in ("profile", "cma"):
        raise ValueError(f"global_stage={global_stage!r} is not allowed: 'profile' or 'cma'")
    if global_stage == "profile" and "mode" not in problem.free:
        raise ValueError("the global stage 'profile' holds the mode, which is not fitted (--free): use 'cma'")
    grid = check_number("grid", grid, 2, integer=True)
    generations = check_number("generations", generations, 1, integer=True)
    population = check_number("population", population, 4, integer=True)
    starts = check_number("starts", starts, 1, integer=True)
    polish_nfev = check_number("polish_nfev", polish_nfev, 1, integer=True)
    glob_evaluations = 0 if start is not None else (grid * polish_nfev * n if global_stage == "profile" else
                                                    generations * population)
    evaluations = glob_evaluations + starts * polish_nfev * (n + 1)
    periods = _periods(problem)
    stage = f"a profile of {grid} modes" if global_stage == "profile" else f"{generations} generations of {population}"
    check_time(f"identify with {stage} and {starts} start(s) of up to {polish_nfev} Jacobians each (about "
               f"{evaluations:,} evaluations of {periods:,} control periods)", evaluations * periods,
               SECONDS_PER_PERIOD)
    t0 = time.perf_counter()
    jacobians = (0 if start is not None else grid * polish_nfev if global_stage == "profile" else generations)
    bar = _bar(progress, jacobians + starts * polish_nfev, "identify")
    width = problem.upper - problem.lower

    def local(x_start, columns) -> dict:
        """Least squares over the coordinates ``columns`` from ``x_start``, the others held."""
        cols = np.asarray(columns, dtype=int)

        def full(z):
            x = np.array(x_start, dtype=float)
            x[cols] = z
            return x

        def jac(z):
            if bar is not None:
                bar.update(1)
                bar.set_postfix(best=f"{min(r['loss'] for r in problem.visited.values()):.4g}",
                                evals=len(problem.visited))
            return problem.jacobian(full(z), columns=cols)

        ls = least_squares(lambda z: problem.residuals(full(z)), np.asarray(x_start, dtype=float)[cols], jac=jac,
                           bounds=(problem.lower[cols], problem.upper[cols]), method="trf", x_scale=width[cols],
                           max_nfev=polish_nfev, xtol=1e-3, ftol=1e-3, gtol=1e-4)
        return {"start": np.asarray(x_start).tolist(), "x": full(ls.x).tolist(), "loss": float(ls.cost),
                "status": int(ls.status), "message": str(ls.message), "converged": ls.status > 0,
                "nfev": int(ls.nfev), "njev": int(ls.njev),
                "gradient_norm": float(np.linalg.norm(ls.grad * width[cols])), "optimality": float(ls.optimality)}

    glob = None
    if start is not None:
        points = [np.clip(np.asarray(start, dtype=float), problem.lower, problem.upper)]
    elif global_stage == "profile":
        k = problem.free.index("mode")
        profile = []
        for m in mode_grid(problem, grid):
            x = problem.x0.copy()
            x[k] = m
            profile.append({"mode": PARAMETERS["mode"].from_fit(m), **local(x, [j for j in range(n) if j != k])})
        glob = {"method": f"the mode's profile: held at {grid} values, the other unknowns by least squares from "
                          f"the priors' centres", "points": profile, "evaluations": len(problem.visited),
                "converged": all(p["converged"] for p in profile)}
        points = [np.array(p["x"]) for p in sorted(profile, key=lambda p: p["loss"])[:starts]]
    else:
        spread = problem.widths()
        es = cma.CMAEvolutionStrategy(problem.x0.tolist(), 1.0, {
            "bounds": [problem.lower.tolist(), problem.upper.tolist()], "CMA_stds": spread.tolist(),
            "popsize": population, "seed": seed + 1, "verbose": -9, "verb_log": 0, "verb_disp": 0,
            "tolfun": 0, "tolfunhist": 0, "tolx": 0, "tolflatfitness": 10**9, "tolstagnation": 10**9})
        bests, stop = [], None
        for g in range(generations):
            X = np.array(es.ask())
            rows = problem.evaluate(X)
            es.tell(X.tolist(), [r["loss"] for r in rows])
            bests.append(es.result.fbest)
            if bar is not None:
                bar.update(1)
                bar.set_postfix(best=f"{bests[-1]:.4g}", evals=len(problem.visited))
            stop = _cma_stop(bests, es.result.stds / spread)
            if stop:
                break
        glob = {"method": f"CMA-ES (pycma), population {population}", "generations": len(bests),
                "evaluations": len(bests) * population, "stopped": stop or f"the generation limit ({generations})",
                "converged": stop is not None, "best_by_generation": bests,
                "final_spread": (es.result.stds / spread).tolist()}
        ranked = sorted(problem.visited.values(), key=lambda r: r["loss"])
        points = []
        for row in ranked:
            x = np.array(row["x"])
            if all(np.max(np.abs(x - p) / width) > 0.05 for p in points):
                points.append(x)
            if len(points) == starts:
                break

    searches = [local(x, range(n)) for x in points]
    if bar is not None:
        bar.close()
    return {"best": min(problem.visited.values(), key=lambda r: r["loss"]),
            "search": {"method": ("least_squares (trf) from the given start" if glob is None else
                                  f"{glob['method']}; then least_squares (trf) over every unknown from its best "
                                  f"{len(searches)}"),
                       "global": glob, **_runs_summary(searches)},
            "evaluations": len(problem.visited), "simulated": problem.evaluations,
            "wall_s": time.perf_counter() - t0}


def _runs_summary(runs: list[dict]) -> dict:
    """The local runs, how many there were, whether the best converged and how many reached it (within 1 % of its
    loss, or :data:`AT_BEST`)."""
    lead = min(runs, key=lambda r: r["loss"])
    return {"starts": len(runs), "converged": lead["converged"], "runs": runs,
            "starts_at_best": sum(r["loss"] <= lead["loss"] + max(0.01 * lead["loss"], AT_BEST) for r in runs)}


def refit_from_posterior(problem: Problem, result: dict, post: dict, polish_nfev: int = 32,
                         progress: bool = True) -> dict:
    """``result`` (:func:`identify`'s), with a local refit from the posterior chains' lowest state where that is
    below the search's best by more than :data:`AT_BEST`: least squares stops on its step tolerance where AM RESO's
    cell (chaotic at some fits) makes the loss rough, and the chains, whose steps cross that roughness, can find
    lower ground. The refit is the search's last run; the best is the lowest evaluation of every stage."""
    low = min(post["chain"], key=lambda r: r["loss"])
    if low["loss"] >= result["best"]["loss"] - AT_BEST:
        return result
    again = identify(problem, start=low["x"], starts=1, polish_nfev=polish_nfev, progress=progress)
    runs = result["search"]["runs"] + [{**again["search"]["runs"][0], "from": "the posterior chains' lowest state"}]
    search = {**result["search"], "method": f"{result['search']['method']}; then least_squares (trf) from the "
                                            f"posterior chains' lowest state", **_runs_summary(runs)}
    return {**result, "best": min(problem.visited.values(), key=lambda r: r["loss"]), "search": search,
            "evaluations": len(problem.visited), "simulated": problem.evaluations,
            "wall_s": result["wall_s"] + again["wall_s"]}


#: CMA-ES has converged when its spread is this share of the priors' in every coordinate, or its best loss moved by
#: less than :data:`AT_BEST` over this many generations
CMA_SPREAD, CMA_FLAT = 0.05, 6


def _cma_stop(bests: list[float], spread) -> str | None:
    """Why the global stage stops after the generations whose best-so-far losses are ``bests``, its spread
    ``spread`` in units of the priors' (None: go on)."""
    if np.max(spread) < CMA_SPREAD:
        return f"its spread under {CMA_SPREAD:g} of the priors' in every parameter"
    if len(bests) > CMA_FLAT and bests[-1 - CMA_FLAT] - bests[-1] < AT_BEST:
        return f"its best loss moved by less than {AT_BEST:g} in {CMA_FLAT} generations"
    return None


def _periods(problem: Problem) -> int:
    """Control periods one evaluation replays."""
    return sum(round(r["overrides"]["T"] / ESTIMATED.mount.Ts) for r in problem.runs(problem.x0))


def _bar(progress: bool, total: int, desc: str):
    if not progress:
        return None
    from tqdm import tqdm
    return tqdm(total=total, desc=desc, unit="step", disable=None)


# ---------------------------------------------------------------------------------------------- the uncertainty
def laplace(problem: Problem, x) -> dict:
    """The Gauss-Newton (Laplace) picture at ``x``: the Jacobian of every residual (the data's, the findings' and
    the priors'), the covariance ``(J^T J)^-1`` of the fitted coordinates, the singular values of the data's
    Jacobian in prior units (the directions with a value below 1 are set by the priors, not the data), and the
    effective number of parameters the data determine (the trace of the hat matrix)."""
    x = np.asarray(x, dtype=float)
    J = problem.jacobian(x)
    names = residual_names(problem)
    data = [i for i, name in enumerate(names) if not name.startswith("prior ")]
    cov = np.linalg.pinv(J.T @ J)
    Jd = J[data] * problem.widths()  # the data's residuals per prior width of each parameter
    u, s, vt = np.linalg.svd(Jd, full_matrices=False)
    hat = J[data] @ cov @ J[data].T
    return {"jacobian": J.tolist(), "residual_names": names, "covariance": cov.tolist(),
            "std": np.sqrt(np.diag(cov)).tolist(), "singular_values": s.tolist(),
            "directions": [{n: round(float(v), 3) for n, v in zip(problem.free, row) if abs(v) >= 0.2}
                           for row in vt],
            "effective_parameters": float(np.trace(hat))}


#: the random walk's acceptance the burn-in aims at: about 0.23-0.3 is optimal for a Gaussian target in d = 8
TARGET_ACCEPTANCE = 0.3
#: after the burn-in, one round in this many proposes the full difference of two archived states (gamma = 1), a
#: jump between basins; the others gamma = 2.38 / sqrt(2 d), the optimal scale for a Gaussian (ter Braak 2006)
JUMP_EVERY = 10
#: the jitter of a differential-evolution step, in units of the burn-in's random-walk step: it keeps the chain
#: irreducible where the archive's differences span less than every direction
JITTER = 0.01


def chain_diagnostics(samples) -> dict:
    """Each coordinate's R-hat (Gelman-Rubin, over the chains) and effective sample size (the chains' mean
    autocorrelation summed to its first negative value) of ``samples``, shape (rounds, chains, d)."""
    X = np.asarray(samples, dtype=float)
    n, m, d = X.shape
    mean = X.mean(axis=0)
    W = X.var(axis=0, ddof=1).mean(axis=0)
    B = n * mean.var(axis=0, ddof=1)
    rhat = np.sqrt(((n - 1) / n * W + B / n) / np.maximum(W, 1e-300))
    ess = []
    for j in range(d):
        y = X[:, :, j] - mean[:, j]
        acf = np.array([np.mean(y[: n - t] * y[t:]) for t in range(n)]) / max(np.mean(y * y), 1e-300)
        neg = np.flatnonzero(acf[1:] < 0)
        tau = 1.0 + 2.0 * acf[1: 1 + (neg[0] if neg.size else n - 1)].sum()
        ess.append(n * m / max(tau, 1.0))
    return {"r_hat": rhat.tolist(), "ess": ess}


def check_posterior(problem: Problem, proposals: int) -> None:
    """Refuse, before any search starts, a posterior of ``proposals`` (a count >= 0; 0: none) that would surely
    run past the time limit."""
    proposals = check_number("posterior proposals", proposals, 0, integer=True)
    periods = _periods(problem)
    check_time(f"a posterior of {proposals:,} proposals ({periods:,} control periods each)", proposals * periods,
               SECONDS_PER_PERIOD)


def typical_states(problem: Problem, x, cov, level: float = 0.99) -> list[list[float]]:
    """The states ``problem`` has evaluated (in order) in the optimum's typical set, where a Gaussian posterior at
    ``x`` of covariance ``cov`` keeps the share ``level`` of its mass: within ``chi2_d(level)`` of ``x`` in
    ``cov``'s Mahalanobis distance and at most ``chi2_d(level) / 2`` above its loss. They show how far the search
    found the loss low around the optimum (the least squares' steps along the ridge); a state as low in another
    basin (the mode's profile at another mode) is no draw of this posterior, and its differences would be jumps
    out of it."""
    from scipy.stats import chi2
    x = np.asarray(x, dtype=float)
    bound = chi2.ppf(level, len(x))
    top = problem.evaluate(x)[0]["loss"] + 0.5 * bound
    inv = np.linalg.pinv(np.asarray(cov, dtype=float))
    low = [row["x"] for row in problem.visited.values() if row["loss"] <= top]
    gap = np.asarray(low, dtype=float).reshape(len(low), len(x)) - x
    return [z for z, m in zip(low, np.einsum("ij,jk,ik->i", gap, inv, gap)) if m <= bound]


def posterior(problem: Problem, x, cov, proposals: int = 1024, chains: int = 4, seed: int = 1, burn_in: int = 32,
              archive=(), progress: bool = True) -> dict:
    """Markov chain Monte Carlo, ``chains`` chains side by side from the optimum ``x``, ``proposals`` in all: each
    round proposes one step per chain, all evaluated as one batch and logged, and accepts each with probability
    ``min(1, p(y) / p(x))``, ``p = exp(-loss)`` inside the box and 0 outside it (a step out is rejected unevaluated).

    The first ``burn_in`` rounds are a random walk, Gaussian steps of covariance ``scale^2 cov``, whose scale adapts
    towards an acceptance of :data:`TARGET_ACCEPTANCE` (from 2.38 / sqrt(d), a Robbins-Monro step on its log per
    round: ``exp(3 (rate - target) / sqrt(k + 1))``). After it, differential-evolution steps from an archive
    (DE-MCz, ter Braak & Vrugt 2008, Stat. Comput. 18: 435): ``x + gamma (z1 - z2) + e``, ``z1, z2`` two states
    drawn from the archive, ``gamma`` as :data:`JUMP_EVERY` says, ``e`` a random-walk step times :data:`JITTER`.
    The archive starts with ``archive`` (fitted vectors, e.g. :func:`typical_states`, where ter Braak & Vrugt
    draw its start from the prior) and grows by every chain's state each round; it holds the past only, so a
    step's proposal is symmetric given it. The steps take the shape of the archive's spread, so they follow a
    ridge narrower than the Laplace picture (measured: the random walk adapts to 0.2-0.3 of the Laplace
    covariance's scale, far below the 0.84 a Gaussian of that covariance would take) and as long as the search
    found it. Why 4 chains and the search's start: at 1024 proposals on a Gaussian of the shape the chains found
    (8-d, 0.015-2.5 times the Laplace scale), 16 chains from the optimum alone mis-size the variances by a factor
    e^2.9 and a 16 % share by +-0.16, 4 chains with the search's states by e^0.8 and +-0.09 (rms over 10 targets,
    ``scripts/bench_posterior.py``): fewer, longer chains travel further along the ridge, and the archive's start
    spans it. Still not converged at that budget: a share is good to about +-0.1, not its printed digits.
    Nothing depends on ``proposals`` but the number of rounds, so a longer run repeats a shorter one's rounds (from
    the log) and extends its chains. Recorded beside the acceptance: each parameter's R-hat over the chains and its
    effective sample size (:func:`chain_diagnostics`).

    Why not independence sampling from the Laplace picture: the loss is not quadratic at its scale. AM RESO's loop
    saturates over much of the Laplace ellipsoid (the loss jumps by 100 and more), so a proposal drawn from it
    is accepted a few times in a hundred; local steps follow the ridge the data leave."""
    x = np.asarray(x, dtype=float)
    d = len(x)
    burn = check_number("burn_in", burn_in, 1, integer=True)
    rounds = -(-check_number("proposals", proposals, 1, integer=True) // chains)
    if rounds <= burn:
        raise ValueError(f"posterior proposals={proposals} is {rounds} round(s) of {chains} chains, none after the "
                         f"{burn} burn-in rounds: give more than {burn * chains}")
    chol = np.linalg.cholesky(np.asarray(cov) + 1e-12 * np.eye(d))
    rng = np.random.default_rng(seed)
    states = [problem.evaluate(x)[0]] * chains
    seeds = [np.asarray(z, dtype=float) for z in archive]
    bad = next((z for z in seeds if z.shape != (d,) or not np.isfinite(z).all()), None)
    if bad is not None:
        raise ValueError(f"archive state {bad.tolist()} is not allowed: each state a row of {d} finite values")
    archive = [x] * chains + list(seeds)
    scale = 2.38 / math.sqrt(d)
    kept, accepted, outside, tried = [], 0, 0, 0
    bar = _bar(progress, rounds, "posterior")
    for k in range(rounds):
        here = np.array([s["x"] for s in states])
        walk = scale * rng.standard_normal((chains, d)) @ chol.T
        if k < burn:
            steps = here + walk
        else:
            z = np.asarray(archive)[np.array([rng.choice(len(archive), 2, replace=False) for _ in range(chains)])]
            gamma = 1.0 if (k - burn) % JUMP_EVERY == JUMP_EVERY - 1 else 2.38 / math.sqrt(2 * d)
            steps = here + gamma * (z[:, 0] - z[:, 1]) + JITTER * walk
        inside = np.all((steps >= problem.lower) & (steps <= problem.upper), axis=1)
        rows = iter(problem.evaluate(steps[inside]) if inside.any() else [])
        u = rng.uniform(size=chains)
        moved = 0
        for c in range(chains):
            if not inside[c]:
                continue
            row = next(rows)
            if math.log(u[c]) < states[c]["loss"] - row["loss"]:
                states[c] = row
                moved += 1
        archive += [s["x"] for s in states]
        if k < burn:  # adapt, then hold: the kept rounds are a Markov chain given the archive
            scale *= math.exp(3.0 * (moved / chains - TARGET_ACCEPTANCE) / math.sqrt(k + 1))
        else:
            kept += states
            accepted += moved
            outside += int(chains - inside.sum())
            tried += chains
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    distinct = len({tuple(r["x"]) for r in kept})
    diag = chain_diagnostics(np.array([r["x"] for r in kept]).reshape(-1, chains, d))
    return {"method": f"{chains} chains from the optimum: {burn} burn-in rounds of a random walk on the Laplace "
                      f"covariance (its scale adapted to {scale:.3g}), then {rounds - burn} rounds of "
                      f"differential-evolution steps from an archive (DE-MCz) that starts with {len(seeds)} "
                      f"states of the search",
            "proposals": rounds * chains, "kept": len(kept), "outside_box": outside, "accepted": accepted,
            "acceptance": accepted / max(tried, 1), "distinct": distinct, "chains": chains, "chain": kept,
            "archive_start": len(seeds),
            "r_hat": dict(zip(problem.free, diag["r_hat"])), "ess": dict(zip(problem.free, diag["ess"])),
            "best_loss": min(r["loss"] for r in kept)}


# ---------------------------------------------------------------------------------------------- the file
def report(problem: Problem, result: dict, lap: dict, post: dict | None) -> dict:
    """The identification file: the best unknowns (and the scenario's ``overrides``), their residuals, Table 3 of
    all six observers (fitted or predicted), how the optimiser ended, the Laplace picture, the posterior's summary
    (its samples' unknowns and costs) and the share of it in which each of the paper's findings holds, with that
    share in each chain and the standard error their spread gives."""
    best = result["best"]
    values = problem.values(best["x"])
    targets = paper_targets()
    held_out = [o for o in OBSERVERS if o not in problem.fit]
    table = _table(problem, best["x"], targets)
    data = data_residuals(problem, best["residuals"])
    cells = 2 * len(problem.fit)
    dof = max(cells - lap["effective_parameters"], 1.0)
    out = {"hypothesis": problem.hypothesis, "overrides": scenario_overrides(values), "unknowns": values,
           "free": problem.free, "fixed": {n: {"value": f.value, "reason": f.reason} for n, f in FIXED.items()},
           "fit": problem.fit, "loss": best["loss"], "data_loss": 0.5 * float(np.dot(data, data)),
           "prior_loss": best["loss"] - 0.5 * float(np.dot(data, data)),
           "residuals": dict(zip(residual_names(problem), best["residuals"])), "table3": table,
           "sigma": SIGMA, "sigma_hat": SIGMA * math.sqrt(float(np.dot(data[:cells], data[:cells])) / dof),
           "optimiser": {k: v for k, v in result.items() if k != "best"},
           "laplace": {k: lap[k] for k in ("singular_values", "directions", "effective_parameters", "std",
                                           "covariance")},
           "findings": findings(best["costs"]), "T": problem.T, "substeps": ESTIMATED.mount.substeps,
           "bounds": {n: [PARAMETERS[n].low, PARAMETERS[n].high] for n in problem.free}}
    if held_out:
        out["prediction"] = _prediction_scores(table)
    if post is not None:
        chain = post["chain"]
        shares = {}
        for row in chain:
            for claim, holds in findings(row["costs"]).items():
                shares.setdefault(claim, []).append(bool(holds))
        quantiles = {}
        for name in problem.free:
            v = np.array([problem.values(r["x"])[name] for r in chain])
            quantiles[name] = [float(np.quantile(v, q)) for q in (0.05, 0.5, 0.95)]
        cost_quantiles = {}
        for o in problem.fit:
            for c in ("J_e", "J_u"):
                v = [r["costs"][o][c] for r in chain if c in r["costs"].get(o, {})]
                if v:
                    cost_quantiles[f"{o} {c}"] = [float(np.quantile(v, q)) for q in (0.05, 0.5, 0.95)]
        out["posterior"] = {k: post[k] for k in ("method", "chains", "archive_start", "proposals", "kept",
                                                 "outside_box", "accepted", "acceptance", "distinct", "r_hat",
                                                 "ess", "best_loss")}
        # the kept states are round by round, chain after chain: each chain's share, and from their spread the
        # share's standard error (the chains are the replicates; states within one are correlated, and as the
        # chains share one archive the spread understates the error: scripts/bench_posterior.py)
        per_chain = {c: np.array(h, dtype=float).reshape(-1, post["chains"]).mean(axis=0)
                     for c, h in shares.items()}
        out["posterior"].update(parameters_5_50_95=quantiles, costs_5_50_95=cost_quantiles,
                                findings={c: sum(h) / len(h) for c, h in shares.items()},
                                findings_se={c: float(m.std(ddof=1) / math.sqrt(len(m)))
                                             for c, m in per_chain.items()},
                                findings_by_chain={c: m.round(3).tolist() for c, m in per_chain.items()},
                                samples=[problem.values(r["x"]) for r in chain])
    return out


def _table(problem: Problem, x, targets: dict) -> dict:
    """Table 3 of all six observers at ``x`` (the fitted ones, the held-out ones predicted), AM RESO's cells the
    means over :data:`PHASES` with each phase's J_e beside."""
    scn = problem.scenario(x)
    cells = cell_costs(OBSERVERS, replay_many(cell_runs(scn, OBSERVERS, targets, problem.T, True),
                                              nthread=problem.nthread))
    table = {}
    for o, c in cells.items():
        row = {"status": c["status"], "fitted": o in problem.fit, "paper_J_e": targets[o]["J_e"],
               "paper_J_u": targets[o]["J_u"]}
        if "J_e" in c:
            row.update(J_e=c["J_e"], J_u=c["J_u"], J_e_error=c["J_e"] / targets[o]["J_e"] - 1,
                       J_u_error=c["J_u"] / targets[o]["J_u"] - 1)
            if o == "am-reso":
                row["J_e_phases"] = [res.costs["J_e"] for res in c["results"]]
                if c["status"] == "ok":
                    row["spectrum_peak"], row["spectrum_peak_over_band"] = _peak(c["results"], scn.t_from)
        table[o] = row
    return table


#: the naive prediction of each held-out AM row: its Luenberger counterpart's paper values
_COUNTERPART = {"am-eso3": "eso3", "am-eso5": "eso5", "am-reso": "reso"}


def _prediction_scores(table: dict) -> dict:
    """The held-out rows' score, the sum over their cells of log(model / paper)^2, beside the naive baseline's (the
    Luenberger counterpart's paper values as the prediction): the fit predicts only where it scores lower."""
    held = [o for o, row in table.items() if not row["fitted"]]
    model, naive = 0.0, 0.0
    for o in held:
        row, base = table[o], table.get(_COUNTERPART.get(o, ""), {})
        for c in ("J_e", "J_u"):
            model += math.log(row[c] / row[f"paper_{c}"]) ** 2 if c in row else FAIL**2 * SIGMA**2
            if base:
                naive += math.log(base[f"paper_{c}"] / row[f"paper_{c}"]) ** 2
    return {"held_out": held, "model": model, "naive_baseline": naive, "predicts": model < naive}
