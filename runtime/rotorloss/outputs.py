"""Flight outputs: trajectory.csv, summary.json, paper-style figures.

Everything a command writes goes through :func:`staged_directory`: the files
are written into a temporary directory beside ``--out`` and the directory is
moved into place only when all of them are written, so after any error,
interrupt or crash ``--out`` is either the complete new result or untouched.
Each file is itself written to a temporary name and renamed (``os.replace``).
"""
from __future__ import annotations

import contextlib
import ctypes
import errno
import json
import os
import shutil
import signal
import tempfile
import threading
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .simulator import SimulationResult

# Curves longer than this are drawn as their per-bin min/max envelope (every
# extreme kept), so a long flight does not make a gigabyte SVG.
MAX_PLOT_POINTS = 200_000


# Staged directories not yet committed or removed, {tmp: parents it created};
# _LOCK is held while one is committed or removed, so that an emergency exit
# (cli: a signal the main thread could not act on in time) never cuts a commit.
_ACTIVE = {}
_LOCK = threading.RLock()


class OutputError(ValueError):
    """--out cannot be used (exists as a file, or non-empty without --force)."""


# -- the output directory, staged ------------------------------------------------

def _protected():
    """What no --out may replace: ``(what, path, inside)``.  The current and the
    home directory may hold an --out but not be one or lie inside it; this
    package, the generated laws (``$ROTORLOSS_GENERATED_DIR`` too) and the
    compiled-library cache may neither (``inside``: nothing within them either)."""
    from .native import PACKAGE_DIR, cache_dir
    places = [("the current directory", Path.cwd(), False), ("the home directory", Path.home(), False),
              ("rotorloss itself", PACKAGE_DIR, True),
              ("rotorloss's generated laws", PACKAGE_DIR.parent.parent / "generated", True),
              ("the compiled-library cache", cache_dir(), True)]
    env = os.environ.get("ROTORLOSS_GENERATED_DIR")
    if env:
        places.append(("rotorloss's generated laws", Path(env), True))
    return [(what, Path(os.path.realpath(p)), inside) for what, p, inside in places]


def check_protected(out):
    """Refuse an ``--out`` that is, or holds, one of :func:`_protected`'s places,
    or lies inside one of rotorloss's own."""
    real = Path(os.path.realpath(out))
    for what, place, inside in _protected():
        if real == place or real in place.parents:
            raise OutputError(f"--out {out} holds {what} ({place}): name a directory of its own")
        if inside and place in real.parents:
            raise OutputError(f"--out {out} lies inside {what} ({place}): name a directory of its own")


def check_out(out, force=False):
    """Refuse an unusable ``--out`` before any work is done; returns the path
    the results will land at (a symbolic link is followed)."""
    if not str(out).strip():
        raise OutputError("--out must not be empty")
    out = Path(out)
    if out.is_symlink():
        out = Path(os.path.realpath(out))
    check_protected(out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"--out {out} exists and is not a directory")
    if out.is_dir() and not force and any(out.iterdir()):
        raise OutputError(f"--out {out} exists and is not empty (pass --force to replace it)")
    if out.name in ("", ".", ".."):
        raise OutputError(f"--out {out} cannot be replaced (name a directory of its own)")
    base = out.parent
    while not base.exists() and base.parent != base:
        base = base.parent
    if not base.is_dir() or not os.access(base, os.W_OK | os.X_OK):
        raise OutputError(f"--out {out}: cannot create anything in {base}")
    return out


@contextlib.contextmanager
def staged_directory(out, force=False):
    """Yield a temporary directory beside ``out``; on success move it into
    place (replacing ``out`` whole if ``force``), on any exception (including
    KeyboardInterrupt) remove it and any parent directories it created."""
    out = check_out(out, force)
    with _LOCK:
        created = _make_parents(out.parent)
        try:
            tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
            os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp's 0700 would outlive the move
        except BaseException:
            with _signals_ignored():
                _remove_dirs(created)
            raise
        _ACTIVE[tmp] = created
    try:
        yield tmp
        with _signals_deferred(), _LOCK:
            _commit(tmp, out, force)
            _ACTIVE.pop(tmp, None)
    except BaseException:
        with _signals_ignored(), _LOCK:
            _discard(tmp)
        raise


def _read_umask():
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _read_umask()   # read once, at import: os.umask is process-wide, flights write from threads


