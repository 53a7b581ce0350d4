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

def check_out(out, force=False):
    """Refuse an unusable ``--out`` before any work is done; returns the path
    the results will land at (a symbolic link is followed)."""
    out = Path(out)
    if out.is_symlink():
        out = Path(os.path.realpath(out))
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
    """Fig. 6: roll, pitch and the body rates."""
    plt = _plt()
    t = result.t
    fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    _line(ax[0], t, result["phi"], label=r"$\phi$")
    _line(ax[0], t, result["theta"], label=r"$\theta$")
    _line(ax[0], t, result["phi_ref"], "k:", lw=0.8, label="references")
    _line(ax[0], t, result["theta_ref"], "k:", lw=0.8)
    ax[0].set_ylabel("angle (rad)")
    ax[0].legend(loc="upper right")
    _line(ax[1], t, result["p"], label="p")
    _line(ax[1], t, result["q"], label="q")
    _line(ax[1], t, result["r"], label="r")
    ax[1].axhline(result.r_bar, color="k", ls=":", lw=0.8, label=r"$\bar r$")
    ax[1].set_ylabel("body rate (rad/s)")
    ax[1].set_xlabel("time (s)")
    ax[1].legend(loc="upper right")
    fig.suptitle(f"Angular dynamics, rotor {result.rotor} failed ({result.status})")
    fig.tight_layout()
    _save(fig, path)


def plot_thrusts(result: SimulationResult, path: Path):
    """Fig. 7 / Fig. 9: rotor thrusts after the actuator model, limits drawn."""
    plt = _plt()
    t, v = result.t, result.vehicle
    fig, axes = plt.subplots(4, 1, figsize=(8, 8), sharex=True)
    for j, ax in enumerate(axes, start=1):
        _line(ax, t, result[f"f{j}_cmd"], color="0.7", lw=0.8, label="commanded")
        _line(ax, t, result[f"f{j}"], label="actual")
        for lim in (v.f_min, v.f_max):
            ax.axhline(lim, color="r", ls="--", lw=0.8)
        ax.set_ylim(v.f_min - 0.1 * (v.f_max - v.f_min), v.f_max + 0.1 * (v.f_max - v.f_min))
        ax.set_ylabel(f"f{j} (N)" + (" failed" if j == result.rotor else ""))
    axes[0].legend(loc="upper right")
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"Rotor thrusts, rotor {result.rotor} failed (limits {v.f_min:g}-{v.f_max:g} N, "
                 f"{v.rate_limit:g} N/s)")
    fig.tight_layout()
    _save(fig, path)


def _save(fig, path: Path):
    path = Path(path)
    import matplotlib.pyplot as plt
    try:
        for fmt, kw in (("png", {"dpi": 110}), ("svg", {})):
            with atomic_path(path.with_suffix(f".{fmt}")) as tmp:
                fig.savefig(tmp, format=fmt, **kw)
    finally:
        plt.close(fig)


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


def _events(ax, result):
    """The failure (red) and the hand-over (grey), when the flight had them."""
    fail = result.settings.get("failure")
    if fail and fail.get("t_fail") is not None:
        ax.axvline(fail["t_fail"], color="r", ls=":", lw=0.8)
    declared_at = (result.summary or {}).get("declared_at", -1.0)
    if declared_at is not None and declared_at >= 0 and (result.summary or {}).get("declared_rotor"):
        ax.axvline(declared_at, color="0.4", ls=":", lw=0.8)


def plot_path_3d(result: SimulationResult, path: Path):
    """Fig. 8: the 3-D path with start and target."""
    plt = _plt()
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    _path(ax, result)
    fig.tight_layout()
    _save(fig, path)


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
    """Fig. 10: the cyclic roll and pitch references of the outer loop."""
    plt = _plt()
    fig, ax = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    t = result.t
    _line(ax[0], t, result["phi_ref"], lw=0.8, label=r"$\phi_d$")
    _line(ax[0], t, result["phi"], lw=0.6, alpha=0.7, label=r"$\phi$")
    _line(ax[1], t, result["theta_ref"], lw=0.8, label=r"$\theta_d$")
    _line(ax[1], t, result["theta"], lw=0.6, alpha=0.7, label=r"$\theta$")
    for a, name in zip(ax, ("roll", "pitch")):
        a.set_ylabel(f"{name} (rad)")
        a.legend(loc="upper right")
        _events(a, result)
    ax[1].set_xlabel("time (s)")
    fig.suptitle(f"Cyclic references from the outer loop, rotor {result.rotor} failed")
    fig.tight_layout()
    _save(fig, path)


