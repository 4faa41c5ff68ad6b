"""Figures of a run: the analogues of the paper's Fig. 2, 4 and 5 (trajectory and voltages).

matplotlib is imported here only, with the non-interactive Agg backend, so runs without plots
never pay for it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from analytic_model.evaluation import trailing_mean as moving_mean  # the detector's own filter

from .runner import RunResult


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _fault_note(result: RunResult) -> str:
    f = result.scenario.faults
    return "no fault" if not f else ", ".join(str(x) for x in f)


def plot_trajectory(result: RunResult, path: Path, reference: RunResult | None = None) -> None:
    """Waypoints with their circles of acceptance, the true path and the sensed path."""
    plt = _plt()
    pts = np.vstack([result.x[:, 3:5], result.waypoints])
    span = np.ptp(pts, axis=0) + 2.0
    aspect = float(np.clip(span[1] / span[0], 0.25, 1.5))
    fig, ax = plt.subplots(figsize=(11, 1.6 + 9.0 * aspect), dpi=110)
    wp = result.waypoints
    rad = result.scenario.guidance.acceptance_radius_m
    for i, (x, y) in enumerate(wp):
        ax.add_patch(plt.Circle((x, y), rad, fill=False, ls=":", lw=0.8, color="0.4"))
    ax.plot(wp[:, 0], wp[:, 1], "s", color="0.3", ms=5, label="waypoints")
    if reference is not None:
        ax.plot(reference.x[:, 3], reference.x[:, 4], color="0.6", lw=1.2, ls="--",
                label="true path, fault-free run")
    ax.plot(result.x[:, 3], result.x[:, 4], color="C0", lw=1.6, label="true path")
    if not np.array_equal(result.x[:, 3:5], result.y[:, 3:5]):
        ax.plot(result.y[:, 3], result.y[:, 4], color="C3", lw=1.0, ls="-.", label="sensed path")
    if "yhat_ol.x" in result.extra:
        ax.plot(result.extra["yhat_ol.x"], result.extra["yhat_ol.y"], color="C2", lw=1.0, ls=":",
                label="model (open-loop parallel model)")
    for f in result.scenario.faults:
        k = int(np.searchsorted(result.t, f.onset_s))
        if k < len(result.t):
            ax.plot(*result.x[k, 3:5], "v", color="C1", ms=9, label=f"fault onset ({f})")
    ax.set_aspect("equal")
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.set_title(f"{result.scenario.name}: trajectory ({_fault_note(result)})")
    ax.grid(alpha=0.3)
    # Below the axes, clear of the tick labels and the X label (4 legend font sizes down, in
    # points, whatever the axes' height); the tight crop keeps it in the image and drops the
    # empty bands that the equal aspect leaves above and below.
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, 0.0), borderaxespad=4.0, ncol=3,
              fontsize=8, frameon=False)
    fig.savefig(path, bbox_inches="tight", pad_inches=0.15)
    plt.close(fig)


def plot_voltages(result: RunResult, path: Path, reference: RunResult | None = None) -> None:
    """Commanded voltages ``u`` and applied voltages ``u_A`` of both sides over time."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 4.5), dpi=110)
    t = result.t
    if reference is not None:
        ax.plot(reference.t, reference.u[:, 0], color="C0", lw=0.8, alpha=0.45,
                label="V_L commanded, fault-free run")
    ax.plot(t, result.u[:, 0], color="C0", lw=1.2, label="V_L commanded")
    ax.plot(t, result.u[:, 1], color="C3", lw=1.2, label="V_R commanded")
    if not np.array_equal(result.u, result.u_a):
        ax.plot(t, result.u_a[:, 0], color="C0", lw=1.0, ls="--", label="V_L applied")
        ax.plot(t, result.u_a[:, 1], color="C3", lw=1.0, ls="--", label="V_R applied")
    lo, hi = result.ctrl_range
    for v in (lo, hi):
        ax.axhline(v, color="0.5", lw=0.8, ls=":")
    for f in result.scenario.faults:
        ax.axvline(f.onset_s, color="C1", lw=1.0, ls="--")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("voltage (V)")
    ax.set_title(f"{result.scenario.name}: motor voltages ({_fault_note(result)})")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8, ncol=2)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


