"""Sweeps: the grid observers x omega_o x seeds x overrides, run on all cores or a cluster, written as it goes.

Each run is one :func:`evaluate` call, independent of the others, so the grid is an embarrassingly parallel map
of :func:`run_one`: joblib's ``Parallel`` with ``loky`` processes (``local``) or a Dask distributed client
(``dask``), or Ray tasks (``ray``), results taken in completion order. Each row is appended to a
JSON-lines file and flushed the moment its run finishes, so a crash or Ctrl-C loses only the runs in flight, and
running the same sweep again skips every run already in the file.
"""
from __future__ import annotations

import contextlib
import itertools
import json
import math
import os
import socket
import tempfile
import threading
import time
from dataclasses import dataclass

import numpy as np

from .observers import Unstable, parse_name
from .scenarios import get_scenario

BACKENDS = ("local", "dask", "ray")
FIELDS = ("scenario", "observer", "omega_o", "seed", "overrides", "status", "J_e", "J_u", "J_f", "J_f_true",
          "wall_s")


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
        values = np.geomspace(start, stop, n) if spacing == "log" else np.linspace(start, stop, n)
    else:
        try:
            values = [float(v) for v in text.replace(" ", ",").split(",") if v]
        except ValueError:
            raise ValueError(f"--omega-o {text!r}: expected numbers separated by commas") from None
    values = [float(v) for v in values]
    if not values:
        raise ValueError("--omega-o is empty: give at least one omega_o")
    bad = [v for v in values if not (math.isfinite(v) and v > 0)]
    if bad:
        raise ValueError(f"--omega-o {bad[0]:g} is not allowed: every omega_o must be finite and > 0")
    return values


def grid(scenario: str, observers, omegas, seeds, overrides: dict | None = None) -> list[Run]:
    """The runs of the cartesian product. ``overrides`` maps a key to one value or a list of values (each list
    is one more axis of the grid). Every observer name and override value is checked before anything runs."""
    observers, omegas, seeds = list(observers), [float(w) for w in omegas], [int(s) for s in seeds]
    for name, axis in (("observers", observers), ("omega_o", omegas), ("seeds", seeds)):
        if not axis:
            raise ValueError(f"the sweep's {name} are empty: the grid has no runs")
    for obs in observers:
        parse_name(obs)
    axes = [[(k, _value(v)) for v in (vs if isinstance(vs, (list, tuple)) else [vs])]
            for k, vs in sorted((overrides or {}).items())]
    combos = [tuple(c) for c in itertools.product(*axes)]
    for combo in combos:
        get_scenario(scenario, dict(combo))  # a bad key or value fails now, naming it
    return [Run(scenario, obs, w, s, combo)
            for combo in combos for obs in observers for w in omegas for s in seeds]


def evaluate(scenario, observer: str, omega_o: float, overrides: dict | None = None, seeds=(0,)) -> dict:
    """One row: the costs (means over ``seeds``) and a status. An unstable observer or loop, a diverging or
    saturated mount run, is a row with its status (and no costs), not an error: it is a result of the sweep."""
    from .replay import Diverged
    from .simulation import simulate
    row = {"observer": observer, "omega_o": float(omega_o)}
    try:
        row.update(simulate(scenario, observer, omega_o, overrides, seeds=seeds).summary())
    except Unstable as err:
        row["status"] = "observer unstable" if str(err).startswith("observer") else "loop unstable"
        return row
    except Diverged as err:
        row["status"] = f"diverged at t={err.t:.2f} s"
        return row
    row["status"] = (f"torque saturated {100 * row['saturated']:.0f} % of the time" if row.get("saturated")
                     else "ok")
    return row


def run_one(run: Run) -> dict:
    """Evaluate one run; the row carries everything needed to resume and to plot."""
    start = time.perf_counter()
    row = evaluate(run.scenario, run.observer, run.omega_o, dict(run.overrides), seeds=(run.seed,))
    out = {"scenario": run.scenario, "observer": run.observer, "omega_o": float(run.omega_o), "seed": run.seed,
           "overrides": dict(run.overrides)}
    out.update({k: row.get(k) for k in FIELDS if k not in out and k != "wall_s"})
    out.update({k: v for k, v in row.items() if k not in out})  # mount extras: J_e_arcsec, saturated, ...
    out["wall_s"] = time.perf_counter() - start
    return out


