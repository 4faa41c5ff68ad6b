"""Campaign throughput against the single-run pipeline, and the driver's memory (issue 20).

    python benchmarks/tools/campaign_throughput.py [--runs-memory 50 500] [--json FILE]
    python benchmarks/tools/campaign_throughput.py --quick   # seconds: see below

Throughput, in simulated seconds per wall second, of the same runs (THROUGHPUT_SPEC: 40 runs
of 20 s, the smoke campaign's grid over four seeds):

- ``single``: the single-run pipeline, in this process, one run after another: exactly what a
  worker does per run (``pipeline.run_scenario`` then ``campaign.score.score``);
- ``campaign, N workers``: ``mujoco_rover.campaign.execute`` on a LocalCluster of N processes,
  end to end (cluster start included) and without the cluster start (from the moment the
  client has its workers: the steady rate that a long campaign sees);

and the ratio to ``N x single``: the issue's goal is >= 90 %. With ``--fdir``, also the same
runs with FDIR in the loop (the campaign axis ``fdir = [true]``) in the single process: their
throughput against the runs without it, by CPU time and by the wall clock (issue 31: >= 80 %). Beside the wall-clock rates, the
CPU cost: simulated seconds per CPU second of the single process and of the workers (their
``RUSAGE_CHILDREN`` once the cluster is closed), which the machine's other load does not change:
the workers' number includes their start (interpreter, Dask, the first import of the library:
about 1 CPU s each, measured), and the median wall time of one run on a worker (the ledger's
``wall_s``) against one run in the single process.

Memory: the driver's peak RSS (``ru_maxrss`` of the driver process alone, not of its workers)
for a campaign of 50 and of 500 short runs (2 s each: the driver's work per run does not
depend on the run's length), each in a fresh child process so that one peak does not hide the
other.

The machine's load average is printed beside the numbers: on a shared machine the other
processes take cores from the workers.

``--quick``: :data:`QUICK_SPEC` (two fault-free runs of 5 s) on 1 worker, and the memory of a
3-run campaign on 1 worker (unless ``--workers``, ``--runs-memory`` and ``--memory-workers`` say
otherwise): every path, none of the numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

THROUGHPUT_SPEC = '''name = "throughput"
scenarios = ["paper-nominal"]
duration_s = 20.0
noise = ["none", "default"]
seeds = [1, 2, 3, 4]
nominal_runs = 1
[[faults]]
location = "input.left"
magnitudes = [-1.0, 1.0]
onsets_s = [10.0]
[[faults]]
location = "sensor.x"
magnitudes = [-1.0, 1.0]
onsets_s = [10.0]
'''
QUICK_SPEC = '''name = "throughput-quick"
scenarios = ["paper-nominal"]
duration_s = 5.0
noise = ["none"]
seeds = [1, 2]
nominal_runs = 1
'''


def memory_spec(n: int) -> str:
    return (f'name = "memory-{n}"\nscenarios = ["paper-nominal"]\nduration_s = 2.0\n'
            f'noise = ["default"]\nseeds = {list(range(n))}\nnominal_runs = 1\n')


def single(campaign) -> dict:
    """The runs one after another in this process, as a worker does each."""
    from mujoco_rover.campaign.score import score
    from mujoco_rover.campaign.spec import scenario_for
    from mujoco_rover.pipeline import run_scenario
    t0, c0 = time.perf_counter(), time.process_time()
    per_run = []
    for r in campaign.runs:
        t1 = time.perf_counter()
        result, _ = run_scenario(scenario_for(campaign, r))
        score(result)
        per_run.append(time.perf_counter() - t1)
        del result
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"wall_s": wall, "cpu_s": cpu, "sim_per_wall": campaign.simulated_s / wall,
            "sim_per_cpu": campaign.simulated_s / cpu,
            "run_wall_median_s": statistics.median(per_run)}


def _children_cpu() -> float:
    """CPU time of the reaped child processes (the LocalCluster's workers, once closed), s."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def campaign_run(campaign, workers: int) -> dict:
    from mujoco_rover.campaign.execute import execute
    from mujoco_rover.campaign.ledger import Ledger
    c0, d0 = _children_cpu(), time.process_time()
    with tempfile.TemporaryDirectory() as d:
        with Ledger.open_for(Path(d), campaign, mujoco_version="bench", detectors=[]) as led:
            o = execute(campaign, led, workers=workers, progress=False)
            per_run = [r["wall_s"] for r in led.rows()]
    assert o.done == len(campaign.runs), o
    cpu_workers, cpu_driver = _children_cpu() - c0, time.process_time() - d0
    steady = o.wall_s - o.startup_s
    return {"workers": workers, "wall_s": o.wall_s, "startup_s": o.startup_s,
            "sim_per_wall": campaign.simulated_s / o.wall_s,
            "sim_per_wall_steady": campaign.simulated_s / steady,
            "cpu_workers_s": cpu_workers, "cpu_driver_s": cpu_driver,
            "sim_per_worker_cpu": campaign.simulated_s / cpu_workers,
            "run_wall_median_s": statistics.median(per_run)}


def memory_child(n: int, workers: int = 2) -> None:
    """Run an n-run campaign on ``workers`` workers; print the driver's peak RSS (MiB)."""
    from mujoco_rover.campaign.execute import execute
    from mujoco_rover.campaign.ledger import Ledger
    from mujoco_rover.campaign.spec import from_toml_text
    c = from_toml_text(memory_spec(n))
    with tempfile.TemporaryDirectory() as d:
        with Ledger.open_for(Path(d), c, mujoco_version="bench", detectors=[]) as led:
            t0 = time.perf_counter()
            o = execute(c, led, workers=workers, progress=False)
    assert o.done == n, o
    print(json.dumps({"runs": n, "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                      "wall_s": time.perf_counter() - t0}))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs-memory", type=int, nargs="*", help="default: 50 500 (--quick: 3)")
    p.add_argument("--workers", type=int, nargs="*", help="default: 1 2 (--quick: 1)")
    p.add_argument("--quick", action="store_true", help="two 5 s runs, a 3-run memory check")
    p.add_argument("--json", type=Path)
    p.add_argument("--fdir", action="store_true",
                   help="also the same runs with FDIR in the loop (fdir = [true]) in the single "
                        "process: FDIR's throughput against the runs without it")
    p.add_argument("--memory-child", type=int, help=argparse.SUPPRESS)
    p.add_argument("--memory-workers", type=int, help="workers of the memory campaigns "
                   "(default 2; --quick: 1)")
    a = p.parse_args(argv)
    if a.memory_child:
        memory_child(a.memory_child, a.memory_workers or 2)
        return 0
    if a.runs_memory is None:
        a.runs_memory = [3] if a.quick else [50, 500]
    if a.workers is None:
        a.workers = [1] if a.quick else [1, 2]
    from mujoco_rover.campaign.spec import from_toml_text
    c = from_toml_text(QUICK_SPEC if a.quick else THROUGHPUT_SPEC)
    out = {"cpu_count": os.cpu_count(), "runs": len(c.runs), "simulated_s": c.simulated_s,
           "load_before": os.getloadavg()}
    s = single(c)
    out["single"] = s
    print(f"{len(c.runs)} runs, {c.simulated_s:g} s simulated; load average "
          f"{out['load_before'][0]:.1f} on {os.cpu_count()} cores")
    print(f"single-run pipeline, one process:  {s['sim_per_wall']:6.1f} sim s / wall s "
          f"({s['wall_s']:.1f} s; {s['sim_per_cpu']:.1f} sim s per CPU s; median run "
          f"{s['run_wall_median_s']:.3f} s)")
    if a.fdir:      # the same runs with FDIR in the loop (axis fdir = [true]), one process
        spec = QUICK_SPEC if a.quick else THROUGHPUT_SPEC
        cf = from_toml_text(spec.replace("nominal_runs = 1\n", "nominal_runs = 1\nfdir = [true]\n", 1))
        assert len(cf.runs) == len(c.runs)
        sf = single(cf)
        out["single_fdir"] = sf
        print(f"the same runs with FDIR, one process: {sf['sim_per_wall']:6.1f} sim s / wall s "
              f"({sf['wall_s']:.1f} s; {sf['sim_per_cpu']:.1f} sim s per CPU s): "
              f"{100 * sf['sim_per_cpu'] / s['sim_per_cpu']:.0f} % of the throughput without by "
              f"CPU time, {100 * sf['sim_per_wall'] / s['sim_per_wall']:.0f} % by the wall clock")
    out["campaign"] = []
    for w in a.workers:
        r = campaign_run(c, w)
        r["ratio"] = r["sim_per_wall"] / (w * s["sim_per_wall"])
        r["ratio_steady"] = r["sim_per_wall_steady"] / (w * s["sim_per_wall"])
        out["campaign"].append(r)
        print(f"campaign, {w} worker(s):           {r['sim_per_wall']:6.1f} sim s / wall s "
              f"({r['wall_s']:.1f} s, {100 * r['ratio']:.0f} % of {w} x single); without the "
              f"{r['startup_s']:.1f} s cluster start {r['sim_per_wall_steady']:.1f} "
              f"({100 * r['ratio_steady']:.0f} %); workers {r['sim_per_worker_cpu']:.1f} sim s "
              f"per CPU s, driver {r['cpu_driver_s']:.1f} CPU s; median run on a worker "
              f"{r['run_wall_median_s']:.3f} s")
    out["memory"] = []
    for n in a.runs_memory:
        child = subprocess.run([sys.executable, __file__, "--memory-child", str(n),
                                "--memory-workers", str(a.memory_workers or (1 if a.quick else 2))],
                               capture_output=True, text=True, check=True)
        m = json.loads(child.stdout.strip().splitlines()[-1])
        out["memory"].append(m)
        print(f"driver peak RSS, {n:4d} runs of 2 s:   {m['peak_rss_mib']:6.1f} MiB "
              f"({m['wall_s']:.1f} s)")
    out["load_after"] = os.getloadavg()
    print(f"load average after: {out['load_after'][0]:.1f}")
    if a.json:
        a.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
