"""Fly many flights: a local process pool, or a dask.distributed cluster.

Both yield ``(spec, row, error, elapsed)`` as flights finish, in any order
(``row`` is :func:`flight.fly`'s dict, or ``error`` a one-line message).
A flight that raises, runs past ``time_limit`` or kills its worker process
comes back as an error; the other flights go on.

The local pool is a few ``multiprocessing`` worker processes fed one flight
at a time over a pipe (not ``concurrent.futures``: its pool can neither stop
a hung flight nor say which flight broke a dead worker).  A hung or dead
worker is ended (it is ours) and replaced.  Each worker starts with one
BLAS thread (``OPENBLAS_NUM_THREADS=1`` and its kin, unless already set): the
workers are the parallelism, and a worker's idle BLAS threads spin after each
design's linear algebra on the cores the other workers' flights need.
"""
from __future__ import annotations

import importlib
import multiprocessing as mp
import os
import signal
import threading
import time
from contextlib import contextmanager
from multiprocessing.connection import wait

from .flight import fly

FLY = "rotorloss.campaign.flight:fly"
# thread-pool sizes of the BLAS and OpenMP runtimes a worker starts with (unless set)
WORKER_THREADS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


@contextmanager
def _worker_environment():
    """os.environ with WORKER_THREADS' defaults while a worker process is started
    (a spawned process reads them before it imports numpy); restored after.

    SIGINT is ignored while it starts, and the worker inherits that (Python
    keeps an ignored SIGINT ignored): a terminal's Ctrl-C reaches the whole
    process group, and only the campaign's process is to answer it (one
    line; it stops the workers), not every worker with a traceback."""
    added = [k for k in WORKER_THREADS if k not in os.environ]
    for k in added:
        os.environ[k] = WORKER_THREADS[k]
    main = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        yield
    finally:
        if main:
            signal.signal(signal.SIGINT, old)
        for k in added:
            os.environ.pop(k, None)


def _resolve(name):
    module, _, attr = name.partition(":")
    return getattr(importlib.import_module(module), attr)


def _worker(conn, fn_name):
    """Worker process: receive specs, send back ``fn(spec)``, until None (or
    until the campaign's process is gone: the pipe breaks, the worker ends quietly)."""
    fly = _resolve(fn_name)
    try:
        conn.send(("ready", None, None))
        while True:
            spec = conn.recv()
            if spec is None:
                return
            try:
                result = ("ok", spec["flight"], fly(spec))
            except Exception as e:  # the flight's error, recorded; the worker lives on
                result = ("error", spec["flight"], _message(e))
            try:
                conn.send(result)
            except (EOFError, OSError):
                raise
            except Exception as e:  # a result that cannot be sent (pickled)
                conn.send(("error", spec["flight"], _message(e)))
    except (EOFError, OSError):  # BrokenPipeError, ConnectionResetError: the parent is gone
        return


def _message(e):
    text = " ".join(str(e).split()) or "(no message)"
    return f"{type(e).__name__}: {text}"


class _Slot:
    def __init__(self, ctx, fn_name):
        parent, child = ctx.Pipe()
        self.conn = parent
        self.proc = ctx.Process(target=_worker, args=(child, fn_name), daemon=True)
        with _worker_environment():
            self.proc.start()
        child.close()
        self.ready = False
        self.spec = None
        self.started = None

    def stop(self, kill=False):
        if kill:
            self.proc.kill()
        else:
            try:
                self.conn.send(None)
            except OSError:
                self.proc.kill()
        self.proc.join(5)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()
        self.conn.close()


