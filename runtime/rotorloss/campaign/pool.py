"""Fly many flights: a local process pool, or a dask.distributed cluster.

Both yield ``(spec, row, error, elapsed)`` as flights finish, in any order
(``row`` is :func:`flight.fly`'s dict, or ``error`` a one-line message).
A flight that raises, runs past ``time_limit`` or kills its worker process
comes back as an error; the other flights go on.

The local pool is a few ``multiprocessing`` worker processes fed over a pipe
(not ``concurrent.futures``: its pool can neither stop a hung flight nor say
which flight broke a dead worker).  Flights go to a worker up to ``lanes``
at a time (default: the world's RL_LANES, 4, with a vector build of the
flight library, else 1; only flights ``flight.fly_batch`` flies in the
world's lanes), which it flies side by side (each flight's numbers are its
own, bit for bit).  A
hung or dead worker is ended (it is ours) and replaced; the flights of a
batch it was flying are flown again one by one, so that the flight that
hangs or kills its worker is the one recorded, and the others are flown.
The Dask path sends its flights in the same batches, one task each.  Each worker starts with one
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
from contextlib import contextmanager, suppress
from multiprocessing.connection import wait

from .flight import fly

FLY = "rotorloss.campaign.flight:fly"
FLY_BATCH = "rotorloss.campaign.flight:fly_batch"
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


def _fly_specs(specs, fly, batch):
    """One ``(kind, flight, payload)`` per spec (payload the row, or the
    error's one-line message): ``batch(specs)`` for several specs, else
    ``fly(spec)`` each.  A batch function's results must name the specs'
    flights in their order; results that do not are every flight's error,
    and a batch function that raises has its flights flown one by one."""
    if batch is not None and len(specs) > 1:
        try:
            outs = batch(specs)
        except Exception:   # the batch function's own failure: its flights, one by one
            return _fly_specs(specs, fly, None)
        flights = [s["flight"] for s in specs]
        named = [o[0] for o in outs]
        if named != flights:
            return [("error", f, f"the batch's results name the flights {named}, not {flights}")
                    for f in flights]
        outs = [(kind, payload) for _, kind, payload in outs]
    else:
        outs = []
        for spec in specs:
            try:
                outs.append(("ok", fly(spec)))
            except Exception as e:  # the flight's error, recorded; the worker lives on
                outs.append(("error", e))
    return [(kind, spec["flight"], payload if kind == "ok" else _message(payload))
            for spec, (kind, payload) in zip(specs, outs)]


def _worker(conn, fn_name, batch_name=None):
    """Worker process: receive lists of specs, send back their
    :func:`_fly_specs`, until None (or until the campaign's process is gone:
    the pipe breaks, the worker ends quietly)."""
    fly = _resolve(fn_name)
    batch = _resolve(batch_name) if batch_name else None
    try:
        conn.send(("ready", None))
        while True:
            specs = conn.recv()
            if specs is None:
                return
            results = _fly_specs(specs, fly, batch)
            try:
                conn.send(("done", results))
            except (EOFError, OSError):
                raise
            except Exception:  # a result that cannot be sent (pickled): that flight's error
                conn.send(("done", [_sendable(r) for r in results]))
    except (EOFError, OSError):  # BrokenPipeError, ConnectionResetError: the parent is gone
        return


def _sendable(result):
    import pickle
    try:
        pickle.dumps(result)
        return result
    except Exception as e:
        return ("error", result[1], _message(e))


def _message(e):
    text = " ".join(str(e).split()) or "(no message)"
    return f"{type(e).__name__}: {text}"


class _Slot:
    def __init__(self, ctx, fn_name, batch_name=None):
        parent, child = ctx.Pipe()
        self.conn = parent
        self.proc = ctx.Process(target=_worker, args=(child, fn_name, batch_name), daemon=True)
        with _worker_environment():
            self.proc.start()
        child.close()
        self.ready = False
        self.batch = None   # the specs the worker is flying
        self.started = None

    def send(self, batch):
        """Hand the worker ``batch``; a worker that died meanwhile is found by
        the next wait (its pipe's end), with the batch as its own."""
        self.batch, self.started = batch, time.monotonic()
        with suppress(OSError):
            self.conn.send(batch)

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


def run_local(specs, workers=None, time_limit=300.0, fn=FLY, batch_fn=None, lanes=None):
    """Fly ``specs`` on ``workers`` local processes (default: all cores).

    ``fn``: "module:function" each worker calls per spec (default
    ``flight.fly``); ``batch_fn``: the one it calls with several specs, which
    returns one ``(flight, kind, payload)`` per spec in their order (default
    ``flight.fly_batch`` for the default ``fn``, batching only the flights it
    flies in the world's lanes; else none), up to ``lanes`` specs at a time
    (default :func:`default_lanes`), fewer at the end so that every worker
    has flights.  ``time_limit`` is a flight's, and a
    batch's as a whole: a batch that passes it, or kills its worker, is
    flown again one flight at a time (the flight that does so alone is the
    one recorded)."""
    specs = list(specs)
    if not specs:
        return
    batch_fn, lanes, batchable = _batching(fn, batch_fn, lanes)
    ctx = mp.get_context("spawn")
    workers = max(1, min(workers or mp.cpu_count(), len(specs)))
    pending = list(reversed(specs))
    alone = []   # the flights of a batch that hung or died, flown again one by one
    slots = [_Slot(ctx, fn, batch_fn) for _ in range(workers)]
    deaths = 0

    def feed(s):
        batch = _next_batch(pending, alone, lanes, workers, batchable)
        if batch:
            s.send(batch)

    try:
        while pending or alone or any(s.batch is not None for s in slots):
            for s in slots:
                if s.ready and s.batch is None:
                    feed(s)
            busy = [s.started + time_limit for s in slots if s.batch is not None]
            timeout = max(0.0, min(busy) - time.monotonic()) if busy else None
            ready = wait([s.conn for s in slots], timeout=timeout)
            for i, s in enumerate(slots):
                if s.conn in ready:
                    try:
                        kind, payload = s.conn.recv()
                    except (EOFError, OSError):
                        s.proc.join(5)
                        code = s.proc.exitcode
                        how = f"signal {-code}" if code is not None and code < 0 else f"exit code {code}"
                        batch, elapsed = s.batch, time.monotonic() - (s.started or 0.0)
                        s.stop(kill=True)
                        if batch is None:
                            deaths += 1
                            if deaths > 3 * workers:
                                raise RuntimeError(f"campaign worker processes die on start ({how})")
                        slots[i] = _Slot(ctx, fn, batch_fn)
                        if batch is not None:
                            yield from _broken(batch, alone, f"worker process died ({how})", elapsed)
                        continue
                    if kind == "ready":
                        s.ready = True
                        continue
                    batch, elapsed = s.batch, time.monotonic() - s.started
                    s.batch = None
                    feed(s)  # the next flights first: the worker flies while the results are stored
                    yield from _batch_results(batch, [(k, r) for k, _, r in payload],
                                              [f for _, f, _ in payload], elapsed)
                elif (s.batch is not None and time.monotonic() - s.started > time_limit
                      and not s.conn.poll()):   # (a result that came meanwhile is read, not killed)
                    batch, elapsed = s.batch, time.monotonic() - s.started
                    s.stop(kill=True)
                    slots[i] = _Slot(ctx, fn, batch_fn)
                    yield from _broken(batch, alone, f"timed out after {time_limit:g} s (worker stopped)", elapsed)
    finally:
        for s in slots:
            s.stop(kill=s.batch is not None)


def _next_batch(pending, alone, lanes, share, batchable):
    """The next flights to send: a broken batch's flights one at a time first
    (``alone``), else up to ``lanes`` of ``pending``, fewer at the end so that
    each of ``share`` workers (or worker threads) has flights."""
    if alone:
        return [alone.pop()]
    return _take(pending, min(lanes, -(-len(pending) // share)), batchable)


def _broken(batch, alone, error, elapsed):
    """A batch that hung or killed its worker: several flights go to ``alone``
    to be flown again one at a time (the one that does so alone is the one
    recorded); a single flight's ``(spec, None, error, elapsed)``."""
    if len(batch) > 1:
        alone.extend(reversed(batch))
        return []
    return [(batch[0], None, error, elapsed)]


def _batch_results(batch, results, flights, elapsed):
    """``(spec, row, error, elapsed)`` of each flight of a returned batch: its
    own result, matched by flight number (results that do not match their
    batch's flights are each flight's error, never another flight's row)."""
    share = elapsed / len(batch)
    if len(results) != len(batch) or [s["flight"] for s in batch] != list(flights):
        for spec in batch:
            yield spec, None, f"the worker returned {len(results)} results for {len(batch)} flights", share
        return
    for spec, (kind, result) in zip(batch, results):
        yield (spec, result, None, share) if kind == "ok" else (spec, None, result, share)


def default_lanes():
    """Flights a worker flies side by side: the world's RL_LANES where the
    flight library is a vector build (native.vector_build_supported), else 1."""
    from ..native import find_compiler, vector_build_supported
    compiler = find_compiler()
    return _world_lanes() if compiler and vector_build_supported(compiler) else 1


def cluster_lanes(client):
    """Flights a Dask cluster's workers fly side by side: the fewest that any
    of them does (each one's :func:`default_lanes`: its own CPU and
    compiler), so that no worker is sent a batch it would fly one flight
    after the other against one flight's time limit; this process's own
    when no worker answers within 30 s.  (A campaign asks again as workers
    join: :class:`_ClusterView`.)"""
    return _ClusterView(client, lanes_fixed=False).first_lanes()


def _lanes_answered(answers):
    """{worker: lanes} of the answers that are a whole number of lanes."""
    return {w: v for w, v in answers.items() if isinstance(v, int) and not isinstance(v, bool) and v >= 1}


class _ClusterView:
    """A Dask cluster as a campaign sees it, looked at again at most once
    every ``every`` seconds: its worker threads (how many tasks are kept in
    flight) and, unless ``lanes_fixed``, the fewest lanes of its workers
    (the batches' size), each worker asked once, when it is first seen.
    Workers join and leave during a campaign; a batch sent to a worker
    before its answer is flown there in its own lanes, with the same bits.

    A task cancelled past its time limit keeps running in its worker's
    thread (Dask cannot stop a thread), and a task the scheduler sends
    there waits behind it, its own time limit running: so a worker holding
    such a task (:meth:`held`) is sent nothing, and counts no thread, until
    the look finds the task gone from its worker.  When every worker is
    held, for another time limit after the last hold, the held workers are
    restarted (:meth:`restart_held`), as the local pool ends a hung worker."""

    def __init__(self, client, lanes_fixed, every=1.0):
        self.client, self.lanes_fixed, self.every = client, lanes_fixed, every
        self.asked = {}     # worker -> its lanes (None: no usable answer, or not asked)
        self.threads = {}   # worker -> its threads, at the last look
        self.stuck = {}     # key of a task cancelled past its time limit -> its worker
        self.on_workers = set()  # keys the workers had at the last look (waiting ones not)
        self.held_at = None  # when the last one was held (or its workers restarted)
        self.looked = None

    def first_lanes(self):
        """The batches' first size: once a worker has joined (waiting up to
        30 s), the fewest lanes of those there; this process's own
        :func:`default_lanes` when none answers."""
        try:
            self.client.wait_for_workers(1, timeout=30)
        except Exception:  # no worker yet
            pass
        self.look(None)
        return self.lanes(None) or default_lanes()

    def look(self, now):
        """Look at the cluster again (``now`` None: whenever ``every`` has passed or not)."""
        if now is not None and self.looked is not None and now - self.looked < self.every:
            return
        self.looked = time.monotonic() if now is None else now
        try:
            self.threads = dict(self.client.nthreads())
            self.on_workers = {k for keys in self.client.processing().values() for k in keys}
        except Exception:  # the scheduler busy or gone: the last look stands
            return
        self._release()
        new = [w for w in self.threads if w not in self.asked]
        if not new:
            return
        answers = {}
        if not self.lanes_fixed:
            try:
                answers = _lanes_answered(self.client.run(default_lanes, workers=new))
            except Exception:  # a worker lost while answering: all asked again next time
                return
        for w in new:
            self.asked[w] = answers.get(w)

    def held(self, key):
        """The task ``key``, past its time limit, is about to be cancelled:
        its worker (the one the scheduler says is processing it) is held
        until the task has left it."""
        try:
            processing = self.client.processing()
        except Exception:  # the scheduler busy or gone: nothing known to hold
            return
        for w, keys in processing.items():
            if key in keys:
                self.stuck[key] = w
                self.held_at = time.monotonic()

    def restart_held(self, now, time_limit):
        """Restart the held workers once every worker has been held for
        ``time_limit`` after the last hold (their cancelled tasks may never
        end; Dask's nanny starts each again, and the look sees it join)."""
        if not self.stuck or self.free() or now - self.held_at < time_limit:
            return
        self.held_at = now
        try:
            self.client.restart_workers(sorted(set(self.stuck.values())), timeout=60, raise_for_error=False)
        except Exception:  # no nanny, or the scheduler gone: held as they are
            pass

    def _release(self):
        """Drop the held tasks that have left their workers (or whose worker left)."""
        for key, w in list(self.stuck.items()):
            if w not in self.threads:
                del self.stuck[key]
        if not self.stuck:
            return
        try:
            running = self.client.run(_executing, workers=sorted(set(self.stuck.values())))
        except Exception:  # a worker lost while answering: held until the next look
            return
        for key, w in list(self.stuck.items()):
            if w in running and key not in running[w]:
                del self.stuck[key]

    def free(self):
        """The workers that hold no cancelled task, or None when none is held."""
        if not self.stuck:
            return None
        held = set(self.stuck.values())
        return [w for w in self.threads if w not in held]

    def window(self):
        """Tasks in flight at a time: one per thread of the workers that hold
        no cancelled task (none while no worker is there)."""
        free = self.free()
        threads = [n for w, n in self.threads.items() if free is None or w in free]
        return sum(t for t in threads if isinstance(t, int) and t > 0)

    def lanes(self, current):
        """The batches' size: the fewest lanes of the workers there now
        (``current`` when none there was asked, as when the lanes are fixed)."""
        known = [self.asked[w] for w in self.threads if self.asked.get(w)]
        return min(known) if known else current


def _executing(dask_worker):
    """The keys of the tasks a Dask worker's threads are running, cancelled
    ones included (run on the worker by :meth:`_ClusterView._release`)."""
    return [str(ts.key) for ts in dask_worker.state.executing]


def _batching(fn, batch_fn, lanes, lanes_default=None):
    """(batch function, lanes, which specs it batches) of a pool:
    flight.fly_batch for flight.fly, batching the flights it flies in the
    world's lanes (flight.lanes_flown); one flight at a time without a batch
    function.  ``lanes`` None: ``lanes_default()`` (default
    :func:`default_lanes`)."""
    if batch_fn is None and fn == FLY:
        batch_fn = FLY_BATCH
    if not batch_fn:
        return None, 1, None
    from .flight import lanes_flown
    batchable = lanes_flown if batch_fn == FLY_BATCH else (lambda spec: True)
    if lanes is None:
        lanes = (lanes_default or default_lanes)()
    return batch_fn, max(1, int(lanes)), batchable


def _take(pending, size, batchable):
    """The next batch from the end of ``pending``: up to ``size`` specs that
    ``batchable`` takes, or one that it does not (None when none is left)."""
    if not pending:
        return None
    batch = [pending.pop()]
    if size > 1 and batchable(batch[0]):
        while pending and len(batch) < size and batchable(pending[-1]):
            batch.append(pending.pop())
    return batch


def _world_lanes():
    """RL_LANES of the world's C (csrc/world_plant.h), read from the header
    (no library build in the campaign's own process)."""
    from ..cstruct import defines
    from ..native import CSRC_DIR
    return int(defines((CSRC_DIR / "world_plant.h").read_text())["RL_LANES"])


_DIGEST = []


def code_digest():
    """SHA-256 of the code that flies a flight here: the package's sources,
    presets and templates, and the generated laws (computed once per
    process).  A Dask worker's must be the campaign's own (:func:`run_dask`)."""
    if not _DIGEST:
        import hashlib
        from ..native import PACKAGE_DIR, generated_dir
        h = hashlib.sha256()
        for root in (PACKAGE_DIR, generated_dir()):
            for f in sorted(root.rglob("*")):
                if f.is_file() and "__pycache__" not in f.parts and f.suffix != ".pyc":
                    h.update(f.relative_to(root).as_posix().encode() + b"\0")
                    h.update(f.read_bytes() + b"\0")
        _DIGEST.append(h.hexdigest())
    return _DIGEST[0]


def _fly_remote(specs, fn_name=FLY, batch_name=FLY_BATCH):
    """The Dask task: (the worker's :func:`code_digest`, its address,
    :func:`_fly_specs` of its flights; a flight's own error comes back as a
    value, not as a task failure)."""
    try:
        from dask.distributed import get_worker
        where = get_worker().address
    except Exception:  # (not on a worker: called directly)
        where = None
    return code_digest(), where, _fly_specs(specs, _resolve(fn_name), _resolve(batch_name) if batch_name else None)


def run_dask(specs, address, time_limit=300.0, fn=FLY, batch_fn=None, lanes=None, connect_timeout=30.0):
    """Fly ``specs`` on the dask.distributed scheduler at ``address``.

    Flights go up to ``lanes`` to a task (``fn``, ``batch_fn`` and ``lanes``
    as :func:`run_local`'s; ``lanes`` None: :func:`cluster_lanes`, by the
    workers' builds, asked again of every worker that joins), flown side by
    side as the local pool's.  At most one task per worker thread is in
    flight at a time, the threads counted again once a second (workers that
    join share the work from then on), so a task's time limit
    (a flight's, and a task's as a whole) counts from its submission.  A task that
    kills its worker is retried by Dask on another worker; once Dask gives up
    on it (``KilledWorker``), or once its time limit passes (Dask cannot stop
    the running thread; it is cancelled), a task of several flights is
    submitted again one flight per task, and a single flight's is reported
    as its error.  A task's time limit runs while a worker has it, not while
    it waits for one; a cluster where no worker joins within
    ``connect_timeout`` is refused.  A scheduler that is lost (and not back within
    ``connect_timeout`` seconds, the client's own reconnection) is a
    :class:`~rotorloss.campaign.plan.CampaignError`; no flight is recorded
    for it.
    """
    from dask.distributed import Client
    specs = list(specs)
    if not specs:
        return
    with _client_log_quiet(), Client(address, timeout=connect_timeout) as client:
        try:
            yield from _dask_flights(client, specs, time_limit, fn, batch_fn, lanes, connect_timeout)
        except Exception as e:
            if _connected(client):
                raise
            from .plan import CampaignError
            raise CampaignError(f"lost the Dask scheduler at {address} ({type(e).__name__}); the flights "
                                f"stored so far are kept, and --resume finishes the campaign") from None


def _from_worker(answer, ours):
    """(digest, worker, results) of a task's answer, or the CampaignError of
    a worker that flies other code: another digest, or an answer of another
    shape (a worker of a build before the digest sends its results alone)."""
    ok = isinstance(answer, tuple) and len(answer) == 3 and isinstance(answer[0], str)
    if ok and answer[0] == ours:
        return answer
    from .plan import CampaignError
    where = answer[1] if ok else "an unknown address"
    theirs = f"code digest {answer[0][:12]}" if ok else "no code digest: an older rotorloss"
    raise CampaignError(f"the Dask worker at {where} flies other code than this campaign ({theirs}; "
                        f"this campaign's {ours[:12]}): start the workers from the same rotorloss, "
                        f"e.g. with the same PYTHONPATH")


def _connected(client):
    """Whether a Dask client still has its scheduler."""
    return getattr(client, "status", None) == "running"


@contextmanager
def _client_log_quiet():
    """dask.distributed's own logs (the client's, its connections') off in
    this process while a campaign flies: a lost scheduler is the campaign's
    one-line error, not their tracebacks (the workers log as they do)."""
    import logging
    names = ["distributed", *(n for n in logging.root.manager.loggerDict if n.startswith("distributed."))]
    logs = [logging.getLogger(n) for n in names]
    levels = [log.level for log in logs]
    for log in logs:
        log.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for log, level in zip(logs, levels):
            log.setLevel(level)


def _dask_flights(client, specs, time_limit, fn, batch_fn, lanes, wait_s=30.0):
    """:func:`run_dask`'s flights on ``client`` (refused when no worker joins within ``wait_s``)."""
    from dask.distributed import wait as dwait
    ours = code_digest()
    try:
        client.wait_for_workers(1, timeout=wait_s)
    except Exception:
        from .plan import CampaignError
        raise CampaignError(f"no Dask worker joined the scheduler at {client.scheduler.address} within "
                            f"{wait_s:g} s: start one (dask worker ADDRESS) and run the campaign again") from None
    pending = list(reversed(specs))
    alone = []
    # the batches' size by the workers' own builds, not this client's
    view = _ClusterView(client, lanes_fixed=lanes is not None)
    batch_fn, lanes, batchable = _batching(fn, batch_fn, lanes, view.first_lanes)
    view.lanes_fixed = view.lanes_fixed or batch_fn is None   # (one flight a task: no lanes)
    running = {}
    restricted = {}   # future -> the free workers it was sent to (while a worker was held)
    empty_since = None
    while pending or alone or running:
        # workers that joined since the last look share the work, in their own lanes
        view.look(time.monotonic())
        window, lanes = view.window(), view.lanes(lanes)
        if view.threads:
            empty_since = None
        elif empty_since is None:
            empty_since = view.looked
        elif view.looked - empty_since > wait_s:
            # (every worker gone, and none back: a scheduler restarted under it, say)
            from .plan import CampaignError
            raise CampaignError(f"the Dask scheduler at {client.scheduler.address} has had no worker for "
                                f"{wait_s:g} s; the flights stored so far are kept, and --resume "
                                f"finishes the campaign")
        for fut, (batch, t0) in list(running.items()):
            if fut.key in view.on_workers or fut.done():
                continue
            if fut in restricted and not set(restricted[fut]) & set(view.threads):
                # the free workers it was sent to all left: sent again (never moved
                # onto a held worker, where it would wait behind the cancelled task)
                del running[fut], restricted[fut]
                fut.cancel()
                (alone if len(batch) == 1 else pending).extend(reversed(batch))
                continue
            # waiting for a worker (none there, or all held): its time limit has not begun
            running[fut] = (batch, max(t0, view.looked))
        while (pending or alone) and len(running) < window:
            batch = _next_batch(pending, alone, lanes, window, batchable)
            key = f"rotorloss-flights-{batch[0]['flight']}-{len(batch)}-{time.monotonic_ns()}"
            free = view.free()   # not to a worker that still runs a cancelled task
            where = {} if free is None else {"workers": free, "allow_other_workers": False}
            fut = client.submit(_fly_remote, batch, fn, batch_fn, pure=False, key=key, **where)
            running[fut] = (batch, time.monotonic())
            if free is not None:
                restricted[fut] = free
        if not running:   # no worker there, or every one holds a cancelled task: wait
            view.restart_held(time.monotonic(), time_limit)
            time.sleep(view.every)
            continue
        deadline = min(t + time_limit for _, t in running.values())
        try:
            # (back within a look's time, to see the workers that join)
            done, _ = dwait(list(running), return_when="FIRST_COMPLETED",
                            timeout=max(0.05, min(deadline - time.monotonic(), view.every)))
        except TimeoutError:
            done = set()
        now = time.monotonic()
        for fut in list(running):
            batch, t0 = running[fut]
            if fut in done:
                del running[fut]
                restricted.pop(fut, None)
                try:
                    answer = fut.result()
                except Exception as e:  # KilledWorker, lost data, ...
                    if not _connected(client):
                        raise   # (the scheduler lost: no flight's error)
                    yield from _broken(batch, alone, _message(e), now - t0)
                    continue
                digest, where, results = _from_worker(answer, ours)   # (before any of its rows is stored)
                yield from _batch_results(batch, [(k, r) for k, _, r in results],
                                          [f for _, f, _ in results], now - t0)
            elif now - t0 > time_limit:
                del running[fut]
                restricted.pop(fut, None)
                view.held(fut.key)   # (its thread runs on: its worker is sent nothing more)
                fut.cancel()
                yield from _broken(batch, alone, f"timed out after {time_limit:g} s", now - t0)
