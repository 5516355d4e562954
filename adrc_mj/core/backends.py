"""Where parallel work runs: this machine's cores (joblib's loky processes), a Dask cluster or Ray, as one joblib
context. A sweep (:mod:`adrc_mj.front.sweep`) sends its runs there, an identification (:mod:`adrc_mj.mount.identify`)
its batches of replays (:func:`adrc_mj.mount.replay.replay_chunks`)."""
from __future__ import annotations

import contextlib
import logging
import math
import numbers
import os
import signal
import socket
import tempfile
import threading

__all__ = ["BACKENDS", "JOBS_PER_CORE", "check_jobs", "parallel_backend", "dask_client"]

BACKENDS = ("local", "dask", "ray")
JOBS_PER_CORE = 4  # local workers beyond the cores only cost memory (each process holds the simulator)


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


def dask_client(address: str, wait: float = 20.0):
    from dask.distributed import Client
    return _connect(lambda: Client(address, timeout=10), address, "Dask scheduler", wait)


@contextlib.contextmanager
def _children_ignore_sigint():
    """Processes started in the block ignore SIGINT (an ignored signal stays ignored across exec, and Python then
    installs no KeyboardInterrupt handler); the parent's Ctrl-C stops them in order instead."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def check_jobs(n_jobs, address: str | None = None) -> int | None:
    """``n_jobs`` as a number of workers (None: one per core): an integer >= 1, and here at most
    :data:`JOBS_PER_CORE` per core (a cluster at an address has its own workers)."""
    if n_jobs is None:
        return None
    cores = os.cpu_count() or 1
    high = math.inf if address else JOBS_PER_CORE * cores
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, numbers.Integral) or not 1 <= n_jobs <= high:
        raise ValueError(f"n_jobs={n_jobs!r} is not allowed: an integer number of workers >= 1" +
                         (f" and <= {high} ({JOBS_PER_CORE} per core of the {cores} here: more only cost memory)"
                          if address is None else ""))
    return int(n_jobs)


def _cluster_loggers():
    """Dask's, tornado's and asyncio's loggers, children included: dask's config gives some children their own level
    and handler (``tornado.application`` logs at ERROR), which a parent's level does not reach."""
    roots = ("distributed", "asyncio", "tornado")
    names = {*roots, *(name for name in list(logging.root.manager.loggerDict) if name.split(".")[0] in roots)}
    return [logging.getLogger(name) for name in sorted(names)]


@contextlib.contextmanager
def parallel_backend(backend: str, address: str | None = None, n_jobs: int | None = None):
    """joblib's parallel config for ``backend`` (:data:`BACKENDS`), its workers stopped on the way out, Ctrl-C and
    SIGTERM included; dask and ray start a local cluster without an address."""
    import joblib
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; known: {', '.join(BACKENDS)}")
    n_jobs = check_jobs(n_jobs, address)
    if backend == "local":
        if address:
            raise ValueError(f"--address {address!r} is for the dask and ray backends, not local")
        try:
            with joblib.parallel_config(backend="loky", n_jobs=n_jobs or os.cpu_count()):
                yield
        except BaseException:  # Ctrl-C, SIGTERM (as the CLI raises it), a failure: no worker outlives the sweep
            from joblib.externals.loky import get_reusable_executor
            get_reusable_executor().shutdown(wait=False, kill_workers=True)
            raise
    elif backend == "dask":
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise ValueError("backend 'dask' needs dask.distributed: pip install 'adrc-mj[dask]'") from None
        with contextlib.ExitStack() as stack:
            # after an interrupt, until the cluster is down: Ctrl-C or SIGTERM reached the workers too, and the
            # teardown logs its closed connections (tracebacks of a comm read) for what the user asked for
            levels = {}
            stack.callback(lambda: [lg.setLevel(level) for lg, level in levels.items()])
            if address:
                client = stack.enter_context(dask_client(address))
            else:
                with _children_ignore_sigint():  # Ctrl-C is the parent's to handle: no trace from each worker
                    cluster = stack.enter_context(LocalCluster(n_workers=n_jobs or os.cpu_count(),
                                                               threads_per_worker=1, processes=True,
                                                               host="127.0.0.1", dashboard_address=None,
                                                               silence_logs=logging.ERROR))
                client = stack.enter_context(Client(cluster))
            with joblib.parallel_config(backend="dask", n_jobs=-1, wait_for_workers_timeout=30, client=client):
                try:
                    yield
                except BaseException:
                    for lg in _cluster_loggers():
                        levels[lg] = lg.level
                        lg.setLevel(logging.CRITICAL)
                    raise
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
