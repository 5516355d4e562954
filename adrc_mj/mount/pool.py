"""The process's worker threads for compiled batch jobs too short for numba's own threads: a control period of a
:class:`~adrc_mj.mount.engine.MountEngine` (about 0.17 ms for 64 simulations) and a step of a batched
:class:`~adrc_mj.ADRCPolicy` (about 8 us for 64 controllers). Every engine and policy of the process shares them.

Why not numba's threads: OpenMP's sleeping threads took longer to wake than a period saved (0.43-0.50 ms a step
against 0.46 ms on one thread), and its spinning ones stalled the step whenever another process held the second
core (1.1-1.5 ms). The workers here wait by yielding the core (``sched_yield``, about 5 ms), then nap 10 ms at a
time.

The protocol, all of it in compiled code (:mod:`adrc_mj.mount.engine` holds the job kinds and the workers' loop):

- A caller that wins ``BUSY`` writes the job table, then gives each thread (itself 0, the workers 1, 2, ...) a home
  share of the job's chunks: one word per thread, ``seq << 40 | end << 20 | next``, stored with release order. A
  caller that finds the pool busy (another Python thread's job) does its job alone.
- A thread takes chunks from the front of its own share, then steals from the back of the others', each take one
  compare-and-swap. A thread keeps the same simulations from period to period while the machine is quiet (their
  ``MjData`` stay in its core's cache), and the others take over what a thread that the OS holds back has not
  started.
- A valid take holds its job open, because the caller waits until ``DONE`` counts that chunk (each thread adds
  its chunks once it finds none left), so the table cannot change while the taker reads it. A take of an emptied
  share takes nothing; the job number in the word makes a take from a newer job a take of that job's work.
- The caller takes whatever is left and waits until every chunk is done: a job finishes even if no worker comes.
"""
from __future__ import annotations

import atexit
import os
import threading

import numba
import numpy as np
from numba import types
from numba.extending import intrinsic

from adrc_mj.core.jit import jit

_I64 = types.Array(types.int64, 1, "C")


def _slot(context, builder, sig, args):
    return builder.gep(context.make_array(sig.args[0])(context, builder, args[0]).data, [args[1]])


@intrinsic
def load(typingctx, ctl, idx):  # atomic: another thread writes it
    def codegen(context, builder, sig, args):
        return builder.load_atomic(_slot(context, builder, sig, args), "acquire", 8)
    return types.int64(_I64, types.intp), codegen


@intrinsic
def store(typingctx, ctl, idx, value):
    def codegen(context, builder, sig, args):
        builder.store_atomic(args[2], _slot(context, builder, sig, args), "release", 8)
        return context.get_dummy_value()
    return types.void(_I64, types.intp, types.int64), codegen


@intrinsic
def fetch_add(typingctx, ctl, idx, value):
    def codegen(context, builder, sig, args):
        return builder.atomic_rmw("add", _slot(context, builder, sig, args), args[2], "acq_rel")
    return types.int64(_I64, types.intp, types.int64), codegen


@intrinsic
def _swap(typingctx, ctl, idx, value):
    def codegen(context, builder, sig, args):
        return builder.atomic_rmw("xchg", _slot(context, builder, sig, args), args[2], "acq_rel")
    return types.int64(_I64, types.intp, types.int64), codegen


@intrinsic
def _cas(typingctx, ctl, idx, expected, value):  # returns the word found: ``expected`` if it was swapped
    def codegen(context, builder, sig, args):
        pair = builder.cmpxchg(_slot(context, builder, sig, args), args[2], args[3], "acq_rel", "acquire")
        return builder.extract_value(pair, 0)
    return types.int64(_I64, types.intp, types.int64, types.int64), codegen


sched_yield = types.ExternalFunction("sched_yield", types.int32())  # libc's, as the process has it
usleep = types.ExternalFunction("usleep", types.int32(types.uint32))

#: the most threads (the caller and the workers); the control words, a cache line apart: one share per thread, then
#: the job number, the number of shares, the chunks done, the stop word and the busy word; the job table's length
MAX_THREADS = 64
SEQ, SHARES, DONE, STOP, BUSY = (8 * (MAX_THREADS + k) for k in range(5))
_CTL, JOB = 8 * (MAX_THREADS + 5), 24
#: an idle worker calls sched_yield this many times (about 5 ms here: a vector env's steps come closer than that),
#: then sleeps 10 ms at a time (no caller waits for a sleeping worker: it takes the job itself)
SPINS, NAP_US = 20000, 10000
_M20, _SEQ_MASK = (1 << 20) - 1, (1 << 23) - 1

