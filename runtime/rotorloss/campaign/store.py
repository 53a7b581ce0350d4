"""The campaign database: one SQLite row per flight, committed as it finishes.

WAL journal with ``synchronous = NORMAL``: a committed flight survives the
process being killed (kill -9); only an operating-system crash can lose the
last commits.  The plan is stored with the flights, so ``--resume`` flies
exactly the flights that are missing, and ``replay`` needs nothing else.
"""
from __future__ import annotations

import json
import os
import sqlite3
import time
from pathlib import Path
from urllib.parse import quote

DB_NAME = "campaign.sqlite"
SCHEMA_VERSION = 1

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS flights (
    flight   INTEGER PRIMARY KEY,
    spec     TEXT NOT NULL,
    status   TEXT NOT NULL,          -- ok | lost_control | crashed | error
    success  INTEGER,                -- 1/0; NULL for error
    result   TEXT,                   -- JSON: metrics and reported values; NULL for error
    error    TEXT,                   -- the error message of an error flight
    elapsed  REAL,                   -- wall time of the flight (s), not part of the results
    finished REAL NOT NULL           -- unix time
);
"""


class StoreError(ValueError):
    """A campaign database that cannot be used (one line)."""


def _check_existing(path, validate=None):
    """An existing file must be a sound campaign database holding a plan
    (``validate(plan)`` accepts it, when given); it is read, not changed.

    A read-only connection to a database in WAL mode makes SQLite create its
    ``-wal`` and ``-shm`` files beside it. When neither is there (the file is
    whole: no writer has it open and nothing waits to be checkpointed) the
    look opens it as immutable, which creates neither, so a refused file is
    left exactly as it was found. When they are there they are read as they
    are (a campaign killed with ``kill -9`` keeps flights in its ``-wal``);
    a ``-wal`` with data beside no ``-shm`` is read from a copy (:class:`_Look`);
    nothing is ever deleted, so no other process's files can go missing."""
    look = None
    try:
        look = _Look(path)
        db = look.db
        try:
            tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
            row = (db.execute("SELECT value FROM meta WHERE key = 'plan'").fetchone()
                   if {"meta", "flights"} <= tables else None)
            if row is None:
                raise StoreError(f"{path} is not a campaign database (it holds no campaign plan)")
            check = db.execute("PRAGMA quick_check").fetchone()[0]
            if check != "ok":
                raise StoreError(f"{path} is damaged (SQLite's check: {' '.join(str(check).split())[:200]})")
            for flight, spec, result in db.execute("SELECT flight, spec, result FROM flights"):
                try:   # every stored row readable (SQLite checks the structure, not the text)
                    json.loads(spec)
                    if result is not None:
                        json.loads(result)
                except (TypeError, ValueError):
                    raise StoreError(f"{path} is damaged (flight {flight}'s row cannot be read)") from None
        finally:
            look.close()
    except sqlite3.Error as e:
        if look is not None:
            look.close()
        raise StoreError(f"{path} is not a campaign database ({e})") from None
    except OSError as e:   # (the copy of a -wal without its -shm)
        raise StoreError(f"{path} cannot be read: its -wal holds flights beside no -shm, and copying "
                         f"the two to read them failed ({e})") from None
    if validate is not None:
        try:
            validate(json.loads(row[0]))
        except Exception as e:  # any way the stored plan is not one this build can read
            raise StoreError(f"{path} holds no usable campaign plan ({type(e).__name__}: {e})") from None


def _readonly_uri(path):
    """The URI of a read-only connection to ``path`` (the file a link names:
    SQLite keeps the sidecars beside it): immutable when the file is whole,
    no ``-shm`` and no ``-journal`` beside it and no ``-wal`` or an empty one,
    so that SQLite creates none."""
    real = Path(path).resolve()
    wal = Path(f"{real}-wal")
    whole = (not any(os.path.lexists(f"{real}{s}") for s in ("-shm", "-journal"))
             and (not os.path.lexists(wal) or (wal.is_file() and wal.stat().st_size == 0)))
    return f"file:{quote(str(real))}?mode=ro" + ("&immutable=1" if whole else "")


def _wal_without_index(real):
    """A ``-wal`` that holds data beside no ``-shm`` (its files copied without
    the index, or the index removed): a reader would have to create the
    ``-shm`` beside the database."""
    wal = Path(f"{real}-wal")
    return (wal.is_file() and wal.stat().st_size > 0
            and not any(os.path.lexists(f"{real}{s}") for s in ("-shm", "-journal")))


def _files_state(real):
    """What a copy must see unchanged: the database's and its -wal's identity,
    size and modification time, and whether a -shm or -journal is beside them."""
    def state(p):
        try:
            st = os.stat(p)
        except FileNotFoundError:
            return None
        return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)
    return (state(real), state(f"{real}-wal"),
            tuple(os.path.lexists(f"{real}{s}") for s in ("-shm", "-journal")))