def read_rows(path) -> list[dict]:
    """The rows of a sweep file. A last line cut short (a run killed while writing) is dropped from the file, so
    that run is simply done again; any other unreadable line is an error naming it."""
    if not os.path.exists(path):
        return []
    with open(path, "rb") as fh:
        data = fh.read()
    lines = data.split(b"\n")
    rows, good = [], 0
    for i, line in enumerate(lines):
        if not line.strip():
            good += len(line) + 1
            continue
        try:
            row = json.loads(line)
            if not isinstance(row, dict) or not {"scenario", "observer", "omega_o", "seed"} <= set(row):
                raise ValueError(f"{path}: line {i + 1} is not a sweep row (needs scenario, observer, omega_o and "
                                 f"seed): {line[:80]!r}")
            rows.append(row)
        except json.JSONDecodeError:
            if i == len(lines) - 1:  # the interrupted write: no newline after it
                with open(path, "r+b") as fh:
                    fh.truncate(good)
                break
            raise ValueError(f"{path}: line {i + 1} is not a JSON object: {line[:80]!r}") from None
        good += len(line) + 1
    if lines[-1].strip() and good > len(data):  # a whole last row whose newline was never written
        with open(path, "ab") as fh:
            fh.write(b"\n")
    return rows


def _reachable(address: str, what: str, timeout: float = 5.0):
    """Fail fast, naming the address, when nothing listens there (Ray would retry for minutes)."""
    host, _, port = address.rpartition("://")[2].rpartition(":")
    if not port.isdigit():
        raise ValueError(f"--address {address!r} is not HOST:PORT (or SCHEME://HOST:PORT) for {what}")
    try:
        socket.create_connection((host or "127.0.0.1", int(port)), timeout=timeout).close()
    except OSError as err:
        raise ValueError(f"cannot reach the {what} at --address {address!r}: {err}") from None


def _connect(connect, address: str, what: str, wait: float = 20.0):
    """``connect()`` to the cluster at ``address``, or a ValueError naming it. Something that listens there but is
    no Dask scheduler or Ray head can stall the handshake past the client's own timeouts (or send garbage that
    reads as a frame of exabytes), so the connection is made in a daemon thread given ``wait`` seconds."""
    _reachable(address, what)
    box = {}

    def run():
        try:
            box["result"] = connect()
        except BaseException as err:  # noqa: BLE001 - any failure here means: no usable cluster
            box["error"] = err
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(wait)
    if "result" not in box:
        why = box.get("error", f"no answer within {wait:g} s")
        raise ValueError(f"no {what} answers at --address {address!r}: {why}")
    return box["result"]


def _dask_client(address: str, wait: float = 20.0):
    from dask.distributed import Client
    return _connect(lambda: Client(address, timeout=10), address, "Dask scheduler", wait)