def _umask():
    """The process's umask, as it was when rotorloss started."""
    return _UMASK


def _discard(tmp):
    created = _ACTIVE.pop(tmp, [])
    shutil.rmtree(tmp, ignore_errors=True)
    _remove_dirs(created)


def abandon_staged():
    """Remove every staged directory not yet committed (an emergency exit's
    cleanup; waits for a commit in progress to finish)."""
    with _LOCK:
        for tmp in list(_ACTIVE):
            _discard(tmp)


def _make_parents(parent: Path):
    missing = []
    p = parent
    while not p.exists():
        missing.append(p)
        if p.parent == p:
            break
        p = p.parent
    created = []
    try:
        for d in reversed(missing):
            d.mkdir()
            created.append(d)
    except BaseException:
        _remove_dirs(created)
        raise
    return created


def _remove_dirs(created):
    for d in reversed(created):
        with contextlib.suppress(OSError):
            d.rmdir()  # only if still empty


def _commit(tmp: Path, out: Path, force: bool):
    _fsync_dir(tmp)
    if os.path.lexists(out):
        if not out.is_dir():
            raise OutputError(f"--out {out} exists and is not a directory")
        if not force and any(out.iterdir()):
            raise OutputError(f"--out {out} was filled by someone else meanwhile; nothing replaced")
        if _exchange(tmp, out):        # atomic swap: tmp now holds the old contents
            shutil.rmtree(tmp, ignore_errors=True)
        else:                          # no renameat2: two renames, the old kept until the new is in
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
            os.rename(out, old / "d")
            try:
                os.rename(tmp, out)
            except BaseException:
                os.rename(old / "d", out)
                raise
            finally:
                shutil.rmtree(old, ignore_errors=True)
    else:
        os.rename(tmp, out)
    _fsync_dir(out.parent)


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux renameat2 RENAME_EXCHANGE); False if unsupported."""
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _fsync_dir(path: Path):
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _in_main_thread():
    return threading.current_thread() is threading.main_thread()


_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def _signals_ignored():
    """Cleanup must finish: SIGINT/SIGTERM are ignored while it runs."""
    if not _in_main_thread():
        yield
        return
    old = {s: signal.signal(s, signal.SIG_IGN) for s in _SIGNALS}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


@contextlib.contextmanager
def _signals_deferred():
    """The commit must not be cut in half: a SIGINT/SIGTERM arriving during it
    is delivered right after it."""
    if not _in_main_thread():
        yield
        return
    got = []
    old = {s: signal.signal(s, lambda n, f: got.append(n)) for s in _SIGNALS}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        for n in got[:1]:
            signal.raise_signal(n)


# -- files, each written atomically -----------------------------------------------

@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary name beside ``path``; rename it to ``path`` on success."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp's 0600 would outlive the rename
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_csv(result: SimulationResult, path: Path):
    """trajectory.csv: the log, one row per controller sample, each column at
    its documented resolution (:mod:`rotorloss.csvlog`, docs/outputs.md)."""
    from .csvlog import iter_csv
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        for piece in iter_csv(result.table, list(result.columns)):
            fh.write(piece)


def write_json(data, path: Path):
    """``data`` as JSON; a NaN or inf in it is a bug upstream (RuntimeError),
    never written."""
    try:
        text = json.dumps(data, indent=2, allow_nan=False, default=_jsonable) + "\n"
    except ValueError as e:
        raise RuntimeError(f"{Path(path).name} would hold a non-finite number ({e})") from None
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def finite_or_none(data):
    """``data`` with every non-finite float replaced by None (JSON null): for
    quantities that may not exist, such as the crossover of a loop that never
    crosses 0 dB and its phase margin."""
    if isinstance(data, dict):
        return {k: finite_or_none(v) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [finite_or_none(v) for v in data]
    if isinstance(data, (float, np.floating)) and not np.isfinite(data):
        return None
    return data


def _jsonable(v):
    if isinstance(v, np.generic):
        return v.item()
    raise TypeError(f"not JSON serializable: {type(v).__name__}")


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_angular(result: SimulationResult, path: Path):
    """Fig. 6: roll, pitch and the body rates; left the whole flight, right
    the first seconds after the event (:func:`zoom_window`)."""
    plt = _plt()
    fig, ax = plt.subplots(2, 2, figsize=(12, 6), sharex="col", gridspec_kw={"width_ratios": (3, 2)})

    def angles(a, t, y):
        _line(a, t, y("phi"), lw=1.8, label=r"$\phi$")
        _line(a, t, y("theta"), "--", lw=1.0, label=r"$\theta$")
        _line(a, t, y("phi_ref"), "k:", lw=0.8, label="references")
        _line(a, t, y("theta_ref"), "k:", lw=0.8)
        a.set_ylabel("angle (rad)")

    def rates(a, t, y):
        _line(a, t, y("p"), lw=1.8, label="p")
        _line(a, t, y("q"), "--", lw=1.0, label="q")
        _line(a, t, y("r"), lw=1.0, label="r")
        a.axhline(result.r_bar, color="k", ls=":", lw=0.8, label=r"$\bar r$")
        a.set_ylabel("body rate (rad/s)")

    for row, draw in enumerate((angles, rates)):
        _full_and_zoom(ax[row, 0], ax[row, 1], result, draw, note=row == 0)
    ax[0, 0].legend(loc="upper right")
    ax[1, 0].legend(loc="upper right")
    ax[1, 0].set_xlabel("time (s)")
    ax[1, 1].set_xlabel("time (s)")
    fig.suptitle(f"Angular dynamics, rotor {result.rotor} failed ({result.status})")
    fig.tight_layout()
    return _save(fig, path)


def plot_thrusts(result: SimulationResult, path: Path):
    """Fig. 7 / Fig. 9: rotor thrusts after the actuator model (the command
    drawn wide and light underneath, so both show where they agree), limits
    drawn; left the whole flight, right the first seconds after the event."""
    plt = _plt()
    v = result.vehicle
    fig, axes = plt.subplots(4, 2, figsize=(12, 8), sharex="col", gridspec_kw={"width_ratios": (3, 2)})
    pad = 0.1 * (v.f_max - v.f_min)
    for j in range(1, 5):
        def draw(a, t, y, j=j):
            _line(a, t, y(f"f{j}_cmd"), color="0.75", lw=2.6, label="commanded")
            _line(a, t, y(f"f{j}"), color="C0", lw=1.0, label="actual")
            for lim in (v.f_min, v.f_max):
                a.axhline(lim, color="r", ls="--", lw=0.8)
            a.set_ylim(v.f_min - pad, v.f_max + pad)
            a.set_ylabel(f"f{j} (N)" + (" failed" if j == result.rotor else ""))
        _full_and_zoom(axes[j - 1, 0], axes[j - 1, 1], result, draw, note=j == 1)
    axes[0, 0].legend(loc="upper right")
    axes[-1, 0].set_xlabel("time (s)")
    axes[-1, 1].set_xlabel("time (s)")
    fig.suptitle(f"Rotor thrusts, rotor {result.rotor} failed (limits {v.f_min:g}-{v.f_max:g} N, "
                 f"{v.rate_limit:g} N/s)")
    fig.tight_layout()
    return _save(fig, path)


def _save(fig, path: Path):
    """Write ``fig`` as PNG and SVG, close it and return it (its axes stay
    readable: the tests look at them)."""
    path = Path(path)
    import matplotlib.pyplot as plt
    try:
        for fmt, kw in (("png", {"dpi": 110}), ("svg", {})):
            with atomic_path(path.with_suffix(f".{fmt}")) as tmp:
                fig.savefig(tmp, format=fmt, **kw)
    finally:
        plt.close(fig)
    return fig


def _envelope(t, y, n_max=MAX_PLOT_POINTS):
    """(t, y) thinned to at most ~n_max points by keeping each bin's minimum
    and maximum in time order: every extreme of the curve stays visible."""
    t, y = np.asarray(t), np.asarray(y)
    n = len(y)
    if n <= n_max:
        return t, y
    k = -(-2 * n // n_max)              # bin length
    nb = n // k
    yb = y[:nb * k].reshape(nb, k)
    i_min = np.argmin(yb, axis=1) + np.arange(nb) * k
    i_max = np.argmax(yb, axis=1) + np.arange(nb) * k
    idx = np.sort(np.concatenate([i_min, i_max, np.arange(nb * k, n), [0]]))
    idx = np.unique(idx)
    return t[idx], y[idx]


def _line(ax, t, y, *args, **kw):
    return ax.plot(*_envelope(t, y), *args, **kw)


def _stride(*arrays, n_max=MAX_PLOT_POINTS):
    """Every k-th point (and the last) of smooth curves such as the 3-D path."""
    n = len(arrays[0])
    if n <= n_max:
        return arrays
    idx = np.unique(np.r_[np.arange(0, n, -(-n // n_max)), n - 1])
    return tuple(np.asarray(a)[idx] for a in arrays)


def plot_singular_values(design, path: Path, omega=None):
    """Fig. 4: singular values of G, the shaped plant Gs and the loop G K."""
    plt = _plt()
    omega = np.logspace(-2, 4, 400) if omega is None else omega
    G, Gs, K = design.G, design.ncf.Gs, design.K
    def sv(sys):
        return np.array([np.linalg.svd(np.atleast_2d(np.asarray(sys(1j * w))), compute_uv=False)
                         for w in omega])
    fig, ax = plt.subplots(figsize=(8, 5))
    for data, name, style in ((sv(G), "G", ":"), (sv(Gs), "Gs = W2 G W1", "--"), (sv(G * K), "G K", "-")):
        for i in range(data.shape[1]):
            ax.semilogx(omega, 20 * np.log10(data[:, i]), style, color={"G": "C0", "Gs = W2 G W1": "C1"}.get(name, "C2"),
                        label=name if i == 0 else None)
    ax.axhline(0, color="k", lw=0.6)
    if design.name == "glover-mcfarlane":
        ax.axvline(design.crossover, color="0.5", ls=":", lw=0.8)
    ax.set_xlabel("frequency (rad/s)")
    ax.set_ylabel("singular values (dB)")
    ax.set_title(f"Inner loop ({design.name}), rotor {design.case.rotor} failed"
                 + (f", crossover target {design.crossover:g} rad/s" if design.name == "glover-mcfarlane" else ""))
    ax.legend()
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    _save(fig, path)


def _handover(result):
    """When the controller took over in fault-tolerant mode (the detector's
    or the oracle's declaration), or None."""
    s = result.summary or {}
    at = s.get("declared_at", -1.0)
    return float(at) if s.get("declared_rotor") and at is not None and at >= 0 else None


def _failure(result):
    fail = result.settings.get("failure") or {}
    return fail.get("t_fail")


def _events(ax, result):
    """The failure (red) and the hand-over (grey), when the flight had them."""
    if _failure(result) is not None:
        ax.axvline(_failure(result), color="r", ls=":", lw=0.8)
    if _handover(result) is not None:
        ax.axvline(_handover(result), color="0.4", ls=":", lw=0.8)


# The zoom panels: the first seconds after the event that matters.
ZOOM_AFTER_S = 3.0     # shown after the start, or after the hand-over (the failure without one)
ZOOM_BEFORE_S = 0.25   # shown before a failure


def zoom_window(result):
    """``(t0, t1, what)``: the span of the zoom panels.  A flight with a
    failure: from ``ZOOM_BEFORE_S`` before it to ``ZOOM_AFTER_S`` after the
    hand-over (after the failure if none came); any other flight: its first
    ``ZOOM_AFTER_S``.  Clipped to the flight."""
    t = result.t
    fail, hand = _failure(result), _handover(result)
    if fail is not None and fail <= t[-1]:
        t0 = max(t[0], fail - ZOOM_BEFORE_S)
        last = max(fail, hand) if hand is not None else fail
        t1, what = last + ZOOM_AFTER_S, "failure" + (" and hand-over" if hand is not None else "")
    else:
        t0, t1, what = t[0], t[0] + ZOOM_AFTER_S, "start"
    t1 = min(t1, t[-1])
    return (t0, t1 if t1 > t0 else t0 + 1e-3, what)


def _full_and_zoom(full, zoom, result, draw, note=True):
    """``draw(ax, t, y)`` (``y(name)``: that column over ``t``) once for the
    whole flight into ``full`` and once for the zoom window into ``zoom``,
    whose axes then scale to the data inside the window; ``note``: write the
    detection delay beside the hand-over line."""
    t0, t1, what = zoom_window(result)
    t = result.t
    sl = slice(np.searchsorted(t, t0, side="left"), np.searchsorted(t, t1, side="right"))
    draw(full, t, lambda name: result[name])
    draw(zoom, t[sl], lambda name: result[name][sl])
    for ax in (full, zoom):
        _events(ax, result)
        ax.grid(True, alpha=0.3)
    zoom.set_xlim(t0, t1)
    zoom.set_label("zoom")
    zoom.set_title(f"zoom: {what}", fontsize=9)
    hand, fail = _handover(result), _failure(result)
    if note and hand is not None and fail is not None and hand >= fail:
        zoom.annotate(f"hand-over +{1e3 * (hand - fail):.0f} ms", xy=(hand, 1.0),
                      xycoords=("data", "axes fraction"), xytext=(4, -10), textcoords="offset points",
                      fontsize=7, color="0.3")


def plot_path_3d(result: SimulationResult, path: Path):
    """Fig. 8: the 3-D path with start and target."""
    plt = _plt()
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    _path(ax, result)
    fig.tight_layout()
    return _save(fig, path)


def _path(ax, result):
    x, y, z = result["x"], result["y"], result["z"]
    ax.plot(*_stride(x, y, z), lw=1.0)
    ax.scatter([x[0]], [y[0]], [z[0]], color="g", s=40, label="start")
    ax.scatter([result["x_ref"][-1]], [result["y_ref"][-1]], [result["z_ref"][-1]], color="r",
               marker="*", s=120, label="target")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(f"3-D path, rotor {result.rotor} failed ({result.status})")
    ax.legend(loc="upper right")


def plot_cyclic_references(result: SimulationResult, path: Path, window=None):
    """Fig. 10: the cyclic roll and pitch references of the outer loop;
    left the whole flight, right the first seconds after the event."""
    plt = _plt()
    fig, ax = plt.subplots(2, 2, figsize=(12, 5), sharex="col", gridspec_kw={"width_ratios": (3, 2)})
    for row, (ref, actual, tex) in enumerate((("phi_ref", "phi", "phi"), ("theta_ref", "theta", "theta"))):
        def draw(a, t, y, ref=ref, actual=actual, tex=tex):
            _line(a, t, y(ref), lw=1.8, label=rf"$\{tex}_d$")
            _line(a, t, y(actual), "--", lw=0.8, label=rf"$\{tex}$")
            a.set_ylabel(f"{'roll' if tex == 'phi' else 'pitch'} (rad)")
        _full_and_zoom(ax[row, 0], ax[row, 1], result, draw, note=row == 0)
        ax[row, 0].legend(loc="upper right")
    ax[1, 0].set_xlabel("time (s)")
    ax[1, 1].set_xlabel("time (s)")
    fig.suptitle(f"Cyclic references from the outer loop, rotor {result.rotor} failed")
    fig.tight_layout()
    return _save(fig, path)


# The overview's table: (summary key, quantity, unit, format); a value of None
# reads "never" (a time the flight did not reach), a missing key is left out.
SUMMARY_ROWS = (
    ("status", "status", "", "{}"),
    ("final_position_error_m", "final position error", "m", "{:.4f}"),
    ("max_position_error_last_10s_m", "max position error, last 10 s", "m", "{:.4f}"),
    ("max_speed_last_10s_mps", "max speed, last 10 s", "m/s", "{:.4f}"),
    ("settling_time_0.05m_s", "settled within 0.05 m after", "s", "{:.2f}"),
    ("largest_distance_from_target_m", "largest distance from the target", "m", "{:.2f}"),
    ("min_altitude_m", "lowest altitude", "m", "{:.3f}"),
    ("max_tilt", "max tilt max(|phi|, |theta|)", "rad", "{:.3f}"),
    ("failure_time_s", "rotor failure at", "s", "{:.3f}"),
    ("declared_at_s", "hand-over (fault-tolerant mode) at", "s", "{:.3f}"),
    ("max_tilt_after_failure_rad", "max tilt after the failure", "rad", "{:.3f}"),
    ("altitude_lost_m", "altitude lost after the failure", "m", "{:.3f}"),
    ("time_to_spin_up_s", "spun up (|r - r_bar| < 5 %) after the failure", "s", "{:.2f}"),
    ("time_to_recover_s", "recovered after the failure", "s", "{:.2f}"),
)


# the rows about the time after the failure: absent (not "never") when the
# flight ended before the failure
_AFTER_FAILURE = ("time_to_spin_up_s", "max_tilt_after_failure_rad", "altitude_lost_m", "time_to_recover_s")


def summary_table(summary):
    """The overview's rows: ``(quantity, value, unit)`` strings, with units,
    in the order of :data:`SUMMARY_ROWS`."""
    rows = []
    for key, label, unit, fmt in SUMMARY_ROWS:
        if key not in summary:
            continue
        value = summary[key]
        if value is None:
            if key in ("failure_time_s", "declared_at_s"):
                continue                      # no failure, or never declared: said elsewhere
            if key in _AFTER_FAILURE and summary.get("failure_time_s") is None:
                continue                      # the flight ended before the failure
            text = "never"
        else:
            text = fmt.format(value)
        if key == "declared_at_s" and value is not None:
            text += f"  (rotor {summary.get('declared_rotor')}, {summary.get('declared_by')}"
            if summary.get("failure_time_s") is not None:
                text += f", +{1e3 * (value - summary['failure_time_s']):.0f} ms"
            text += ")"
        rows.append((label, text, unit))
    return rows


def _tables(ax_flight, ax_limits, summary):
    """The overview's numbers as two tables: the flight, and each rotor's
    time on its thrust limits."""
    for ax in (ax_flight, ax_limits):
        ax.axis("off")
    rows = summary_table(summary)
    t = ax_flight.table(cellText=[[q, v, u] for q, v, u in rows], colLabels=["quantity", "value", "unit"],
                        cellLoc="left", colLoc="left", colWidths=[0.5, 0.38, 0.12], loc="upper center")
    t.auto_set_font_size(False)
    t.set_fontsize(8)
    t.scale(1.0, 1.15)
    sat = summary["saturation_s"]
    limits = [[f"f{j}" + (" (failed)" if sat[f"f{j}"].get("failed_rotor") else ""),
               f"{sat[f'f{j}']['at_f_min_s']:.2f}", f"{sat[f'f{j}']['at_f_max_s']:.2f}"] for j in range(1, 5)]
    t2 = ax_limits.table(cellText=limits, colLabels=["rotor", "at f_min (s)", "at f_max (s)"],
                         cellLoc="left", colLoc="left", loc="upper center")
    t2.auto_set_font_size(False)
    t2.set_fontsize(8)
    t2.scale(1.0, 1.15)
    ax_limits.set_title("time on the thrust limits", fontsize=9)


def _thrust_lines(a, t, y, rotor):
    # the mirrored pair (f1, f3 or f2, f4) often coincides: wide solid under thin dashed, both seen
    for j, (ls, lw) in zip(range(1, 5), (("-", 2.2), ("-", 2.2), ("--", 1.0), ("--", 1.0))):
        _line(a, t, y(f"f{j}"), ls=ls, lw=lw, color=f"C{j - 1}",
              label=f"f{j}" + (" (failed)" if j == rotor else ""))


def plot_overview(result: SimulationResult, summary: dict, path: Path):
    """One page: the path, position, attitude, spin and thrusts over the
    flight, the attitude, spin and thrusts again for the first seconds
    after the event (:func:`zoom_window`), and the key numbers as tables
    with units."""
    plt = _plt()
    v = result.vehicle
    fig = plt.figure(figsize=(15, 13))
    gs = fig.add_gridspec(4, 3, height_ratios=(1, 1, 1, 1.05))
    ax3 = fig.add_subplot(gs[0:2, 0], projection="3d")
    _path(ax3, result)
    axp = fig.add_subplot(gs[2, 0])
    for k in ("x", "y", "z"):
        _line(axp, result.t, result[k], label=k)
        _line(axp, result.t, result[f"{k}_ref"], "k:", lw=0.7)
    _events(axp, result)
    axp.set_ylabel("position (m)")
    axp.set_xlabel("time (s)")
    axp.legend(loc="upper right")
    axp.grid(True, alpha=0.3)

    def attitude(a, t, y):
        _line(a, t, y("phi"), lw=1.8, label=r"$\phi$")
        _line(a, t, y("theta"), "--", lw=0.9, label=r"$\theta$")
        a.set_ylabel("attitude (rad)")

    def spin(a, t, y):
        _line(a, t, y("r"), lw=1.2, label="r")
        _line(a, t, y("r_ref"), "k:", lw=0.8, label=r"$r_d$")
        a.axhline(result.r_bar, color="0.5", ls="--", lw=0.6, label=r"$\bar r$")
        a.set_ylabel("spin rate (rad/s)")

    def thrusts(a, t, y):
        _thrust_lines(a, t, y, result.rotor)
        for lim in (v.f_min, v.f_max):
            a.axhline(lim, color="r", ls="--", lw=0.7)
        a.set_ylabel("thrust (N)")

    for i, draw in enumerate((attitude, spin, thrusts)):
        full = fig.add_subplot(gs[i, 1])
        zoom = fig.add_subplot(gs[i, 2])
        _full_and_zoom(full, zoom, result, draw, note=i == 0)
        full.legend(loc="upper right", fontsize=7)
    for a in fig.axes[-2:]:
        a.set_xlabel("time (s)")
    _tables(fig.add_subplot(gs[3, 0:2]), fig.add_subplot(gs[3, 2]), summary)
    fig.suptitle(f"rotorloss: rotor {result.rotor} failed, r_bar = {result.r_bar:+.3f} rad/s, "
                 f"vehicle {v.name!r} ({summary.get('status', result.status)})", fontsize=13)
    fig.tight_layout()
    return _save(fig, path)


def plot_comparison(results, path: Path):
    """The four failure cases side by side (one column each): the path seen
    from above with the target, the tilt, the spin against r_bar, each
    rotor's thrust, then tilt and thrusts again for the first seconds after
    the event (:func:`zoom_window`).  Rotors 1/3 and 2/4 mirror each other;
    the differences are what this page is for."""
    plt = _plt()
    n = len(results)
    fig, axes = plt.subplots(6, n, figsize=(4.2 * n, 16), squeeze=False)
    for col, r in enumerate(results):
        ax = axes[0, col]
        ax.plot(r["x"], r["y"], lw=1.0)
        if "x_ref" in r.columns:
            ax.plot(r["x_ref"][-1], r["y_ref"][-1], "k+", ms=10, label="target")
        ax.plot(r["x"][0], r["y"][0], "go", ms=4, label="start")
        ax.set_title(f"rotor {r.rotor} failed: {r.status}")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(fontsize=7)

        def tilt(a, t, y):
            _line(a, t, np.maximum(np.abs(y("phi")), np.abs(y("theta"))), lw=0.9)
            a.set_ylabel("max(|φ|, |θ|) (rad)")

        def spin(a, t, y, r=r):
            _line(a, t, y("r"), lw=0.9, label="r")
            a.axhline(r.r_bar, color="k", ls="--", lw=0.7, label="r̄ (design)")
            a.set_ylabel("spin r (rad/s)")

        def thrusts(a, t, y, r=r):
            _thrust_lines(a, t, y, r.rotor)
            a.set_ylabel("thrust (N)")

        _full_and_zoom(axes[1, col], axes[4, col], r, tilt)
        _full_and_zoom(axes[3, col], axes[5, col], r, thrusts, note=False)
        spin(axes[2, col], r.t, lambda name, r=r: r[name])
        _events(axes[2, col], r)
        axes[2, col].grid(True, alpha=0.3)
        axes[2, col].legend(fontsize=7)
        axes[3, col].legend(fontsize=7, ncol=2)
        for row in (1, 2, 3, 4, 5):
            axes[row, col].set_xlabel("t (s)")
    for row in (1, 2, 3):      # the whole flights share their time axis
        for ax in axes[row, 1:]:
            ax.sharex(axes[row, 0])
    fig.tight_layout()
    return _save(fig, path)


def animation_frames(t, event=None, fps=10.0, slow=2.0, fast=8.0):
    """Sample indices of the animation's frames: real speed within ``slow``
    seconds of ``event`` (the failure or the start), ``fast`` x real speed
    elsewhere; ``fps`` frames per second of the GIF."""
    t = np.asarray(t, dtype=float)
    event = t[0] if event is None else event
    times, now = [], t[0]
    while now <= t[-1] + 1e-12:
        times.append(now)
        now += (1.0 if abs(now - event) <= slow else fast) / fps
    return np.unique(np.clip(np.searchsorted(t, times), 0, len(t) - 1))


def animate(result: SimulationResult, path: Path, fps=10.0):
    """An animated GIF of the flight: a close-up of the airframe (arms, each
    rotor disc coloured by its thrust, the failed rotor crossed out) that
    follows the vehicle, beside the whole path seen from above with the
    trail and the target; time and mode written on each frame.  A few
    seconds around the failure at real speed, the rest 8x faster.
    Returns the number of frames."""
    plt = _plt()
    import matplotlib
    from matplotlib import animation
    v = result.vehicle
    t = result.t
    fail = (result.settings.get("failure") or {}).get("t_fail")
    idx = animation_frames(t, fail if fail is not None else t[0], fps=fps)
    x, y, z = result["x"], result["y"], result["z"]
    has_target = "x_ref" in result.columns
    arm = 0.6 / max(v.l, 1e-9)            # the close-up draws the airframe 0.6 m wide per arm
    # body axes of the rotors (Eq. 4 layout): M1 +x, M2 +y, M3 -x, M4 -y
    rotors_b = np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], dtype=float) * v.l * arm
    fig = plt.figure(figsize=(10, 5))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    cmap = matplotlib.colormaps["viridis"]
    ax2.plot(x, y, color="0.85", lw=0.8)
    if has_target:
        ax2.plot(result["x_ref"][-1], result["y_ref"][-1], "k+", ms=12)
    trail, = ax2.plot([], [], "tab:blue", lw=1.2)
    dot, = ax2.plot([], [], "o", color="tab:red", ms=5)
    ax2.set_aspect("equal", adjustable="datalim")
    ax2.set_xlabel("x (m)")
    ax2.set_ylabel("y (m)")
    ax2.set_title("path from above")
    text = fig.text(0.02, 0.95, "", fontsize=11, family="monospace")

    def rot(phi, theta, psi):
        c, s = np.cos, np.sin
        Rz = np.array([[c(psi), -s(psi), 0], [s(psi), c(psi), 0], [0, 0, 1]])
        Ry = np.array([[c(theta), 0, s(theta)], [0, 1, 0], [-s(theta), 0, c(theta)]])
        Rx = np.array([[1, 0, 0], [0, c(phi), -s(phi)], [0, s(phi), c(phi)]])
        return Rz @ Ry @ Rx

    def draw(k):
        ax3.cla()
        R = rot(result["phi"][k], result["theta"][k], result["psi"][k])
        pts = rotors_b @ R.T
        for a, b in ((0, 2), (1, 3)):
            ax3.plot(*zip(pts[a], pts[b]), color="0.2", lw=2.5)
        f = np.array([result[f"f{j}"][k] for j in (1, 2, 3, 4)])
        ring = np.linspace(0, 2 * np.pi, 24)
        disc_b = np.c_[np.cos(ring), np.sin(ring), np.zeros_like(ring)] * 0.25
        for j in range(4):
            disc = pts[j] + disc_b @ R.T
            failed = fail is not None and t[k] >= fail and j == result.rotor - 1
            ax3.plot(*disc.T, color="tab:red" if failed else cmap(f[j] / max(v.f_max, 1e-9)), lw=2)
            if failed:
                ax3.plot(*zip(pts[j] - 0.25 * R[:, 0], pts[j] + 0.25 * R[:, 0]), color="tab:red", lw=2)
                ax3.plot(*zip(pts[j] - 0.25 * R[:, 1], pts[j] + 0.25 * R[:, 1]), color="tab:red", lw=2)
        thrust = R[:, 2] * 0.4
        ax3.plot(*zip([0, 0, 0], thrust), color="tab:orange", lw=1)
        ax3.set_xlim(-1, 1)
        ax3.set_ylim(-1, 1)
        ax3.set_zlim(-1, 1)
        ax3.set_xticks([])
        ax3.set_yticks([])
        ax3.set_zticks([])
        ax3.set_title(f"airframe (x{arm:.1f}), thrust colour 0..{v.f_max:g} N")
        lo = max(0, k - int(20 * result.settings.get("rate_hz", 1000.0)))
        trail.set_data(x[lo:k + 1], y[lo:k + 1])
        dot.set_data([x[k]], [y[k]])
        mode = "fault tolerant" if result["mode"][k] >= 0.5 else "healthy"
        text.set_text(f"t = {t[k]:6.2f} s   z = {z[k]:5.2f} m   {mode}   "
                      f"rotor {result.rotor} {'failed' if fail is not None and t[k] >= fail else ''}")
        return []

    anim = animation.FuncAnimation(fig, lambda i: draw(idx[i]), frames=len(idx), blit=False)
    path = Path(path)
    tmp = path.with_name(f".{path.name}.partial.gif")   # Pillow picks the format by the suffix
    try:
        anim.save(tmp, writer=animation.PillowWriter(fps=fps), dpi=80)
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        with contextlib.suppress(OSError):
            os.unlink(tmp)
    return len(idx)