class _Look:
    """A read-only connection to a campaign database that leaves no file
    beside it: the database itself (:func:`_readonly_uri`), or, when its
    ``-wal`` holds data but it has no ``-shm``, a copy of the two in a
    temporary directory (where SQLite makes its index), removed on close.

    A writer that opens the database while it is copied (SQLite opens the
    ``-wal`` before it makes the ``-shm``), or closes it (the ``-shm`` goes
    before the ``-wal``), could tear the copy: the copy is kept only when
    both files are unchanged across it and no ``-shm`` or ``-journal``
    appeared; else it is taken again, and after COPY_TRIES the database is
    read in place, as a look at a live campaign is."""

    COPY_TRIES = 5

    def __init__(self, path):
        import shutil
        import tempfile
        import time
        real = Path(path).resolve()
        self._tmp = None
        for attempt in range(self.COPY_TRIES):
            if not _wal_without_index(real):
                break
            before = _files_state(real)
            tmp = tempfile.TemporaryDirectory(prefix="rotorloss-look-")
            copy = Path(tmp.name) / real.name
            try:
                shutil.copyfile(real, copy)
                shutil.copyfile(f"{real}-wal", f"{copy}-wal")
            except FileNotFoundError:   # a writer closed it meanwhile: decide again
                tmp.cleanup()
                continue
            except BaseException:
                tmp.cleanup()
                raise
            if _files_state(real) == before:
                self._tmp, real = tmp, copy
                break
            tmp.cleanup()
            time.sleep(0.02 * (attempt + 1))
        try:
            self.db = sqlite3.connect(_readonly_uri(real), uri=True, timeout=30)
        except BaseException:
            self.close()
            raise

    def close(self):
        db = getattr(self, "db", None)
        if db is not None:
            db.close()
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None


class Store:
    """Open ``DIR/campaign.sqlite``: an existing campaign's (checked first, and
    left unchanged when it is not one), or a new one (``create``).

    ``validate(plan_json)`` (e.g. ``Plan.from_json``) must accept an existing
    campaign's plan before anything is written to its file.  ``readonly``
    opens an existing campaign to be read and never written (a replay, or
    the comparison a ``--resume`` makes before it may write).
    With ``lock`` the campaign is locked for this process (an exclusive
    ``flock`` on the database file, released on close): a second process
    that would fly the same campaign is refused instead of colliding with
    this one's flights."""

    def __init__(self, directory, create=False, lock=False, validate=None, readonly=False):
        self.path = Path(directory) / DB_NAME
        self._lock = None
        if not create:
            if not self.path.is_file():
                raise StoreError(f"{Path(directory)} holds no campaign ({DB_NAME} not found)")
            _check_existing(self.path, validate)
        if readonly:   # a look that writes nothing: no journal mode, no schema, no sidecars of its own
            try:
                self._look = _Look(self.path)
            except (sqlite3.Error, OSError) as e:
                raise StoreError(f"cannot open {self.path} ({e})") from None
            self.db = self._look.db
            return
        if lock:  # before SQLite opens the file: closing our descriptor later drops no lock of its
            self._take_lock()
        try:
            self.db = sqlite3.connect(self.path, timeout=30)
        except sqlite3.Error as e:
            self._release()
            raise StoreError(f"cannot open {self.path} ({e})") from None
        try:
            self.db.execute("PRAGMA journal_mode=WAL")
            self.db.execute("PRAGMA synchronous=NORMAL")
            self.db.executescript(_SCHEMA)
            self.db.commit()
        except sqlite3.Error as e:   # e.g. a read-only file or directory
            self.close()
            raise StoreError(f"cannot write to {self.path} ({e})") from None
        except BaseException:
            self.close()
            raise

    def _take_lock(self):
        import fcntl
        fh = open(self.path, "ab")  # (creates the file of a new campaign)
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            raise StoreError(f"{self.path.parent} is being flown by another process: wait for it to "
                             "finish (then --resume if it stopped early), or choose another --out") from None
        self._lock = fh

    def _release(self):
        if self._lock is not None:
            self._lock.close()  # releases the flock
            self._lock = None

    def close(self):
        self.db.close()  # SQLite's own locks first, then ours
        look = getattr(self, "_look", None)
        if look is not None:
            look.close()   # (a copy's temporary directory)
        self._release()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- the plan --------------------------------------------------------------------
    def plan_json(self):
        row = self.db.execute("SELECT value FROM meta WHERE key = 'plan'").fetchone()
        return None if row is None else json.loads(row[0])

    def save_plan(self, plan_json):
        with self.db:
            self.db.execute("INSERT INTO meta VALUES ('plan', ?)", (json.dumps(plan_json),))
            self.db.execute("INSERT OR REPLACE INTO meta VALUES ('schema', ?)", (str(SCHEMA_VERSION),))

    # -- flights -------------------------------------------------------------------
    def done(self):
        """Flight numbers already stored."""
        return {r[0] for r in self.db.execute("SELECT flight FROM flights")}

    def record(self, spec, row=None, error=None, elapsed=None):
        """Store one finished flight (``row`` from ``fly``, or ``error``) and commit."""
        if row is not None:
            result = {k: v for k, v in row.items() if k not in ("status", "success", "elapsed_s")}
            values = (spec["flight"], json.dumps(spec), row["status"], int(bool(row["success"])),
                      json.dumps(result, allow_nan=False), None, row.get("elapsed_s", elapsed))
        else:
            values = (spec["flight"], json.dumps(spec), "error", None, None, str(error), elapsed)
        with self.db:
            self.db.execute("INSERT INTO flights VALUES (?, ?, ?, ?, ?, ?, ?, ?)", (*values, time.time()))

    def flights(self):
        """All stored flights in flight order, as dicts."""
        out = []
        for flight, spec, status, ok, result, error, elapsed, _ in self.db.execute(
                "SELECT * FROM flights ORDER BY flight"):
            out.append({"flight": flight, "spec": json.loads(spec), "status": status,
                        "success": None if ok is None else bool(ok),
                        "result": json.loads(result) if result else {}, "error": error, "elapsed": elapsed})
        return out

    def flight(self, k):
        row = self.db.execute("SELECT spec, status, success, result, error FROM flights WHERE flight = ?",
                              (k,)).fetchone()
        if row is None:
            return None
        spec, status, ok, result, error = row
        return {"flight": k, "spec": json.loads(spec), "status": status,
                "success": None if ok is None else bool(ok),
                "result": json.loads(result) if result else {}, "error": error}