_jit = jit


@_jit
def chunks_for(n, workers, min_items):
    """Chunks of a job of ``n`` items, each of at least ``min_items`` (a chunk must outweigh its hand-over); 1 means
    the caller does it alone."""
    if workers <= 0:
        return 1
    return max(1, min(n // min_items, _M20 >> 1))


@_jit
def acquire(ctl):
    """Win the pool for one job (False: another thread holds it; do the job alone)."""
    return _swap(ctl, BUSY, 1) == 0


@_jit
def open_job(ctl, chunks, threads):
    """Publish the job just written to the table: thread t's share is the t-th of ``threads`` equal parts."""
    threads = min(threads, MAX_THREADS)
    seq = (load(ctl, SEQ) + 1) & _SEQ_MASK
    store(ctl, SEQ, seq)
    store(ctl, DONE, 0)
    store(ctl, SHARES, threads)
    for t in range(threads):
        store(ctl, 8 * t, (seq << 40) | ((chunks * (t + 1) // threads) << 20) | (chunks * t // threads))


@_jit
def _take_front(ctl, slot):
    v = load(ctl, slot)
    while (v & _M20) < ((v >> 20) & _M20):
        w = _cas(ctl, slot, v, v + 1)
        if w == v:
            return v & _M20
        v = w
    return -1


@_jit
def _take_back(ctl, slot):
    v = load(ctl, slot)
    while (v & _M20) < ((v >> 20) & _M20):
        w = _cas(ctl, slot, v, v - (1 << 20))
        if w == v:
            return ((v >> 20) & _M20) - 1
        v = w
    return -1


@_jit
def take(ctl, t):
    """Thread t's next chunk: the front of its own share, else the back of another's; -1 when none is left."""
    c = _take_front(ctl, 8 * t)
    if c >= 0:
        return c
    shares = load(ctl, SHARES)
    for k in range(1, shares + 1):
        c = _take_back(ctl, 8 * ((t + k) % shares))
        if c >= 0:
            return c
    return -1


@_jit
def done(ctl, chunks):
    if chunks:
        fetch_add(ctl, DONE, chunks)


@_jit
def close_job(ctl, chunks):
    """The caller, once no chunk is left: wait for the workers' last chunks (yielding, in case one waits for this
    core), then free the pool."""
    while load(ctl, DONE) < chunks:
        sched_yield()
    store(ctl, BUSY, 0)


@_jit
def joinable(ctl, t, seen):
    """Worker t's poll: the number of an open job, not ``seen``, with chunks left in its share; else -1."""
    v = load(ctl, 8 * t)
    seq = v >> 40
    return seq if seq != seen and (v & _M20) < ((v >> 20) & _M20) else -1


@_jit
def _stop(ctl):
    store(ctl, STOP, 1)


class Pool:
    """The worker threads, worker t running ``serve(ctl, job, t)`` until the stop word, and their control words.

    They start on first use: numba's thread count minus the caller's (:func:`adrc_mj.mount.engine.set_threads` resizes
    them). They stop at exit, and a forked child starts with none, as it holds none of its parent's threads.
    """

    def __init__(self, serve):
        self._serve = serve
        self._forget()
        os.register_at_fork(after_in_child=self._forget)
        atexit.register(self.resize, 0)

    def _forget(self) -> None:
        self._lock = threading.Lock()  # a fork's child may find its parent's held
        self.ctl, self.job = np.zeros(_CTL, dtype=np.int64), np.zeros(JOB, dtype=np.int64)
        self.threads: list[threading.Thread] = []
        self.workers: int | None = None

    def size(self) -> int:
        """The number of workers, started on the first call."""
        if self.workers is None:
            self.resize(numba.config.NUMBA_NUM_THREADS - 1)
        return self.workers

    def resize(self, workers: int) -> None:
        """Stop the workers and start ``workers`` new ones. A job in flight finishes: its caller takes what is
        left."""
        with self._lock:
            if self.threads:
                _stop(self.ctl)
                for t in self.threads:
                    t.join()
                self.ctl[STOP] = 0
            self.threads = [threading.Thread(target=self._serve, args=(self.ctl, self.job, t), daemon=True,
                                             name=f"adrc_mj-pool-{t}")
                            for t in range(1, min(max(0, int(workers)), MAX_THREADS - 1) + 1)]
            for t in self.threads:
                t.start()
            self.workers = len(self.threads)
