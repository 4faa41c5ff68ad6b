"""The ``mujoco-rover`` command: a thin layer over the library (``main(argv) -> exit code``).

Bad input (flags, scenario files, fault specs) prints one line ``mujoco-rover: error: ...`` on
stderr and exits with 2, before anything is simulated or written.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import warnings
from contextlib import ExitStack
from pathlib import Path
from typing import Sequence

from .cli_common import (EXIT_PHYSICS, EXIT_USAGE, PROG, UsageError, claimed_default_out,
                         error_line)
from .sensors import PRESETS


class _Parser(argparse.ArgumentParser):
    """argparse, but errors are one line (no usage dump) and raise instead of exiting."""

    def error(self, message: str):  # noqa: D102
        raise UsageError(message)


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seed must be a non-negative integer, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"--seed must be a non-negative integer, got {text!r}")
    return v


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--size must be WIDTHxHEIGHT, e.g. 1280x720, got {text!r}") from None
    return w, h


def _positive(flag: str, what: str = "a finite number"):
    """An argparse type accepting finite numbers > 0 (one-line error naming the flag)."""
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            v = math.nan
        if not math.isfinite(v) or v <= 0:
            raise argparse.ArgumentTypeError(f"{flag} must be {what} > 0, got {text!r}")
        return v
    return parse


#: The video flags' defaults, filled in after parsing (None there means "not given": ``run``
#: refuses them without ``--video``).
_VIDEO_DEFAULTS = {"fps": 30.0, "size": (1280, 720), "speedup": 1.0}


def _video_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--fps", type=_positive("--fps"), default=None,
                   help="video frames per second (default 30)")
    p.add_argument("--size", type=_size, default=None, metavar="WxH",
                   help="video size in pixels, even numbers (default 1280x720)")
    p.add_argument("--speedup", type=_positive("--speedup"), default=None,
                   help="simulated seconds per video second (default 1: real time)")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog=PROG, description="MuJoCo rover testbed for model-based fault detection "
                "and isolation (Shilliday, McGookin & Thomson, CoDIT 2022).")
    p.add_argument("--version", action="store_true",
                   help="print the package's version and MuJoCo's, and exit")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    r = sub.add_parser("run", help="simulate one scenario headless and write its results",
                       description="Simulate one scenario headless and write timeseries.csv, "
                       "summary.json and figures into the output folder. The flags that replace "
                       "part of the scenario (--fault, --duration, --seed, --noise, --condition, --rover) are recorded "
                       "in summary.json under \"overrides\" and printed in the run line.")
    r.add_argument("scenario", nargs="?", default="paper-nominal", metavar="SCENARIO",
                   help="bundled scenario name (paper-nominal, paper-input-fault, "
                        "paper-sensor-fault, ...) or a path to a TOML file (default: paper-nominal)")
    r.add_argument("--fault", action="append", metavar="SPEC", default=None,
                   help="LOCATION[:KIND][=VALUE]@ONSET[,OPTION=VALUE...], e.g. "
                        "input.left=-1.0@30, sensor.psi=0.2@30,ramp=20, sensor.x:stuck@40, "
                        "motor.rl:open@30 (docs/faults.md); repeatable; replaces the scenario's "
                        "faults")
    r.add_argument("--seed", type=_seed, help="seed of the run's random draws (default: the scenario's)")
    r.add_argument("--duration", type=_positive("--duration", "a finite time"), metavar="S", help="simulated time in s (default: the scenario's)")
    r.add_argument("--noise", choices=tuple(PRESETS),
                   help="sensor preset: none (ideal, the paper), default (white noise) or field "
                        "(10 Hz held GNSS, drifting biases, quantised encoders); default: the scenario's, none")
    r.add_argument("--condition", action="append", metavar="KEY=VALUE", default=None,
                   help="an operating condition, e.g. payload_kg=5, slope_deg=4, friction=0.35, "
                        "terrain=rough (docs/conditions.md); repeatable; replaces that key of "
                        "the scenario's [conditions]")
    r.add_argument("--rover", metavar="NAME|PATH",
                   help="the rover: jackal, 4wd3, or a path to an MJCF file meeting the contract of "
                        "docs/rover.md (default: the scenario's, jackal); its own gains, guidance "
                        "speeds and calibration apply")
    r.add_argument("--out", type=Path, metavar="DIR",
                   help="output folder (default: runs/NAME-STAMP, NAME the scenario's name followed "
                        "by +fault, +duration, +seed, +noise, +condition and +rover for each of those flags given, e.g. "
                        "runs/paper-nominal+fault+duration-20250101-120000)")
    r.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    r.add_argument("--twin", action="store_true",
                   help="with a fault, also simulate the scenario fault-free (one more physics pass) for "
                        "summary.json's mission.recovered_s (null without it)")
    r.add_argument("--video", action="store_true",
                   help="also render video.mp4 offscreen (EGL; about 1.4x the simulated time at the defaults)")
    _video_arguments(r)
    r.add_argument("--plant", choices=("mujoco", "analytic"), default="mujoco",
                   help="the system: the MJCF rover (default) or the analytic model itself "
                        "(no model mismatch: the residuals vanish)")
    r.add_argument("--quiet", "-q", action="store_true",
                   help="print only the verdict and the folder (one line); no notes (warnings "
                        "and errors are still printed)")
    r.add_argument("--onboard-stream", action="store_true",
                   help="also run the onboard diagnosis inside the control loop, tick by tick "
                        "(docs/detection.md, \"The onboard object, tick by tick\"): print its "
                        "events and check that its verdict is the one diagnosis.json holds "
                        "(exit 1 if not)")
    r.add_argument("--fdir", action="store_true",
                   help="closed-loop FDIR (docs/fdir.md): the onboard diagnosis runs in the loop "
                        "and each finding triggers a response from the response table "
                        "(compensate, correct, exclude, reallocate; hold by default); as the "
                        "scenario's [fdir] enabled = true")
    r.add_argument("--adapt", action="store_true",
                   help="the onboard model adapts online to the operating conditions (payload, "
                        "grade, rolling and turning resistance; docs/conditions.md): the "
                        "detector reads what the adapted model cannot explain, and "
                        "timeseries.csv gets the est.* columns; as the scenario's [adapt] "
                        "enabled = true")
    c = sub.add_parser("calibrate", help="fit the analytic model to MuJoCo runs and write the calibration",
                       description="Identify the analytic model's parameters from MuJoCo runs "
                       "(physical numbers from the compiled MJCF, skid-steer terms by least squares "
                       "on excitation manoeuvres), design the detector (normalisation and CUSUM "
                       "thresholds per noise preset, for the false-alarm budget) from nominal "
                       "campaigns of its own and check it on others, and write the calibration "
                       "file, its report (FILE-report.json) and a figure (FILE-fit.png).")
    c.add_argument("--out", type=Path, metavar="FILE",
                   help="calibration file to write (default: the rover's shipped file, "
                        "analytic_model/calibration.json for the jackal)")
    c.add_argument("--rover", default="jackal", metavar="NAME|PATH",
                   help="the rover to calibrate: jackal (default), 4wd3, or an MJCF path (its "
                        "calibration goes to NAME.calibration.json beside it)")
    c.add_argument("--workers", type=int, default=2, metavar="N",
                   help="local worker processes for the detector's nominal campaigns (default 2)")
    c.add_argument("--envelope-only", action="store_true",
                   help="design only the operating envelope (the designed manoeuvre set's "
                        "coverage) into the existing calibration file, keeping its fit and "
                        "detector design (about 1 minute)")
    c.add_argument("--detector-only", action="store_true",
                   help="design only the detector (normalisation and CUSUM thresholds per noise "
                        "preset, from the nominal campaigns) into the existing calibration file, "
                        "keeping its fit (about 10 minutes on 2 workers)")
    c.add_argument("--budget", type=float, default=None, metavar="PER_HOUR",
                   help="false alarms per simulated hour the detector is designed for, whole "
                        "detector, per noise preset (default 0.01: one per 100 h)")
    pp = sub.add_parser("paper", help="reproduce the paper: three runs, its figures, report.md",
                        description="Run paper-nominal, paper-input-fault and paper-sensor-fault, "
                        "draw the analogues of the paper's Fig. 2, 4, 5, 7 and 9, and write report.md "
                        "with the paper's claims beside the measured numbers.")
    pp.add_argument("--out", type=Path, metavar="DIR", help="output folder (default: a new folder under runs/)")
    pp.add_argument("--rover", default="jackal", metavar="NAME|PATH",
                    help="the rover the paper's runs drive (default jackal; 4wd3: the paper group's "
                         "rover, durations stretched by its slower cruise, docs/rover.md)")
    b = sub.add_parser("bench", help="benchmark the pipeline against bare MuJoCo physics",
                       description="Measure, in one process, bare physics, the full pipeline, the "
                       "onboard FDI alone, GENISA iterations and peak memory; print a table and "
                       "optionally write JSON (medians over repeats).")
    from .bench import add_arguments as add_bench_arguments
    add_bench_arguments(b)
    from .campaign.command import add_arguments as add_campaign_arguments
    add_campaign_arguments(sub)
    v = sub.add_parser("render", help="render video.mp4 of a finished run from its saved data",
                       description="Render video.mp4 into RUN_DIR from its timeseries.csv, summary.json "
                       "and diagnosis.json, without re-simulating (offscreen, MUJOCO_GL=egl by default).")
    v.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a folder written by `mujoco-rover run`")
    v.add_argument("--out", type=Path, metavar="FILE",
                   help="video file, .mp4 (default RUN_DIR/video.mp4); an existing file is "
                        "replaced only if it is the video.mp4 of a run folder")
    _video_arguments(v)
    sub.add_parser("scenarios", help="list the bundled scenarios",
                   description="List the bundled scenarios, one a line: the name, then "
                   "'; '-separated its route, duration, faults (as --fault specs) and description.")
    return p


#: The ``run`` flags that replace part of the scenario: (argparse name, summary.json key, flag).
_OVERRIDES = (("fault", "faults", "--fault"), ("duration", "duration_s", "--duration"),
              ("seed", "seed", "--seed"), ("noise", "noise", "--noise"),
              ("condition", "conditions", "--condition"),
              ("rover", "rover", "--rover"))


def _scenario_from_args(args):
    """The scenario to run, and the overrides the flags made (``RunFlags.changes``)."""
    from .conditions import ConditionsError, parse_override
    from .faults import FaultSpecError, parse_fault_spec
    from .pipeline import RunFlags, apply_flags
    from .rovers import RoverError, load_model, resolve as resolve_rover
    from .scenario import ScenarioError, resolve

    try:
        s = resolve(args.scenario)
        faults = None if args.fault is None else tuple(parse_fault_spec(f) for f in args.fault)
        conds = (None if args.condition is None
                 else tuple(parse_override(c) for c in args.condition))
        flags = RunFlags(seed=args.seed, duration_s=args.duration, noise=args.noise, faults=faults,
                         conditions=conds, rover=getattr(args, "rover", None))
        s = apply_flags(s, flags)
        if getattr(args, "fdir", False):
            s = s.replace(fdir=True)
        if getattr(args, "adapt", False):
            s = s.replace(adapt=True)
        load_model(resolve_rover(s.rover))     # the contract, checked before anything runs
        return s, flags
    except (ScenarioError, FaultSpecError, ConditionsError) as e:
        raise UsageError(str(e)) from None
    except RoverError as e:     # an unknown name or a broken MJCF
        raise UsageError(str(e)) from None


def _overrides_text(changes: dict) -> str:
    """The overrides as the flags that make them, e.g. ``--fault input.left=-1@4 --duration 12``."""
    words = []
    for _, key, flag in _OVERRIDES:
        if key in changes:
            values = changes[key] if key == "faults" else (changes[key],)
            if key == "conditions":     # {key: value}: one --condition KEY=VALUE each
                values = [f"{k}={_condition_value(v)}" for k, v in changes[key].items()]
            words += [f"{flag} {v:g}" if key == "duration_s" else f"{flag} {v}" for v in values]
    return " ".join(words)


def _condition_value(v) -> str:
    """A --condition value as typed: numbers with :g, lists as [a,b,c]."""
    if isinstance(v, (tuple, list)):
        return "[" + ",".join(f"{x:g}" for x in v) + "]"
    return f"{v:g}" if isinstance(v, float) else str(v)


def _run_label(name: str, changes: dict) -> str:
    """The default run folder's name before its stamp: the scenario's, then ``+flag`` per
    override (``paper-nominal+fault+duration``)."""
    return name + "".join(f"+{flag[2:]}" for _, key, flag in _OVERRIDES if key in changes)


def _check_route(scenario, duration_given: bool, quiet: bool = False) -> None:
    """One line before the run if the route surely cannot be finished in the run's duration:
    a warning when the scenario's own duration is too short, a note when ``--duration`` cut
    the run short on purpose."""
    from .scenario import route_length_m, shortest_route_time_s
    if shortest_route_time_s(scenario) <= scenario.duration_s:
        return
    length = route_length_m(scenario)
    speed = scenario.guidance.speed_max_mps
    route = (f"the route is {length:.3g} m long from the start along the waypoints, about "
             f"{length / speed:.3g} s at the cruise speed of {speed:g} m/s")
    if duration_given:
        if quiet:
            return
        print(f"{PROG}: note: --duration {scenario.duration_s:g} ends the run before the last "
              f"waypoint: {route}", file=sys.stderr)
    else:
        print(f"{PROG}: warning: {route} (guidance.speed_max_mps), but the run lasts "
              f"{scenario.duration_s:g} s: it will end before the last waypoint; raise duration_s "
              "or bring the waypoints closer", file=sys.stderr)


#: The share of GENISA's steps not converged above which ``run`` says so in a note. On the
#: bundled fault-free routes the share is 0.3-0.9 % over the whole run under every sensor preset
#: and 2.4 % at most on a 5 s run (the start, where the rover accelerates at its traction limit,
#: weighs most); faults that leave the measured motion unexplainable by any voltage take far more
#: (a stuck input 24 %, a noisy surge sensor 52 %), and there the input residuals ``r_u`` mean
#: little. 5 %, twice the most a fault-free run takes, separates the two (docs/genisa.md).
GENISA_NOTE_SHARE = 0.05


def _genisa_note(g: dict | None) -> None:
    """Steps where GENISA could not follow the measured motion, said as what they are, when
    there are unusually many of them (:data:`GENISA_NOTE_SHARE`)."""
    if not g or not g["steps"] or g["nonconverged_steps"] <= GENISA_NOTE_SHARE * g["steps"]:
        return
    n, steps = g["nonconverged_steps"], g["steps"]
    print(f"{PROG}: note: GENISA held its estimate at a limit on {n} of {steps} steps "
          f"({100.0 * n / steps:.2f} %; a fault-free run stays under {100 * GENISA_NOTE_SHARE:g} "
          "%): there the measured motion would take more voltage than the motors have, or "
          "more than traction allows, and the input residuals mean little; flagged in "
          "timeseries.csv (genisa.converged = 0), counted in summary.json", file=sys.stderr)


def _video_check(args):
    """Validate the video flags before anything runs; choose the GL backend before mujoco loads."""
    from .video import VideoError, _check_args, ensure_gl_backend
    try:
        _check_args(args.size, args.fps, args.speedup)
        ensure_gl_backend()
    except VideoError as e:
        raise UsageError(str(e)) from None


def _render(run_dir: Path, out: Path | None, args) -> dict:
    from . import progress
    from .video import render_video
    return render_video(run_dir, out, fps=args.fps, size=args.size, speedup=args.speedup,
                        progress=progress.bar)


#: The one container the video is written in (H.264 in MP4, whatever the file is called).
VIDEO_SUFFIX = ".mp4"


def _check_video_out(run_dir: Path, out: Path | None) -> None:
    """``render``'s ``--out`` follows ``run --out``'s rules: the name says the container (.mp4,
    the only one written), and an existing file is replaced only if this program wrote it: the
    ``video.mp4`` (MP4 data) of a run folder it wrote. Anything else is refused, one line."""
    given = str(out) if out is not None else str(Path(run_dir) / "video.mp4")
    path = Path(given)
    if path.suffix.lower() != VIDEO_SUFFIX:
        raise UsageError(f"--out {given!r}: the video is H.264 in an MP4 container; give a "
                         f"file name ending in {VIDEO_SUFFIX}")
    if not os.path.lexists(path):
        return
    from .output import _foreign_entry
    if path.is_symlink() or not path.is_file():
        raise UsageError(f"--out {given!r} exists and is not a file; choose another name")
    try:
        with open(path, "rb") as fh:
            mp4 = fh.read(8)[4:8] == b"ftyp"      # an ISO media file opens with its ftyp box
    except OSError as e:
        raise UsageError(f"--out {given!r}: cannot read it: {e.strerror}") from None
    folder = path.parent if str(path.parent) else Path(".")
    if not (path.name == "video.mp4" and mp4 and _foreign_entry(folder) is None):
        raise UsageError(f"--out {given!r} exists and is not a video mujoco-rover wrote (the "
                         "video.mp4 of a run folder); remove it or choose another name")


def cmd_render(args) -> int:
    _video_defaults(args)
    _video_check(args)
    _check_video_out(args.run_dir, args.out)
    from .video import VideoError
    try:
        stats = _render(args.run_dir, args.out, args)
    except VideoError as e:
        raise UsageError(str(e)) from None
    print(f"rendered {stats['frames']} frames in {stats['wall_s']:.1f} s "
          f"({stats['fps_rendered']:.1f} frames/s); wrote {stats['path']}")
    return 0


def _video_defaults(args) -> None:
    for k, v in _VIDEO_DEFAULTS.items():
        if getattr(args, k) is None:
            setattr(args, k, v)


def cmd_run(args) -> int:
    if not args.video:
        given = [f"--{k}" for k, v in _VIDEO_DEFAULTS.items() if getattr(args, k) is not None]
        if given:
            raise UsageError(f"{', '.join(given)} without --video: add --video, or drop them")
    _video_defaults(args)
    if args.video:
        _video_check(args)
    scenario, flags = _scenario_from_args(args)
    changes = flags.changes()
    model = [str(f) for f in scenario.faults if f.group in ("motor", "wheel")]
    if not scenario.conditions.is_default and args.plant != "mujoco":
        raise UsageError(f"[conditions] change the MJCF model: they need --plant mujoco, not "
                         f"{args.plant}")
    if model and args.plant != "mujoco":
        raise UsageError(f"{', '.join(model)} change the MJCF model: motor and wheel faults "
                         f"need --plant mujoco, not {args.plant}")
    from . import output
    from .plant import PhysicsError, PlantConfigError
    from .pipeline import run_scenario

    t0 = time.perf_counter()
    try:
        with ExitStack() as claim:    # a default folder is claimed now, and removed on failure
            out = args.out if args.out is not None else claim.enter_context(
                claimed_default_out(_run_label(scenario.name, changes)))
            with output.staged_folder(out) as tmp:   # checks the folder: bad input stays one line
                _check_route(scenario, duration_given="duration_s" in changes, quiet=args.quiet)
                try:
                    result, diagnosis = run_scenario(scenario, plant=args.plant, folder=tmp,
                                                     plots=not args.no_plots, twin=args.twin,
                                                     overrides=flags.overrides(),
                                                     onboard_stream=args.onboard_stream,
                                                     on_response=None if args.quiet
                                                     else _print_response)
                except PlantConfigError as e:  # raised before the first tick is simulated
                    raise UsageError(f"control_rate_hz {scenario.control_rate_hz:g}: {e}") from None
                if args.video:
                    from .video import VideoError
                    try:
                        vstats = _render(tmp, None, args)
                    except VideoError as e:
                        raise UsageError(str(e)) from None
    except output.OutputError as e:
        raise UsageError(str(e)) from None
    except PhysicsError as e:
        error_line(str(e), "physics error")
        return EXIT_PHYSICS
    wall = time.perf_counter() - t0
    if args.onboard_stream and result.onboard_stream is not None and diagnosis is not None:
        od = result.onboard_stream
        if not args.quiet:
            for e in od.events:
                what = {k: v for k, v in e.items() if k not in ("event", "t_s")}
                print(f"onboard stream {e['t_s']:.2f} s: {e['event']} {json.dumps(what)}")
        bad = output.stream_mismatch(od, diagnosis)
        if bad is not None:
            error_line(f"the onboard stream's verdict differs from diagnosis.json: {bad}",
                       "onboard stream")
            return 1
        if not args.quiet:
            print(f"onboard stream: {len(od.events)} events, {od.evaluations} evaluations of "
                  f"the verdict; its verdict is diagnosis.json's")
    if args.quiet:
        head = f"{scenario.name}: {_verdict(diagnosis)}" if diagnosis is not None else scenario.name
        print(f"{head}; wrote {out}")
        return 0
    reached = int((result.reached_s == result.reached_s).sum())
    label = f"{scenario.name} ({_overrides_text(changes)})" if changes else scenario.name
    print(f"{label}: {scenario.duration_s:g} s simulated in "      # the render apart from the run
          f"{wall - vstats['wall_s'] if args.video else wall:.2f} s wall"
          + (f", video rendered in {vstats['wall_s']:.2f} s wall" if args.video else "")
          + f"; waypoints reached {reached}/{len(result.waypoints)}; wrote {out}")
    if diagnosis is not None:
        print(f"{scenario.name}: {_verdict(diagnosis)}")
    if args.video:
        print(f"video: {vstats['frames']} frames in {vstats['wall_s']:.1f} s "
              f"({vstats['fps_rendered']:.1f} frames/s)")
    _genisa_note(result.genisa)
    return 0


def _print_response(rec: dict) -> None:
    """One line per FDIR response as it starts (``mujoco-rover run --fdir``)."""
    f = rec.get("finding")
    if not f or rec.get("why"):     # FDIR's own decision: a revert, a budget spent, a restore
        print(f"fdir {rec['t_s']:.2f} s: {rec['response']}: {rec.get('why', '')}")
        return
    what = f"{f.get('location')} {f.get('kind')}" if f.get("location") else f.get("kind")
    est = rec.get("estimate")
    print(f"fdir {rec['t_s']:.2f} s: {rec['response']} on {what}"
          + (f" (estimate {est:.4g})" if est is not None else ""))


def _verdict(d: dict) -> str:
    """A diagnosis.json in one line: the alarm, and what was isolated (or the candidates)."""
    found = ", ".join(f"{f['location']} "
                      + (f"{f['magnitude']:+.2f}" if f.get("magnitude") is not None
                         else f.get("kind", "unknown"))
                      + f" @ {f['onset_s']:.2f} s" for f in d["diagnosis"])
    line = f"alarm {'at %.2f s' % d['alarm']['first_s'] if d['alarm']['raised'] else 'none'}"
    if found:
        return f"{line}; diagnosed {found}"
    if d["alarm"]["raised"]:
        cands = d["isolation"].get("candidates") or []
        return f"{line}; not isolated" + (f" (candidates: {', '.join(cands)})" if cands else "")
    return line


def cmd_paper(args) -> int:
    from .rovers import RoverError, load_model, resolve as resolve_rover
    try:
        load_model(resolve_rover(args.rover))
    except RoverError as e:
        raise UsageError(str(e)) from None
    label = "paper" if args.rover == "jackal" else f"paper+rover-{resolve_rover(args.rover).name}"
    from . import output, progress
    from .paper import reproduce
    from .plant import PhysicsError
    t0 = time.perf_counter()
    try:
        with ExitStack() as claim:    # a default folder is claimed now, and removed on failure
            out = args.out if args.out is not None else claim.enter_context(
                claimed_default_out(label))
            with output.staged_folder(out) as tmp:
                diags = reproduce(tmp, progress=progress.bar, rover=args.rover)
    except output.OutputError as e:
        raise UsageError(str(e)) from None
    except PhysicsError as e:
        error_line(str(e), "physics error")
        return EXIT_PHYSICS
    for name, d in diags.items():
        print(f"{name}: {_verdict(d)}")
    print(f"paper reproduced in {time.perf_counter() - t0:.1f} s; wrote {out}/report.md")
    return 0


def cmd_calibrate(args) -> int:
    from .calibrate import CalibrationError, CalibrationWriteError
    from .rovers import RoverError, load_model, resolve as resolve_rover
    try:
        rover = resolve_rover(args.rover)
        load_model(rover)          # the contract, checked before minutes of fitting
    except RoverError as e:
        raise UsageError(str(e)) from None
    out = args.out
    if out is None:
        shipped = rover.calibration
        if not os.access(shipped.parent, os.W_OK | os.X_OK):   # checked now, not after the fit
            raise UsageError(f"cannot write the shipped calibration in {str(shipped.parent)!r}; "
                             "give --out FILE")
    else:  # checked now, not after minutes of fitting
        if out.is_dir() or out.suffix != ".json":
            raise UsageError(f"--out {str(out)!r} must be a .json file path")
        parent = out.parent if str(out.parent) else Path(".")
        try:
            parent.mkdir(parents=True, exist_ok=True)   # as run --out does
        except OSError as e:
            raise UsageError(f"--out {str(out)!r}: cannot make its folder: {e.strerror}") from None
        if not os.access(parent, os.W_OK | os.X_OK):
            raise UsageError(f"--out {str(out)!r}: cannot write in the folder {str(parent)!r}")
    if args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    if args.budget is not None and not (math.isfinite(args.budget) and args.budget > 0):
        raise UsageError(f"--budget must be a number > 0 (false alarms per hour), got {args.budget}")
    from . import progress
    from .calibrate import calibrate
    t0 = time.perf_counter()
    if args.envelope_only and args.detector_only:
        raise UsageError("--envelope-only and --detector-only exclude each other (without "
                         "either, calibrate does both and the fit)")
    if args.detector_only:
        from .calibrate import redesign_detector
        target = out if out is not None else rover.calibration
        if not target.is_file():
            raise UsageError(f"--detector-only: no calibration file {str(target)!r} to design "
                             "the detector for; run `mujoco-rover calibrate` first")
        try:
            doc = redesign_detector(target, args.rover, workers=args.workers,
                                    budget=args.budget, progress=progress.bar)
        except CalibrationError as e:
            print(f"{PROG}: error: detector design rejected: {e}", file=sys.stderr)
            return EXIT_PHYSICS
        except CalibrationWriteError as e:
            print(f"{PROG}: error: the detector was designed but not saved: {e}", file=sys.stderr)
            return EXIT_USAGE
        checks = "; ".join(
            f"{p}: {d['check']['alarmed_runs']} false alarm(s) in "
            f"{d['check']['simulated_hours']:.2f} h" for p, d in doc["detector"]["presets"].items())
        print(f"detector designed in {time.perf_counter() - t0:.0f} s; check campaigns: {checks}; "
              f"wrote {target}")
        return 0
    if args.envelope_only:
        from .calibrate import replace_envelope
        target = out if out is not None else rover.calibration
        if not target.is_file():
            raise UsageError(f"--envelope-only: no calibration file {str(target)!r} to add the "
                             "envelope to; run `mujoco-rover calibrate` first")
        try:
            doc = replace_envelope(target, args.rover)
        except CalibrationError as e:
            print(f"{PROG}: error: envelope rejected: {e}", file=sys.stderr)
            return EXIT_PHYSICS
        except CalibrationWriteError as e:
            print(f"{PROG}: error: the envelope was designed but not saved: {e}", file=sys.stderr)
            return EXIT_USAGE
        env = doc["envelope"]["bounds"]
        print(f"envelope designed in {time.perf_counter() - t0:.0f} s from "
              f"{doc['envelope']['campaign']} ({doc['envelope']['driven_s']:.0f} s driven): "
              + ", ".join(f"{k} {lo:+.2f}..{hi:+.2f}" for k, (lo, hi) in env.items())
              + f"; wrote {doc['path']}")
        return 0
    try:
        doc = calibrate(out, progress=progress.bar, workers=args.workers, budget=args.budget,
                        rover=args.rover)
    except CalibrationError as e:  # checked before anything is written
        print(f"{PROG}: error: calibration rejected: {e}", file=sys.stderr)
        return EXIT_PHYSICS
    except CalibrationWriteError as e:  # after the fit; each file is the new one or the old one
        print(f"{PROG}: error: the calibration was fitted but not saved: {e}", file=sys.stderr)
        return EXIT_USAGE
    held = {k: v for k, v in doc["report"].items() if v["role"] == "held-out"}
    worst_u = max(v["open_loop_10s"]["u"] for v in held.values())
    worst_r = max(v["open_loop_10s"]["r"] for v in held.values())
    checks = "; ".join(
        f"{p}: {d['check']['alarmed_runs']} false alarm(s) in {d['check']['simulated_hours']:.2f} h"
        for p, d in doc["detector"]["presets"].items())
    print(f"calibrated in {time.perf_counter() - t0:.0f} s; held-out open-loop NRMSE (worst): "
          f"u {worst_u:.3f}, r {worst_r:.3f}; detector check campaigns: {checks}; "
          f"wrote {doc['path']}")
    return 0


def scenario_line(name: str, s, width: int = 0) -> str:
    """One line of ``mujoco-rover scenarios``: ``name`` (padded to ``width``), then, separated
    by ``"; "``, the route, the duration, the faults as ``--fault`` specs, the description."""
    n = len(s.resolved_waypoints())
    route = f"{n} waypoint" + ("s" if n != 1 else "")
    if s.waypoints is None:
        route = f"{s.pattern.kind}, {route}"
    faults = ", ".join(str(f) for f in s.faults) or "no faults"
    return f"{name:<{width}}  {route}; {s.duration_s:g} s; {faults}; {s.description or '-'}"


def cmd_scenarios(args) -> int:
    from .scenario import bundled, bundled_names
    names = bundled_names()
    width = max((len(n) for n in names), default=0)
    for n in names:
        print(scenario_line(n, bundled(n), width))
    return 0


def _check_gl_env() -> None:
    """Import mujoco now if the user set ``MUJOCO_GL``: mujoco loads that OpenGL backend at
    import and fails there (a RuntimeError for an unknown value, an AttributeError or an
    ImportError for a backend whose library is missing), wherever the import happens to be.
    Say so in one line instead."""
    value = os.environ.get("MUJOCO_GL", "").strip()
    if not value or "mujoco" in sys.modules:
        return
    try:
        import mujoco  # noqa: F401
    except Exception as e:  # anything the backend's loader raises
        why = (str(e).splitlines() or [""])[0] or type(e).__name__
        raise UsageError(f"MUJOCO_GL={value}: mujoco cannot load this OpenGL backend ({why}); "
                         "use MUJOCO_GL=egl, or osmesa where libOSMesa is installed, or unset "
                         "it") from None


def _one_line_warnings() -> None:
    """Python warnings as ``mujoco-rover: warning: ...`` lines (no file and source line)."""
    def show(message, category, filename, lineno, file=None, line=None):
        print(f"{PROG}: warning: {message}", file=file or sys.stderr)
    warnings.showwarning = show


def version_line() -> str:
    """``mujoco-rover X.Y.Z (MuJoCo A.B.C)``: the installed package's version and MuJoCo's
    (read from the installed metadata: MuJoCo and its OpenGL backend are not loaded)."""
    from importlib import metadata

    from . import __version__
    try:
        mj = metadata.version("mujoco")
    except metadata.PackageNotFoundError:
        mj = "not installed"
    return f"{PROG} {__version__} (MuJoCo {mj})"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``mujoco-rover`` console script."""
    with warnings.catch_warnings():    # the one-line form is the command's, not the library's
        _one_line_warnings()
        return _main(argv)


def _main(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.version:
            print(version_line())
            return 0
        if args.command is None:        # a usage error: the help goes where errors go
            parser.print_help(sys.stderr)
            return EXIT_USAGE
        if args.command != "scenarios":
            _check_gl_env()
        from .bench import cmd_bench
        from .campaign.command import cmd_campaign, cmd_campaign_export, cmd_campaign_report
        commands = {"run": cmd_run, "paper": cmd_paper, "calibrate": cmd_calibrate,
                    "bench": cmd_bench, "render": cmd_render, "scenarios": cmd_scenarios,
                    "campaign": cmd_campaign, "campaign-report": cmd_campaign_report,
                    "campaign-export": cmd_campaign_export}
        return commands[args.command](args)
    except UsageError as e:
        error_line(str(e))
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader left (``mujoco-rover scenarios | head -1``): not an error
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # Python's exit-time flush would raise again
        return 0