_UNITS = {"x": "m", "y": "m", "psi": "rad", "u": "m/s", "v": "m/s", "r": "rad/s"}


def plot_output_residuals(result: RunResult, path: Path,
                          channels: tuple[str, ...] = ("x", "y", "psi", "u", "v", "r")) -> None:
    """Output residuals ``r_y`` (paper Fig. 7) of ``channels``: the drift-bounded generator's,
    and the open-loop parallel model's for comparison."""
    plt = _plt()
    ex, t = result.extra, result.t
    ncol = 2 if len(channels) > 3 else 1
    nrow = -(-len(channels) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(11 if ncol == 2 else 10, 2.4 * nrow + 0.4),
                             dpi=110, sharex=True, squeeze=False)
    for ax, c in zip(axes.T.ravel(), channels):
        unit = _UNITS[c]
        r, r_ol = ex[f"r_y.{c}"], ex[f"r_y_ol.{c}"]
        if np.array_equal(r, r_ol, equal_nan=True):
            # the generator's velocities are the open-loop model's: one line, said so
            ax.plot(t, r, color="C0", lw=1.0, label="r_y = r_y_ol (the open-loop model's)")
            ax.legend(fontsize=7, loc="best")
        else:
            ax.plot(t, r, color="C0", lw=1.0, label="r_y (drift-bounded)")
            ax.plot(t, r_ol, color="C2", lw=0.9, ls="--", label="r_y_ol (open-loop model)")
            ax.legend(fontsize=7, loc="best")
        for f in result.scenario.faults:
            ax.axvline(f.onset_s, color="C1", lw=1.0, ls="--")
        ax.set_ylabel(f"r_y.{c} ({unit})")
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle(f"{result.scenario.name}: output residuals ({_fault_note(result)})")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_input_residuals(result: RunResult, path: Path, window_s: float = 1.0,
                         ylim: tuple[float, float] | None = None) -> None:
    """Input residuals ``r_u = u_hat - u`` from GENISA (paper Fig. 9), per tick and as a
    trailing mean over ``window_s``."""
    plt = _plt()
    ex, t = result.extra, result.t
    n = max(1, int(round(window_s / result.scenario.control_period_s)))
    fig, axes = plt.subplots(2, 1, figsize=(10, 5.5), dpi=110, sharex=True)
    for ax, side, col in zip(axes, ("left", "right"), ("C0", "C3")):
        r = ex[f"r_u.{side}"]
        ax.plot(t, r, color=col, lw=0.5, alpha=0.35, label="per tick")
        ax.plot(t, moving_mean(r, n), color=col, lw=1.4, label=f"{window_s:g} s trailing mean")
        for f in result.scenario.faults:
            ax.axvline(f.onset_s, color="C1", lw=1.0, ls="--")
        ax.set_ylabel(f"r_u.{side} (V)")
        if ylim is not None:
            ax.set_ylim(*ylim)
            lo, hi = np.nanmin(r), np.nanmax(r)
            if lo < ylim[0] or hi > ylim[1]:   # say what the fixed scale leaves out
                ax.text(0.01, 0.04,
                        f"per-tick range {lo:+.2f} to {hi:+.2f} V, clipped by this scale",
                        transform=ax.transAxes, fontsize=7, color="0.3")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"{result.scenario.name}: input residuals from GENISA ({_fault_note(result)})")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def write_figures(result: RunResult, folder: Path) -> list[str]:
    """Write every figure of a run into ``folder``; returns the file names."""
    plot_trajectory(result, folder / "trajectory.png")
    plot_voltages(result, folder / "voltages.png")
    names = ["trajectory.png", "voltages.png"]
    if "r_y.x" in result.extra:
        plot_output_residuals(result, folder / "output_residuals.png")
        names.append("output_residuals.png")
    if "r_u.left" in result.extra:
        plot_input_residuals(result, folder / "input_residuals.png")
        names.append("input_residuals.png")
    return names
