"""Draw the input residuals of a finished run from its timeseries.csv, with the detector's view.

    python examples/plot_residuals.py RUN_DIR [OUT.png]     (default: ./<run folder name>-r_u.png)

Reads the run folder's files (timeseries.csv, summary.json, diagnosis.json) and the shipped
calibration of the rover that ran. One column per side, two rows, each in its own units:

- top, volts: the per-tick r_u and its trailing mean over the detector's window (the signal the
  detector normalises), the onset and the firing time;
- bottom, spread-ticks: the statistic the detector tests, the CUSUM of the normalised trailing
  mean, against its threshold (``threshold`` in diagnosis.json); faint after it fired.

Both come from the detector itself (``analytic_model.detect.combined.statistics``, through
``mujoco_rover.plots.folder_stages``, which checks them against diagnosis.json): the residual
fires where the statistic first passes its line, at diagnosis.json's firing time.
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from mujoco_rover.folders import DIAGNOSIS, SUMMARY, TIMESERIES, read_run  # noqa: E402
from mujoco_rover.plots import folder_stages  # noqa: E402


def statistics(run_dir: Path) -> dict:
    """Per input residual, what the detector tested (``analytic_model.evaluation.Statistic``:
    ``signal`` in volts, ``value`` the CUSUM in spread-ticks, ``threshold``, ``fired_s``)."""
    first = folder_stages(run_dir)[0]
    return {n: first.statistics[n] for n in ("r_u.left", "r_u.right")}


def draw(run_dir: Path):
    """The figure (matplotlib Figure) of ``run_dir``'s input residuals."""
    run = read_run(run_dir, require=(TIMESERIES, SUMMARY, DIAGNOSIS))
    cols, diagnosis = run.columns, run.diagnosis
    t = cols["t"]
    warm = diagnosis["evaluation"]["warmup_s"]
    stat = statistics(run_dir)
    fig, axes = plt.subplots(2, 2, sharex=True, figsize=(12, 6), squeeze=False)
    for j, side in enumerate(("left", "right")):
        name = f"r_u.{side}"
        res, st = diagnosis["residuals"][name], stat[name]
        volts, cusum = axes[0, j], axes[1, j]
        # volts: the residual and the signal the detector normalises
        volts.plot(t, cols[name], lw=0.4, color="0.7", label="per tick")
        volts.plot(t, st.signal, lw=1.2, gid="signal",
                   label=f"{res['window_s']:g} s trailing mean (detector's input)")
        volts.set_ylabel(f"{name} (V)")
        volts.set_ylim(-2, 2)
        volts.set_title(name, loc="left", fontsize=10)
        # spread-ticks: the detector's statistic against its threshold
        # solid up to its firing, faint after: once fired, it decides nothing more
        k = len(t) if st.fired_k is None else st.fired_k + 1
        cusum.plot(t[:k], st.value[:k], color="C2", lw=1.2, gid="statistic",
                   label="CUSUM statistic")
        if k < len(t):
            cusum.plot(t[k - 1:], st.value[k - 1:], color="C2", lw=0.8, alpha=0.35,
                       label="after it fired")
        cusum.axhline(st.threshold, color="k", ls="--", lw=1.0, gid="threshold",
                      label=f"threshold {st.threshold:.4g}")
        cusum.axvspan(0.0, warm, color="0.85", lw=0, label=f"warm-up (< {warm:g} s)")
        cusum.set_ylim(0.0, 2.0 * st.threshold)
        cusum.set_ylabel("statistic (spread-ticks)")
        for ax in (volts, cusum):
            for f in diagnosis["faults_injected"]:
                ax.axvline(f["onset_s"], color="C1", ls=":", label=f"onset of {f['location']}")
            if res["fired_s"] is not None:
                ax.axvline(res["fired_s"], color="C3", lw=0.9, label=f"fired at {res['fired_s']:.2f} s")
            ax.legend(loc="upper left", fontsize=7, ncol=2)
        cusum.set_xlabel("t (s)")
    fig.suptitle(f"{run_dir.name}: input residuals (V) and the detector's statistic "
                 "(spread-ticks)")
    fig.tight_layout()
    return fig


def main(run_dir: Path, out: Path) -> Path:
    fig = draw(run_dir)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    print(f"wrote {out}")
    return out


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit("usage: python examples/plot_residuals.py RUN_DIR [OUT.png]")
    run = Path(sys.argv[1])
    try:
        main(run, Path(sys.argv[2]) if len(sys.argv) > 2 else Path(f"{run.resolve().name}-r_u.png"))
    except ValueError as e:     # the run folder's errors and a diagnosis of another run: one line
        print(f"plot_residuals.py: {e}", file=sys.stderr)
        sys.exit(2)
