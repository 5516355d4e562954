"""Sweeps: the grid observers x omega_o x seeds x overrides, run on all cores or a cluster, written as it goes.

Each linear run is one :func:`evaluate` call, independent of the others, so that part of the grid is an
embarrassingly parallel map of :func:`run_one`: joblib's ``Parallel`` with ``loky`` processes (``local``) or a
Dask distributed client (``dask``), or Ray tasks (``ray``), results taken in completion order. Mount runs go to
the compiled engine in batches of :data:`MOUNT_BATCH` (:func:`mount_rows`), one batch per task. Each row is appended
to a JSON-lines file and written the moment its run finishes, so a crash or Ctrl-C loses only the runs in flight,
and running the same sweep again skips every run already in the file. A grid point whose run raises is a row with
its status too. The file is locked while a sweep writes it: a second sweep on it is refused (its rows would
duplicate the first one's). Only the sweep that writes a file repairs a last line cut short; readers skip it.
"""
from __future__ import annotations

import contextlib
import fcntl
import itertools
import json
import math
import numbers
import os
import stat
import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from adrc_mj.core.backends import check_jobs, parallel_backend
from adrc_mj.core.files import atomic_path
from adrc_mj.core.observers import Unstable, check_omega, parse_name
from adrc_mj.core.validation import check_budget, check_seed
from adrc_mj.mount.replay import MOUNT_BATCH, STATUSES
from adrc_mj.scenarios import get_scenario

FIELDS = ("scenario", "observer", "omega_o", "seed", "overrides", "status", "J_e", "J_u", "J_f", "J_f_true",
          "wall_s")
#: a row's status: one of the replay's (ok, saturated, diverged, unstable, failed), or error (its run raised)
ROW_STATUSES = (*STATUSES, "error")
# Memory per run of a grid: the Run, its key in the set of done runs, and its row when read back to resume
# (measured: about 250 bytes for the first two, 1-1.5 kB for a row).
BYTES_PER_RUN = 2048
MAX_LINE = 2**20  # a row is under 1 kB; a longer line is no row, and is not read whole into memory


class CutRowWarning(UserWarning):
    """A sweep file's last line is cut short (its run was interrupted while writing it, or is being written
    now): a reader skips it; only the sweep that writes the file removes it."""


@dataclass(frozen=True)
class Run:
    """One point of the grid; ``overrides`` as sorted (key, value) pairs so that a run is hashable."""

    scenario: str
    observer: str
    omega_o: float
    seed: int
    overrides: tuple = ()

    @property
    def key(self) -> tuple:
        return self.scenario, self.observer, float(self.omega_o), int(self.seed), self.overrides


def _value(v):
    """An override value as the rows carry it: a number where it reads as one (so exported columns are numeric,
    and ``2.5`` from the command line and 2.5 from a file are the same run)."""
    if isinstance(v, str):
        for cast in (int, float):
            try:
                return cast(v.strip())
            except ValueError:
                pass
        return v.strip()
    return v


def _key_of(row: dict) -> tuple:
    return (row["scenario"], row["observer"], float(row["omega_o"]), int(row["seed"]),
            tuple(sorted((k, _value(v)) for k, v in row.get("overrides", {}).items())))


def parse_omegas(text: str) -> list[float]:
    """``"80,140,450"`` (a list) or ``"START:STOP:N"`` (linear) / ``"START:STOP:N:log"`` (log-spaced), ends
    included. Every omega_o must be finite and > 0."""
    text = str(text).strip()
    if ":" in text:
        parts = text.split(":")
        spacing = parts.pop() if len(parts) == 4 else "lin"
        if len(parts) != 3 or spacing not in ("lin", "log"):
            raise ValueError(f"--omega-o {text!r}: expected START:STOP:N or START:STOP:N:log")
        try:
            start, stop, n = float(parts[0]), float(parts[1]), int(parts[2])
        except ValueError:
            raise ValueError(f"--omega-o {text!r}: START and STOP must be numbers and N an integer") from None
        if n < 1 or not (0 < start and 0 < stop) or (n > 1 and start == stop):
            raise ValueError(f"--omega-o {text!r}: need START, STOP > 0, START != STOP and N >= 1")
        check_budget(f"--omega-o {text!r} ({n:,} values, each at least one run)", n, BYTES_PER_RUN)
        values = np.geomspace(start, stop, n) if spacing == "log" else np.linspace(start, stop, n)
    else:
        try:
            values = [float(v) for v in text.replace(" ", ",").split(",") if v]
        except ValueError:
            raise ValueError(f"--omega-o {text!r}: expected numbers separated by commas") from None
    values = [float(v) for v in values]
    if not values:
        raise ValueError("--omega-o is empty: give at least one omega_o")
    for v in values:
        check_omega(v, "--omega-o")
    return values