def run_local(specs, workers=None, time_limit=300.0, fn=FLY):
    """Fly ``specs`` on ``workers`` local processes (default: all cores);
    ``fn``: "module:function" each worker calls per spec (default ``flight.fly``)."""
    specs = list(specs)
    if not specs:
        return
    ctx = mp.get_context("spawn")
    workers = max(1, min(workers or mp.cpu_count(), len(specs)))
    pending = list(reversed(specs))
    slots = [_Slot(ctx, fn) for _ in range(workers)]
    deaths = 0
    try:
        while pending or any(s.spec is not None for s in slots):
            for s in slots:
                if s.ready and s.spec is None and pending:
                    s.spec, s.started = pending.pop(), time.monotonic()
                    s.conn.send(s.spec)
            busy = [s.started + time_limit for s in slots if s.spec is not None]
            timeout = max(0.0, min(busy) - time.monotonic()) if busy else None
            ready = wait([s.conn for s in slots], timeout=timeout)
            for i, s in enumerate(slots):
                if s.conn in ready:
                    try:
                        kind, _, payload = s.conn.recv()
                    except (EOFError, OSError):
                        s.proc.join(5)
                        code = s.proc.exitcode
                        how = f"signal {-code}" if code is not None and code < 0 else f"exit code {code}"
                        spec = s.spec
                        s.stop(kill=True)
                        if spec is None:
                            deaths += 1
                            if deaths > 3 * workers:
                                raise RuntimeError(f"campaign worker processes die on start ({how})")
                        slots[i] = _Slot(ctx, fn)
                        if spec is not None:
                            yield spec, None, f"worker process died ({how})", time.monotonic() - s.started
                        continue
                    if kind == "ready":
                        s.ready = True
                        continue
                    spec, elapsed = s.spec, time.monotonic() - s.started
                    s.spec = None
                    if pending:  # the next flight first: the worker flies while the result is stored
                        s.spec, s.started = pending.pop(), time.monotonic()
                        s.conn.send(s.spec)
                    yield (spec, payload, None, elapsed) if kind == "ok" else (spec, None, payload, elapsed)
                elif s.spec is not None and time.monotonic() - s.started > time_limit:
                    spec, elapsed = s.spec, time.monotonic() - s.started
                    s.stop(kill=True)
                    slots[i] = _Slot(ctx, fn)
                    yield spec, None, f"timed out after {time_limit:g} s (worker stopped)", elapsed
    finally:
        for s in slots:
            s.stop(kill=s.spec is not None)


def _fly_remote(spec):
    """The Dask task: a flight's own error comes back as a value, not as a task failure."""
    try:
        return "ok", fly(spec)
    except Exception as e:
        return "error", _message(e)


def run_dask(specs, address, time_limit=300.0):
    """Fly ``specs`` on the dask.distributed scheduler at ``address``.

    At most one flight per worker thread is in flight at a time, so a flight's
    time limit counts from its submission.  A flight that kills its worker is
    retried by Dask on another worker and reported as an error once Dask gives
    up on it (``KilledWorker``).  A hung flight is reported as an error when its
    time limit passes (Dask cannot stop the running thread; it is cancelled).
    """
    from dask.distributed import Client, wait as dwait
    specs = list(specs)
    if not specs:
        return
    pending = list(reversed(specs))
    with Client(address, timeout=30) as client:
        window = max(1, sum(client.nthreads().values()))
        running = {}
        while pending or running:
            while pending and len(running) < window:
                spec = pending.pop()
                fut = client.submit(_fly_remote, spec, pure=False, key=f"rotorloss-flight-{spec['flight']}-"
                                    f"{time.monotonic_ns()}")
                running[fut] = (spec, time.monotonic())
            deadline = min(t + time_limit for _, t in running.values())
            try:
                done, _ = dwait(list(running), timeout=max(0.05, deadline - time.monotonic()),
                                return_when="FIRST_COMPLETED")
            except TimeoutError:
                done = set()
            now = time.monotonic()
            for fut in list(running):
                spec, t0 = running[fut]
                if fut in done:
                    del running[fut]
                    try:
                        kind, payload = fut.result()
                    except Exception as e:  # KilledWorker, lost data, ...
                        yield spec, None, _message(e), now - t0
                        continue
                    yield (spec, payload, None, now - t0) if kind == "ok" else (spec, None, payload, now - t0)
                elif now - t0 > time_limit:
                    del running[fut]
                    fut.cancel()
                    yield spec, None, f"timed out after {time_limit:g} s", now - t0