def plot_overview(result: SimulationResult, summary: dict, path: Path):
    """One page: path, position, attitude, spin, thrusts and the key numbers."""
    plt = _plt()
    v, t = result.vehicle, result.t
    fig = plt.figure(figsize=(14, 9))
    gs = fig.add_gridspec(3, 3)
    ax3 = fig.add_subplot(gs[0:2, 0], projection="3d")
    _path(ax3, result)
    axp = fig.add_subplot(gs[0, 1])
    for k in ("x", "y", "z"):
        _line(axp, t, result[k], label=k)
        _line(axp, t, result[f"{k}_ref"], "k:", lw=0.7)
    axp.set_ylabel("position (m)")
    axp.legend(loc="upper right")
    axa = fig.add_subplot(gs[0, 2])
    _line(axa, t, result["phi"], lw=0.7, label=r"$\phi$")
    _line(axa, t, result["theta"], lw=0.7, label=r"$\theta$")
    axa.set_ylabel("attitude (rad)")
    axa.legend(loc="upper right")
    axr = fig.add_subplot(gs[1, 1])
    _line(axr, t, result["r"], label="r")
    _line(axr, t, result["r_ref"], "k:", lw=0.8, label=r"$r_d$")
    axr.set_ylabel("spin rate (rad/s)")
    axr.legend(loc="upper right")
    axf = fig.add_subplot(gs[1, 2])
    # the mirrored pair (f1, f3 or f2, f4) often coincides: wide solid under thin dashed, both seen
    for j, (ls, lw) in zip(range(1, 5), (("-", 2.2), ("-", 2.2), ("--", 1.0), ("--", 1.0))):
        _line(axf, t, result[f"f{j}"], ls=ls, lw=lw,
              label=f"f{j}" + (" (failed)" if j == result.rotor else ""))
    for lim in (v.f_min, v.f_max):
        axf.axhline(lim, color="r", ls="--", lw=0.7)
    axf.set_ylabel("thrust (N)")
    axf.legend(loc="upper right", fontsize=7)
    for a in (axp, axa, axr, axf):
        _events(a, result)
        a.set_xlabel("time (s)")
    axt = fig.add_subplot(gs[2, :])
    axt.axis("off")
    keys = ["status", "final_position_error_m", "max_position_error_last_10s_m",
            "max_speed_last_10s_mps", "settling_time_0.05m_s", "largest_distance_from_target_m",
            "max_tilt", "min_altitude_m", "altitude_lost_m", "time_to_spin_up_s", "time_to_recover_s",
            "max_tilt_after_failure_rad"]
    lines = [f"{k}: {summary[k]:.4g}" if isinstance(summary.get(k), float) else f"{k}: {summary[k]}"
             for k in keys if k in summary]
    sat = summary["saturation_s"]
    lines.append("time on thrust limits (f_min / f_max, s): " + ", ".join(
        f"f{j} {sat[f'f{j}']['at_f_min_s']:.1f}/{sat[f'f{j}']['at_f_max_s']:.1f}" for j in range(1, 5)))
    axt.text(0.0, 1.0, "\n".join(lines), va="top", family="monospace", fontsize=9)
    fig.suptitle(f"rotorloss: rotor {result.rotor} failed, r_bar = {result.r_bar:+.3f} rad/s, "
                 f"vehicle {v.name!r}", fontsize=13)
    fig.tight_layout()
    _save(fig, path)


def plot_comparison(results, path: Path):
    """The four failure cases side by side (one column each): the path seen
    from above with the target, the tilt, the spin against r_bar, and each
    rotor's thrust.  Rotors 1/3 and 2/4 mirror each other; the differences
    are what this page is for."""
    plt = _plt()
    n = len(results)
    fig, axes = plt.subplots(4, n, figsize=(4.2 * n, 11), squeeze=False, sharex="row")
    styles = ("-", "--", "-.", ":")
    for col, r in enumerate(results):
        t = r.t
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
        ax = axes[1, col]
        _line(ax, t, np.maximum(np.abs(r["phi"]), np.abs(r["theta"])), lw=0.9)
        _events(ax, r)
        ax.set_ylabel("max(|φ|, |θ|) (rad)")
        ax = axes[2, col]
        _line(ax, t, r["r"], lw=0.9, label="r")
        ax.axhline(r.r_bar, color="k", ls="--", lw=0.7, label="r̄ (design)")
        _events(ax, r)
        ax.set_ylabel("spin r (rad/s)")
        ax.legend(fontsize=7)
        ax = axes[3, col]
        for j in range(4):
            _line(ax, t, r[f"f{j + 1}"], ls=styles[j], lw=0.9, label=f"f{j + 1}")
        _events(ax, r)
        ax.set_ylabel("thrust (N)")
        ax.set_xlabel("t (s)")
        ax.legend(fontsize=7, ncol=2)
    for row in axes[1:]:
        for ax in row:
            ax.grid(True, alpha=0.3)
    fig.tight_layout()
    _save(fig, path)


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