@contextlib.contextmanager
def _backend(backend: str, address: str | None, n_jobs: int | None):
    """joblib parallel config for ``backend``; dask and ray start a local cluster without an address."""
    import joblib
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; known: {', '.join(BACKENDS)}")
    if backend == "local":
        if address:
            raise ValueError(f"--address {address!r} is for the dask and ray backends, not local")
        with joblib.parallel_config(backend="loky", n_jobs=n_jobs or os.cpu_count()):
            yield
    elif backend == "dask":
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise ValueError("backend 'dask' needs dask.distributed: pip install 'adrc-mj[dask]'") from None
        with contextlib.ExitStack() as stack:
            if address:
                client = stack.enter_context(_dask_client(address))
            else:
                cluster = stack.enter_context(LocalCluster(n_workers=n_jobs or os.cpu_count(), threads_per_worker=1,
                                                           processes=True, host="127.0.0.1",
                                                           dashboard_address=None))
                client = stack.enter_context(Client(cluster))
            with joblib.parallel_config(backend="dask", n_jobs=-1, wait_for_workers_timeout=30, client=client):
                yield
    else:
        try:
            import ray
        except ImportError:
            raise ValueError("backend 'ray' needs ray: pip install 'adrc-mj[ray]'") from None
        options = dict(include_dashboard=False, ignore_reinit_error=True, log_to_driver=False)
        # Ray workers put the driver's working directory first on sys.path; started from a source checkout
        # they would import its adrc_mj/ (which lacks models/ and envs/) instead of the installed package.
        with contextlib.chdir(tempfile.gettempdir()):
            if address and address != "auto":
                _connect(lambda: ray.init(address=address, **options), address, "Ray cluster")
            else:
                try:
                    ray.init(address=address, num_cpus=None if address else (n_jobs or os.cpu_count()), **options)
                except (ConnectionError, RuntimeError, ValueError) as err:
                    raise ValueError(f"cannot start or reach Ray (address {address!r}): {err}") from None
        try:
            yield
        finally:
            ray.shutdown()


def _results(todo: list[Run], backend: str):
    """Rows in completion order, from joblib's ``Parallel`` under the active backend. joblib's Ray backend can
    neither stream results nor keep its pool between calls (about 1.4 s each), so Ray gets its own futures:
    one task per run, taken as they finish."""
    import joblib
    if backend != "ray":
        yield from joblib.Parallel(return_as="generator_unordered")(joblib.delayed(run_one)(r) for r in todo)
        return
    import ray
    task = ray.remote(num_cpus=1)(run_one)
    pending = [task.remote(r) for r in todo]
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        yield ray.get(ready[0])


def sweep(runs: list[Run], out, backend: str = "local", address: str | None = None, n_jobs: int | None = None,
          progress: bool = True) -> dict:
    """Run every run of ``runs`` not already in the JSON-lines file ``out``, appending each row as it finishes.
    Returns counts: ``done`` (this call), ``skipped`` (already in the file)."""
    from tqdm import tqdm
    if not runs:
        raise ValueError("the sweep's grid is empty: no runs")
    if n_jobs is not None and n_jobs < 1:
        raise ValueError(f"n_jobs={n_jobs} is not allowed: at least 1 worker")
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    have = {_key_of(r) for r in read_rows(out)}
    todo = [r for r in runs if r.key not in have]
    done = 0
    if todo:
        with _backend(backend, address, n_jobs), open(out, "a") as fh, \
                tqdm(total=len(runs), initial=len(runs) - len(todo), disable=not progress, unit="run") as bar:
            for row in _results(todo, backend):
                fh.write(json.dumps(row) + "\n")
                fh.flush()
                done += 1
                bar.update()
    return {"done": done, "skipped": len(runs) - len(todo)}


def export(rows: list[dict], path) -> str:
    """Write sweep rows as CSV (``.csv``) or Parquet (``.parquet``, needs pyarrow); overrides become columns
    named ``set:KEY``."""
    import csv
    if not rows:
        raise ValueError("no rows to export")
    keys = sorted({k for r in rows for k in r.get("overrides", {})})
    extra = sorted({k for r in rows for k in r} - set(FIELDS))
    columns = [c for c in FIELDS if c != "overrides"] + [f"set:{k}" for k in keys] + extra
    table = [{**{c: r.get(c) for c in columns if not c.startswith("set:")},
              **{f"set:{k}": r.get("overrides", {}).get(k) for k in keys}} for r in rows]
    ext = os.path.splitext(str(path))[1].lower()
    if ext == ".csv":
        with open(path, "w", newline="") as fh:
            writer = csv.DictWriter(fh, columns)
            writer.writeheader()
            writer.writerows(table)
    elif ext == ".parquet":
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise ValueError("Parquet export needs pyarrow: pip install pyarrow (or export to .csv)") from None
        pq.write_table(pa.Table.from_pylist(table), path)
    else:
        raise ValueError(f"export to {path!r}: the extension must be .csv or .parquet")
    return str(path)
