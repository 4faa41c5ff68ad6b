"""Draw the input residuals of a finished run from its timeseries.csv, with the detector's view.

    python examples/plot_residuals.py RUN_DIR [OUT.png]     (default: ./<run folder name>-r_u.png)

Reads only the run folder's files: the per-tick r_u columns, smoothed by the detector's 1 s
trailing mean, with the thresholds and firing times from diagnosis.json.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def read_columns(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as fh:
        rows = csv.reader(fh)
        header = next(rows)
        data = np.array([[float(v) for v in row] for row in rows])
    return {name: data[:, i] for i, name in enumerate(header)}


def trailing_mean(x: np.ndarray, n: int) -> np.ndarray:
    c = np.concatenate(([0.0], np.cumsum(np.nan_to_num(x))))
    k = np.arange(1, len(x) + 1)
    lo = np.maximum(k - n, 0)
    return (c[k] - c[lo]) / (k - lo)


def main(run_dir: Path, out: Path) -> Path:
    cols = read_columns(run_dir / "timeseries.csv")
    diagnosis = json.loads((run_dir / "diagnosis.json").read_text())
    t = cols["t"]
    dt = t[1] - t[0]
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(9, 5))
    for ax, side in zip(axes, ("left", "right")):
        name = f"r_u.{side}"
        res = diagnosis["residuals"][name]
        ax.plot(t, cols[name], lw=0.4, color="0.7", label=f"{name} per tick")
        ax.plot(t, trailing_mean(cols[name], round(res["window_s"] / dt)), lw=1.2,
                label=f"{res['window_s']:g} s trailing mean")
        ax.axhspan(-res["threshold"], res["threshold"], color="C2", alpha=0.12, label="+-threshold")
        if res["fired_s"] is not None:
            ax.axvline(res["fired_s"], color="C3", ls="--", label="fired")
        for f in diagnosis["faults_injected"]:
            ax.axvline(f["onset_s"], color="C1", ls=":", label=f"onset of {f['location']}")
        ax.set_ylabel(f"{name} (V)")
        ax.set_ylim(-2, 2)
        ax.legend(loc="upper left", fontsize=7, ncol=3)
    axes[-1].set_xlabel("t (s)")
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
    print(f"wrote {out}")
    return out


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit("usage: python examples/plot_residuals.py RUN_DIR [OUT.png]")
    run = Path(sys.argv[1])
    main(run, Path(sys.argv[2]) if len(sys.argv) > 2 else Path(f"{run.resolve().name}-r_u.png"))
