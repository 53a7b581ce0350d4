"""Flight outputs: trajectory.csv, summary.json, paper-style figures."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .simulator import SimulationResult


def write_csv(result: SimulationResult, path: Path):
    header = ",".join(result.columns)
    np.savetxt(path, result.table, delimiter=",", header=header, comments="", fmt="%.10g")


def write_json(data, path: Path):
    path.write_text(json.dumps(data, indent=2, allow_nan=False, default=_jsonable) + "\n")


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
    ax[0].plot(t, result["phi"], label=r"$\phi$")
    ax[0].plot(t, result["theta"], label=r"$\theta$")
    ax[0].plot(t, result["phi_ref"], "k:", lw=0.8, label="references")
    ax[0].plot(t, result["theta_ref"], "k:", lw=0.8)
    ax[0].set_ylabel("angle (rad)")
    ax[0].legend(loc="upper right")
    ax[1].plot(t, result["p"], label="p")
    ax[1].plot(t, result["q"], label="q")
    ax[1].plot(t, result["r"], label="r")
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
        ax.plot(t, result[f"f{j}_cmd"], color="0.7", lw=0.8, label="commanded")
        ax.plot(t, result[f"f{j}"], label="actual")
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
    fig.savefig(path.with_suffix(".png"), dpi=110)
    fig.savefig(path.with_suffix(".svg"))
    import matplotlib.pyplot as plt
    plt.close(fig)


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
    fail = result.settings.get("failure")
    if fail:
        ax.axvline(fail["t_fail"], color="r", ls=":", lw=0.8)
        ax.axvline(fail["t_fail"] + fail["detect_delay"], color="0.4", ls=":", lw=0.8)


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
    ax.plot(x, y, z, lw=1.0)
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
    ax[0].plot(t, result["phi_ref"], lw=0.8, label=r"$\phi_d$")
    ax[0].plot(t, result["phi"], lw=0.6, alpha=0.7, label=r"$\phi$")
    ax[1].plot(t, result["theta_ref"], lw=0.8, label=r"$\theta_d$")
    ax[1].plot(t, result["theta"], lw=0.6, alpha=0.7, label=r"$\theta$")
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
        axp.plot(t, result[k], label=k)
        axp.plot(t, result[f"{k}_ref"], "k:", lw=0.7)
    axp.set_ylabel("position (m)")
    axp.legend(loc="upper right")
    axa = fig.add_subplot(gs[0, 2])
    axa.plot(t, result["phi"], lw=0.7, label=r"$\phi$")
    axa.plot(t, result["theta"], lw=0.7, label=r"$\theta$")
    axa.set_ylabel("attitude (rad)")
    axa.legend(loc="upper right")
    axr = fig.add_subplot(gs[1, 1])
    axr.plot(t, result["r"], label="r")
    axr.plot(t, result["r_ref"], "k:", lw=0.8, label=r"$r_d$")
    axr.set_ylabel("spin rate (rad/s)")
    axr.legend(loc="upper right")
    axf = fig.add_subplot(gs[1, 2])
    for j in range(1, 5):
        axf.plot(t, result[f"f{j}"], lw=0.7, label=f"f{j}" + (" (failed)" if j == result.rotor else ""))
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
