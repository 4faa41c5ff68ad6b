"""One ticks.parquet with a row group per run, or one file per run under ticks/: which loads better.

    python benchmarks/studies/ticks_layout.py DATASET

DATASET is a ``campaign-export`` folder. The study writes its ``ticks.parquet`` again as one file
per run in a temporary ``ticks/`` folder (same compression, zstd) and times, best of three: the
whole table into pandas, one run (pyarrow's filter on ``run``, which skips the other row groups
or files), and the sizes on disk.

What it showed (the training campaign of benchmarks/tools/datadriven_comparison.py exported, 24
runs of 100 s, 240,000 ticks; numbers in docs/dataset.md, "Layout"): the single file is smaller
and as fast or faster to load whole, and reading one run is fast in both layouts; so the export
writes the single file.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import pyarrow.dataset as ds
import pyarrow.parquet as pq


def best(f, n=3):
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        f()
        out.append(time.perf_counter() - t0)
    return min(out)


def main(argv):
    folder = Path(argv[0])
    single = folder / "ticks.parquet"
    table = pq.read_table(single)
    runs = sorted(set(table.column("run").to_pylist()))
    with tempfile.TemporaryDirectory() as tmp:
        per = Path(tmp) / "ticks"
        per.mkdir()
        for r in runs:
            pq.write_table(table.filter(ds.field("run") == r), per / f"run-{r:05d}.parquet",
                           compression="zstd")
        size_single = single.stat().st_size
        size_per = sum(p.stat().st_size for p in per.iterdir())
        import pandas as pd
        mid = runs[len(runs) // 2]
        rows = [("whole table into pandas", best(lambda: pd.read_parquet(single)),
                 best(lambda: pd.read_parquet(per))),
                (f"one run (run {mid})",
                 best(lambda: pq.read_table(single, filters=[("run", "=", mid)])),
                 best(lambda: pq.read_table(per, filters=[("run", "=", mid)])))]
        print(f"{len(runs)} runs, {table.num_rows} ticks, {table.num_columns} columns")
        print(f"size: single file {size_single / 1e6:.1f} MB, one file per run "
              f"{size_per / 1e6:.1f} MB")
        for what, a, b in rows:
            print(f"{what}: single file {a:.3f} s, one file per run {b:.3f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