def grid(scenario: str, observers, omegas, seeds, overrides: dict | None = None) -> list[Run]:
    """The runs of the cartesian product. ``overrides`` maps a key to one value or a list of values (each list
    is one more axis of the grid). Every observer name, omega_o, seed and override value is checked, and the
    grid's memory (:data:`BYTES_PER_RUN` a run) is checked against ``ADRC_MJ_MAX_MEMORY``, before anything runs.
    A value given twice on an axis (``80, 80.0``) is one point of the grid: each run is run once."""
    for name, axis, example in (("observers", observers, "['eso3', 'reso']"), ("omegas", omegas, "[80, 140]"),
                                ("seeds", seeds, "range(5)")):
        if not isinstance(axis, (list, tuple, range, np.ndarray)):  # a string would be a list of letters
            raise ValueError(f"{name}={axis!r} is not allowed: a list (or range) of values, e.g. {example}")
    if overrides is not None and not isinstance(overrides, Mapping):
        raise ValueError(f"overrides={overrides!r} is not allowed: a dict of keys to a value or a list of values")
    axes = [list(dict.fromkeys((k, _value(v)) for v in (vs if isinstance(vs, (list, tuple)) else [vs])))
            for k, vs in sorted((overrides or {}).items())]
    n_combos = math.prod(len(a) for a in axes)
    n_runs = len(observers) * len(omegas) * len(seeds) * n_combos
    check_budget(f"the sweep grid of {len(observers):,} observers x {len(omegas):,} omega_o x {len(seeds):,} seeds "
                 f"x {n_combos:,} override sets ({n_runs:,} runs)", n_runs, BYTES_PER_RUN)
    for name, axis in (("observers", observers), ("omega_o", omegas), ("seeds", seeds)):
        if not len(axis):
            raise ValueError(f"the sweep's {name} are empty: the grid has no runs")
    for obs in observers:
        parse_name(obs)
    observers = list(dict.fromkeys(observers))
    omegas = list(dict.fromkeys(check_omega(w) for w in omegas))
    seeds = list(dict.fromkeys(check_seed(s) for s in seeds))
    combos = [tuple(c) for c in itertools.product(*axes)]
    for combo in combos:
        get_scenario(scenario, dict(combo))  # a bad key or value fails now, naming it
    return [Run(scenario, obs, w, s, combo)
            for combo in combos for obs in observers for w in omegas for s in seeds]


def evaluate(scenario, observer: str, omega_o: float, overrides: dict | None = None, seeds=(0,)) -> dict:
    """One row: the costs (means over ``seeds``) and a status (:data:`STATUSES`; ``error`` says why a run has no
    costs). An unstable observer or loop, a diverging or saturated mount run, is a row with its status, not an
    exception: it is a result of the sweep."""
    from adrc_mj.mount.replay import Diverged
    from adrc_mj.simulation import simulate
    row = {"observer": observer, "omega_o": float(omega_o)}
    try:
        row.update(simulate(scenario, observer, omega_o, overrides, seeds=seeds, trace=False).summary())
    except Unstable as err:
        return {**row, "status": "unstable", "error": str(err)}
    except Diverged as err:
        return {**row, "status": "diverged", "error": str(err)}
    return {**row, "status": "saturated" if row.get("saturated") else "ok"}


def run_one(run: Run) -> dict:
    """Evaluate one run; the row carries everything needed to resume and to plot. A run that raises (omega_o =
    1e12 overflows, a linear ``controller.tau_max`` is reached, MuJoCo gives up) is a row of status ``error``
    with the message: one grid point must not abort the sweep, and a rerun skips it like any other done run."""
    start = time.perf_counter()
    try:
        row = evaluate(run.scenario, run.observer, run.omega_o, dict(run.overrides), seeds=(run.seed,))
    except (ValueError, ArithmeticError, RuntimeError) as err:  # not MemoryError, OSError, Ctrl-C: not results
        row = {"status": "error", "error": str(err)}
    return _row(run, row, time.perf_counter() - start)


