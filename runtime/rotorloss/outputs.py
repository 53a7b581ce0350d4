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
    ax.axvline(design.crossover, color="0.5", ls=":", lw=0.8)
    ax.set_xlabel("frequency (rad/s)")
    ax.set_ylabel("singular values (dB)")
    ax.set_title(f"Inner loop, rotor {design.case.rotor} failed, crossover target {design.crossover:g} rad/s")
    ax.legend()
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    _save(fig, path)