def _row(run: Run, result: dict, wall_s: float) -> dict:
    out = {"scenario": run.scenario, "observer": run.observer, "omega_o": float(run.omega_o), "seed": run.seed,
           "overrides": dict(run.overrides)}
    out.update({k: result.get(k) for k in FIELDS if k not in out and k != "wall_s"})
    out.update({k: v for k, v in result.items() if k not in out})  # mount extras: J_e_arcsec, saturated, error
    out["wall_s"] = wall_s
    return out


def _why(err: OSError, path: str) -> str:
    """An OSError's reason, with the path it concerns where that is not ``path`` itself (a parent folder)."""
    other = err.filename is not None and os.fspath(err.filename) != path
    return (err.strerror or str(err)) + (f" ({err.filename})" if other else "")


def _is_sweep_file(path: str) -> bool:
    """True for an existing regular file, False when nothing is there; OSError naming ``path`` for a folder, a
    device, a pipe or a socket (reading /dev/full or /dev/zero would never end, a pipe would block)."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return False
    except OSError as err:
        raise OSError(f"cannot use {path!r} as a sweep file: {_why(err, path)}") from None
    if stat.S_ISDIR(mode):
        raise OSError(f"{path!r} is a folder, not a sweep file: give a file name, e.g. "
                      f"{os.path.join(path, 'sweep.jsonl')!r}")
    if not stat.S_ISREG(mode):
        raise OSError(f"{path!r} is not a regular file (a device, pipe or socket): a sweep file must be one")
    return True


def _row_problem(row) -> str | None:
    """What makes a decoded line no sweep row (as :func:`run_one` writes them), or None."""
    if not isinstance(row, dict):
        return "not a JSON object"
    missing = [k for k in ("scenario", "observer", "omega_o", "seed") if k not in row]
    if missing:
        return f"needs scenario, observer, omega_o and seed; no {', '.join(missing)}"
    for key, value in row.items():
        number = isinstance(value, numbers.Real) and not isinstance(value, bool)
        if key in ("scenario", "observer", "status"):
            ok, want = isinstance(value, str), "a string"
        elif key == "overrides":
            ok, want = isinstance(value, dict) and all(
                isinstance(v, (str, int, float, bool)) for v in value.values()), "an object of keys to values"
        elif key == "seed":
            ok, want = isinstance(value, int) and not isinstance(value, bool) and value >= 0, "an integer >= 0"
        elif key == "omega_o":
            ok, want = number and value > 0, "a number > 0"
        elif key in FIELDS or key == "saturated":  # what the plots and the exports compute with
            ok, want = number or value is None, "a number or null"
        else:  # further columns (the mount's extra costs) pass as they are
            ok, want = True, ""
        if not ok:
            return f"{key}={value!r}, expected {want}"
    return None


def read_rows(path, repair: bool = False) -> list[dict]:
    """The rows of a sweep file (none if it does not exist). A last line cut short (a run killed while writing
    it, or a sweep writing it now) is skipped with a :class:`CutRowWarning`; with ``repair`` (the sweep that owns
    the file, holding its lock) it is removed instead, so that run is simply done again, and a last row whose
    newline was never written gets it. Any other line that is no sweep row is a ValueError naming the file and
    the line; a folder, a device or an unreadable file is an OSError naming it."""
    path = os.fspath(path)
    if not _is_sweep_file(path):
        return []
    rows, cut, unterminated = [], None, False
    try:
        with open(path, "rb") as fh:
            for number in itertools.count(1):
                start = fh.tell()
                line = fh.readline(MAX_LINE + 1)
                if not line:
                    break
                unterminated = not line.endswith(b"\n")
                if unterminated and len(line) > MAX_LINE:
                    raise ValueError(f"{path}: line {number} is longer than {MAX_LINE >> 20} MiB: not a sweep file "
                                     f"(one short JSON row a line)")
                if not line.strip():
                    continue
                try:
                    row = json.loads(line)
                except ValueError:  # not JSON, or not even UTF-8 text
                    if unterminated:  # the last line, its write interrupted
                        cut = (number, start)
                        break
                    raise ValueError(f"{path}: line {number} is not JSON: not a sweep file? {line[:80]!r}") from None
                problem = _row_problem(row)
                if problem:
                    raise ValueError(f"{path}: line {number} is not a sweep row ({problem}): {line[:80]!r}")
                rows.append(row)
    except OSError as err:
        raise OSError(f"cannot read the sweep file {path!r}: {_why(err, path)}") from None
    if cut and not repair:
        warnings.warn(CutRowWarning(f"{path}: line {cut[0]} is cut short (a run interrupted while writing it, or "
                                    f"being written now): skipped"), stacklevel=2)
    elif repair and (cut or unterminated):
        try:
            with open(path, "r+b") as fh:
                if cut:
                    fh.truncate(cut[1])
                else:
                    fh.seek(0, os.SEEK_END)
                    fh.write(b"\n")
        except OSError as err:
            raise OSError(f"cannot repair the last line of the sweep file {path!r}: {_why(err, path)}") from None
    return rows


@contextlib.contextmanager
def _locked(path: str):
    """``path`` opened for appending and locked, so that a second sweep on it is refused: it would run and
    append every run the first one has not written yet."""
    _is_sweep_file(path)
    try:
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        # unbuffered: each row is one write, and a write that fails fails there, not once more at close
        fh = open(path, "ab", buffering=0)
    except OSError as err:
        raise OSError(f"cannot write the sweep file {path!r}: {_why(err, path)}") from None
    with fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise OSError(f"{path!r} is being written by another sweep (it holds the file's lock): let that one "
                          f"finish, or give another --out") from None
        yield fh


def _append(fh, path: str, row: dict) -> None:
    data = (json.dumps(row) + "\n").encode()
    try:
        while data:
            data = data[fh.write(data):]
    except OSError as err:
        raise OSError(f"cannot write to the sweep file {path!r}: {_why(err, path)}; the rows written before are "
                      f"kept, so the same command resumes once that is fixed") from None


def _is_mount(scenario) -> bool:
    from adrc_mj.mount.scenario import MountScenario
    return isinstance(get_scenario(scenario), MountScenario)


def _replay_each(items: list[dict], scenario) -> list:
    """``replay_many(items)``; if the batch raises, each run on its own, so that the one run that raises (an
    observer that cannot be built, a run too long to allow) gives its error in its place and the others their
    results, as :func:`run_one` does for a linear run."""
    from adrc_mj.mount.replay import replay_many
    try:
        return replay_many(items, scenario=scenario)
    except (ValueError, ArithmeticError, RuntimeError) as err:  # as run_one: not MemoryError, OSError, Ctrl-C
        if len(items) == 1:
            return [err]
    return [_replay_each([item], scenario)[0] for item in items]


def mount_rows(runs: list[Run]) -> list[dict]:
    """Rows of mount runs (of one scenario or several), each scenario's runs replayed as one compiled batch. A
    row's ``wall_s`` is its share of its batch's time, by the control periods it ran (none: 0)."""
    rows = [None] * len(runs)
    by_scenario: dict = {}
    for k, r in enumerate(runs):
        by_scenario.setdefault(r.scenario, []).append(k)
    for scenario, ks in by_scenario.items():
        start = time.perf_counter()
        results = _replay_each([{"observer": runs[k].observer, "omega_o": runs[k].omega_o, "seed": runs[k].seed,
                                 "overrides": dict(runs[k].overrides)} for k in ks], scenario)
        wall = time.perf_counter() - start
        periods = [0 if isinstance(res, Exception) else res.periods for res in results]
        for k, res, n in zip(ks, results, periods):
            if isinstance(res, Exception):
                result = {"status": "error", "error": str(res)}
            else:
                result = {**(res.costs or {}), "status": res.status, **({"error": res.error} if res.error else {})}
            rows[k] = _row(runs[k], result, wall * n / max(sum(periods), 1))
    return rows


def run_batch(runs: list[Run]) -> list[dict]:
    """The rows of a task: one linear run, or up to :data:`MOUNT_BATCH` mount runs as one compiled batch."""
    if len(runs) == 1 and not _is_mount(runs[0].scenario):
        return [run_one(runs[0])]
    return mount_rows(runs)


class _Registering:
    """A task that first registers the user's observers its runs name (:func:`register_observer`): a worker
    process has not run the script that registered them."""

    def __init__(self, task, builders: dict):
        self.task, self.builders = task, builders

    def __call__(self, *args):
        from adrc_mj.core.observers import registered, register_observer
        for name, build in self.builders.items():
            if not registered([name]):
                register_observer(name, build)
        return self.task(*args)


def _results(todo: list[Run], backend: str):
    """Rows in completion order. Linear runs are joblib tasks under the active backend, one run each; mount runs
    go in batches of :data:`MOUNT_BATCH` to the compiled engine, which threads over a batch by itself: locally
    they run in this process (worker processes would only split the cores it already uses), on Dask and Ray one
    batch per task. joblib's Ray backend can neither stream results nor keep its pool between calls (about 1.4 s
    each), so Ray gets its own futures, taken as they finish."""
    import joblib

    from adrc_mj.core.observers import registered
    builders = registered({r.observer for r in todo})
    run_one_, run_batch_ = _Registering(run_one, builders), _Registering(run_batch, builders)
    is_mount = [_is_mount(r.scenario) for r in todo]
    mount = [r for r, m in zip(todo, is_mount) if m]
    batches = [mount[i:i + MOUNT_BATCH] for i in range(0, len(mount), MOUNT_BATCH)]
    linear = [r for r, m in zip(todo, is_mount) if not m]
    if backend == "local":
        for batch in batches:
            yield from mount_rows(batch)
        if linear:
            yield from joblib.Parallel(return_as="generator_unordered")(joblib.delayed(run_one_)(r) for r in linear)
        return
    tasks = [[r] for r in linear] + batches
    if backend != "ray":
        for rows in joblib.Parallel(return_as="generator_unordered")(joblib.delayed(run_batch_)(t) for t in tasks):
            yield from rows
        return
    import ray
    task = ray.remote(num_cpus=1)(run_batch_)
    pending = [task.remote(t) for t in tasks]
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        yield from ray.get(ready[0])


def sweep(runs: list[Run], out, backend: str = "local", address: str | None = None, n_jobs: int | None = None,
          progress: bool = True) -> dict:
    """Run every run of ``runs`` not already in the JSON-lines file ``out``, appending each row as it finishes.
    Returns counts: ``done`` (this call), ``skipped`` (already in the file)."""
    from tqdm import tqdm
    if not runs:
        raise ValueError("the sweep's grid is empty: no runs")
    check_jobs(n_jobs, address)
    path = os.fspath(out)
    done = 0
    with _locked(path) as fh:
        have = {_key_of(r) for r in read_rows(path, repair=True)}
        todo = [r for r in runs if r.key not in have]
        if todo:
            with parallel_backend(backend, address, n_jobs), \
                    tqdm(total=len(runs), initial=len(runs) - len(todo), disable=None if progress else True,
                         unit="run") as bar:
                for row in _results(todo, backend):
                    _append(fh, path, row)
                    done += 1
                    bar.update()
    return {"done": done, "skipped": len(runs) - len(todo)}


def export(rows: list[dict], path) -> str:
    """Write sweep rows as CSV (``.csv``) or Parquet (``.parquet``, needs pyarrow); overrides become columns
    named ``set:KEY``."""
    import csv
    if not rows:
        raise ValueError("no rows to export")
    path = os.fspath(path)
    if os.path.isdir(path):
        raise OSError(f"export to {path!r}: that is a folder; give a file name ending .csv or .parquet")
    keys = sorted({k for r in rows for k in r.get("overrides", {})})
    extra = sorted({k for r in rows for k in r} - set(FIELDS))
    columns = [c for c in FIELDS if c != "overrides"] + [f"set:{k}" for k in keys] + extra
    table = [{**{c: r.get(c) for c in columns if not c.startswith("set:")},
              **{f"set:{k}": r.get("overrides", {}).get(k) for k in keys}} for r in rows]
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".csv", ".parquet"):
        raise ValueError(f"export to {path!r}: the extension must be .csv or .parquet")
    if ext == ".parquet":
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise ValueError("Parquet export needs pyarrow: pip install pyarrow (or export to .csv)") from None
    try:  # written whole beside the destination, then renamed: a full disk leaves the old export, or none
        with atomic_path(path) as part:
            if ext == ".csv":
                with open(part, "w", newline="") as fh:
                    writer = csv.DictWriter(fh, columns)
                    writer.writeheader()
                    writer.writerows(table)
            else:
                pq.write_table(pa.Table.from_pylist(table), part)
    except OSError as err:
        raise OSError(f"cannot write the export {path!r}: {_why(err, path)}") from None
    return path
