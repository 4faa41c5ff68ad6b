"""The offscreen video of a run (mujoco_rover.video, issue 6): the mp4 decodes with the frame
count the time mapping promises, frames are not blank, the ghost (open-loop model) separates
from the rover in pixels after an input fault and not without it, the sensed-pose marker leaves
the rover after a sensor fault, the alarm line shows, a failed render leaves no file, bad input
is a one-line VideoError.

The run folders are made here through the library (runner, output), short runs at 480x270 so
the file stays well under a minute.
"""

from __future__ import annotations

from mujoco_rover import video

video.ensure_gl_backend()  # before anything imports mujoco (only a check if something has)

import json  # noqa: E402
import math  # noqa: E402
import os  # noqa: E402
import re  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
from fractions import Fraction  # noqa: E402
from pathlib import Path  # noqa: E402

import imageio_ffmpeg  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from mujoco_rover import output, runner, scenario  # noqa: E402
from mujoco_rover.faults import FaultSpec  # noqa: E402

DURATION_S = 10.0
ONSET_S = 2.0
SIZE = (480, 270)
FPS = 10.0
#: Width of the 3D view in a SIZE frame with the chart (the module's 62 %, rounded to even).
W3 = 2 * int(round(0.5 * video.VIEW_SHARE * SIZE[0]))
#: A synthetic diagnosis.json (the format of output.diagnose, made-up values, so this file does
#: not depend on the FDI's decision logic): a threshold on r_u.left and an alarm instant, to see
#: that the chart draws them.
ALARM_S = 3.0


def _scenario(faults, duration_s: float = DURATION_S) -> scenario.Scenario:
    return scenario.bundled("paper-input-fault").replace(duration_s=duration_s,
                                                         faults=tuple(faults))


def _write(r: runner.RunResult, d: Path) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    output.write_timeseries(r, d / "timeseries.csv")
    output.write_summary(output.summarise(r), d / "summary.json")
    return d


def _decode(path: Path) -> tuple[dict, np.ndarray]:
    """Stream facts and every frame (n, h, w, 3) of an mp4, by the ffmpeg that imageio-ffmpeg
    bundles (its read_frames leaves its pipes open: ResourceWarnings under -W error)."""
    exe = imageio_ffmpeg.get_ffmpeg_exe()
    info = subprocess.run([exe, "-hide_banner", "-i", str(path)], capture_output=True,
                          text=True).stderr  # no output file: ffmpeg exits 1 after printing
    m = re.search(r"Video: (\w+).*?, (\w+)\(?.*?, (\d+)x(\d+)[ ,].*?, ([\d.]+) fps", info)
    assert m, info
    meta = {"codec": m[1], "pix_fmt": m[2], "size": (int(m[3]), int(m[4])), "fps": float(m[5])}
    raw = subprocess.run([exe, "-v", "error", "-i", str(path), "-fps_mode", "passthrough",
                          "-f", "rawvideo", "-pix_fmt", "rgb24", "-"],
                         capture_output=True, check=True).stdout
    w, h = meta["size"]
    return meta, np.frombuffer(raw, np.uint8).reshape(-1, h, w, 3)


def _masks(frame: np.ndarray, width: int = W3) -> dict[str, np.ndarray]:
    """Colour masks of the 3D view, the ``width`` left columns (after H.264, so with margins):

    - ``cyan``: the ghost (0, 0.9, 1, alpha 0.35) over the ground or the wheels; blue and green
      both exceed red by > 40 of 255. The ground (tan), the rover (yellow), the paths (white,
      green), the waypoints and the marker (red) all have blue <= red.
    - ``red``: the sensed-pose marker (0.9, 0.05, 0.05): red > 150, green and blue < 70 (the
      orange waypoint post has green ~ 127).
    - ``yellow``: the rover's chassis (0.95, 0.75, 0.1), lit ~ (188, 148, 20): red > 150,
      green/red between 0.65 and 0.9, blue < 90. The ratio rejects the orange waypoint post
      (green/red 0.5) and the white overlay text, which yuv420p's half-resolution chroma
      tints to ~ (239, 241, 34) (green/red 1).
    """
    v = frame[:, :width].astype(int)
    R, G, B = v[..., 0], v[..., 1], v[..., 2]
    return {"cyan": (B - R > 40) & (G - R > 40),
            "red": (R > 150) & (G < 70) & (B < 70),
            "yellow": (R > 150) & (G > 0.65 * R) & (G < 0.9 * R) & (B < 90)}


def _centroid(mask: np.ndarray) -> np.ndarray:
    assert mask.sum() >= 20, f"too few pixels in the mask ({mask.sum()}): not drawn?"
    yy, xx = np.nonzero(mask)
    return np.array([xx.mean(), yy.mean()])


def _ghost_offset(frame: np.ndarray) -> float:
    """Distance between the ghost's and the sensed marker's centroids, in ghost sizes
    (sqrt of the ghost's pixel area), so the camera's zoom cancels."""
    m = _masks(frame)
    return float(np.hypot(*(_centroid(m["cyan"]) - _centroid(m["red"])))
                 / math.sqrt(m["cyan"].sum()))


@pytest.fixture(scope="module")
def fault_run(tmp_path_factory):
    """-1 V on the left motors from 2 s, 10 s; ideal sensors, so y = x (the marker sits on the
    rover). With a synthetic diagnosis.json (threshold, alarm at ALARM_S)."""
    r = runner.run(_scenario([FaultSpec("input.left", -1.0, ONSET_S)]))
    d = _write(r, tmp_path_factory.mktemp("input-fault"))
    (d / "diagnosis.json").write_text(json.dumps({
        "residuals": {"r_u.left": {"threshold": 0.31, "window_s": 1.0}},
        "alarm": {"raised": True, "first_s": ALARM_S}}))
    return r, d


@pytest.fixture(scope="module")
def fault_video(fault_run):
    r, d = fault_run
    stats = video.render_video(d, fps=FPS, size=SIZE)
    meta, frames = _decode(d / "video.mp4")
    return stats, meta, frames


def test_frame_times_map_to_the_last_earlier_tick():
    # Exact rational reference: frame i shows t_i = i * speedup / fps; its tick is
    # floor(t_i / dt); the count is floor(duration * fps / speedup).
    for n, dt, fps, speedup in [(1000, Fraction(1, 100), 10, 1), (1000, Fraction(1, 100), 7, 3),
                                (9999, Fraction(1, 100), 30, 1), (250, Fraction(1, 50), 24, 0.5)]:
        ticks = video.frame_ticks(n, float(dt), fps, speedup)
        sp = Fraction(speedup)
        nf = math.floor(n * dt * fps / sp)
        assert len(ticks) == nf
        ref = [min(math.floor(i * sp / fps / dt), n - 1) for i in range(nf)]
        np.testing.assert_array_equal(ticks, ref)
    assert len(video.frame_ticks(5, 0.01, 10.0, 1.0)) == 0  # 0.05 s: shorter than one frame


@pytest.mark.slow
def test_video_decodes_with_the_promised_frames(fault_run, fault_video):
    r, d = fault_run
    stats, meta, frames = fault_video
    n = math.floor(DURATION_S * FPS / 1.0)  # 100
    assert stats["frames"] == n and len(frames) == n
    assert tuple(meta["size"]) == SIZE and meta["codec"] == "h264"
    assert meta["pix_fmt"] == "yuv420p" and meta["fps"] == FPS
    assert stats["ghost"] and stats["chart"] and stats["fps_rendered"] > 0
    # Not blank: a failed render (black or a single colour) has a pixel std < 2 even after
    # H.264; the 3D view (checkered ground, rover, text) measures ~30 and the chart (white
    # with curves and text) ~33. Bound 10 for both.
    for f in frames[::20]:
        assert f[:, :W3].std() > 10 and f[:, W3:].std() > 10
    # Consecutive frames differ (the camera follows a moving rover): mean |diff| > 1 of 255.
    assert np.abs(frames[50].astype(int) - frames[60].astype(int)).mean() > 1.0
    # Nothing but the video was added to the folder (the temporary file was renamed).
    assert sorted(p.name for p in d.iterdir()) == [
        "diagnosis.json", "summary.json", "timeseries.csv", "video.mp4"]


@pytest.mark.slow
def test_ghost_separates_from_rover_after_input_fault(fault_run, fault_video, tmp_path):
    r, _ = fault_run
    _, _, frames = fault_video
    ex = r.extra
    # The data: ideal sensors (the marker is the true pose) and the model's drift.
    np.testing.assert_array_equal(r.y[:, 3:6], r.x[:, 3:6])
    sep = np.hypot(ex["yhat_ol.x"] - r.x[:, 3], ex["yhat_ol.y"] - r.x[:, 4])
    k_early, k_late = int(1.5 * 100), int(9.5 * 100)
    assert sep[k_early] < 0.25 and sep[k_late] > 1.0, (sep[k_early], sep[k_late])

    early, late = _ghost_offset(frames[15]), _ghost_offset(frames[95])  # t = 1.5 s, 9.5 s
    # Before the fault the ghost covers the rover: the marker stands 0.34 m high, so even at
    # identical poses (t = 0) its centroid sits ~0.5 ghost sizes above the ghost's (measured
    # 0.53 at t = 0, 0.52 at 1.5 s); bound 1. Late, 1.9 m apart (4.5 rover lengths, seen
    # obliquely) measure ~3.1 ghost sizes; bound 2.
    assert early < 1.0, early
    assert late > 2.0 and late > 3 * early, (early, late)
    # The rover body itself is at the marker late (so the marker stands for the rover):
    # within half a ghost size (measured 0.15).
    m = _masks(frames[95])
    assert (np.hypot(*(_centroid(m["yellow"]) - _centroid(m["red"])))
            < 0.5 * math.sqrt(m["cyan"].sum()))

    # Without the fault the open-loop model drifts too, but far less: the same frame of the
    # fault-free run shows the ghost much closer to the rover.
    d0 = _write(runner.run(_scenario([])), tmp_path / "nominal")
    video.render_video(d0, fps=1.0, size=SIZE)  # frames at t = 0, 1, ..., 9 s
    _, nominal = _decode(d0 / "video.mp4")
    assert len(nominal) == 10
    off_nominal, off_fault = _ghost_offset(nominal[9]), _ghost_offset(frames[90])  # both 9 s
    # Data at 9 s: 0.4 m fault-free vs 1.7 m with the fault. In pixels (measured 1.22 vs
    # 3.07 ghost sizes) the marker's constant ~0.5 offset compresses that ratio of ~4 to 2.5;
    # bound 1.6.
    assert off_fault > 1.6 * off_nominal, (off_nominal, off_fault)


@pytest.mark.slow
def test_alarm_line_and_time_cursor_on_the_chart(fault_video):
    _, _, frames = fault_video

    def alarm_columns(f: np.ndarray) -> np.ndarray:
        # Red (the alarm's 255, 0, 0, 3 px wide; after yuv420p and H.264 ~ (230, 30, 30))
        # in more than half of a column's rows: only a vertical line through all three panels
        # does that (the red r_u.right curve crosses a column in a few rows). Before the alarm
        # the line is not drawn at all (test_chart_shows_nothing_after_the_cursor).
        c = f[:, W3:].astype(int)
        red = (c[..., 0] > 180) & (c[..., 1] < 100) & (c[..., 2] < 100)
        return np.flatnonzero(red.mean(axis=0) > 0.5)

    assert len(alarm_columns(frames[15])) == 0         # t = 1.5 s, before the alarm
    cols = alarm_columns(frames[95])                   # t = 9.5 s
    assert 1 <= len(cols) <= 6, cols                   # one line, 1.6 pt wide at this size

    # The cursor (dark, through the panels) moves right with time; the alarm (3 s of 10 s)
    # lies left of the 9.5 s cursor.
    def cursor(f: np.ndarray) -> float:
        c = f[:, W3:].astype(int).sum(axis=2)
        return float(np.flatnonzero((c < 150).mean(axis=0) > 0.5).mean())

    xs = [cursor(frames[i]) for i in (10, 50, 90)]
    assert xs[0] < xs[1] < xs[2], xs
    assert cols.mean() < cursor(frames[95])


@pytest.mark.slow
def test_sensed_marker_leaves_the_rover_after_sensor_fault(tmp_path):
    # +1 m on the x measurement from 1 s: the marker shows 1 m from the rover. Without the
    # onboard FDI, so no ghost covers the rover and the 3D view spans the frame.
    r = runner.run(_scenario([FaultSpec("sensor.x", 1.0, 1.0)], duration_s=4.0), onboard=False)
    np.testing.assert_allclose(r.y[100:, 3] - r.x[100:, 3], 1.0, atol=1e-9)
    d = _write(r, tmp_path / "sensor")
    video.render_video(d, fps=2.0, size=SIZE)  # t = 0, 0.5, ..., 3.5 s
    _, frames = _decode(d / "video.mp4")
    assert len(frames) == 8

    def marker_dx(f):
        """Horizontal image offset of the marker from the rover body, px."""
        m = _masks(f, width=SIZE[0])
        return float(_centroid(m["red"])[0] - _centroid(m["yellow"])[0])

    dx = [marker_dx(f) for f in frames]
    # The marker stands 0.34 m high, which moves it straight up on screen (the view has no
    # roll and keeps the rover near its centre), not sideways: before the fault |dx| is what
    # perspective does to the centroid of the chassis' visible faces (measured 7 and 4 px, a
    # rover is ~40 px long; bound 15). The camera looks along azimuth 60 deg, so +1 m in X
    # moves the marker right by sin(60 deg) = 0.87 m, measured 70-74 px; bound 40.
    assert all(abs(v) < 15 for v in dx[:2]), dx    # t = 0, 0.5 s
    assert all(v > 40 for v in dx[3:]), dx         # t >= 1.5 s


@pytest.mark.slow
def test_run_without_onboard_fdi_renders_without_ghost_and_chart(tmp_path):
    d = _write(runner.run(_scenario([], duration_s=3.0), onboard=False), tmp_path / "plain")
    stats = video.render_video(d, fps=2.0, size=SIZE)
    assert not stats["ghost"] and not stats["chart"] and stats["frames"] == 6
    _, frames = _decode(d / "video.mp4")
    assert len(frames) == 6
    for f in frames:
        v = f.astype(int)  # the 3D view spans the whole frame: no cyan ghost anywhere
        cyan = (v[..., 2] - v[..., 0] > 40) & (v[..., 1] - v[..., 0] > 40)
        assert cyan.sum() < 5 and f.std() > 10


@pytest.mark.slow
def test_failed_render_leaves_no_file(fault_run, tmp_path, monkeypatch):
    _, d = fault_run
    out = tmp_path / "video.mp4"
    out.write_bytes(b"an earlier video")
    calls = []

    def boom(self, frame, t):
        calls.append(t)
        if len(calls) > 3:
            raise RuntimeError("disk full (simulated)")

    monkeypatch.setattr(video._Chart, "paint", boom)
    with pytest.raises(RuntimeError, match="simulated"):
        video.render_video(d, out=out, fps=2.0, size=SIZE)
    # The earlier file is untouched and no temporary file is left beside it.
    assert out.read_bytes() == b"an earlier video"
    assert [p.name for p in tmp_path.iterdir()] == ["video.mp4"]


@pytest.mark.slow
def test_same_run_twice_gives_identical_timeseries(fault_run, tmp_path):
    r, d = fault_run
    again = _write(runner.run(r.scenario), tmp_path / "again")
    assert (again / "timeseries.csv").read_bytes() == (d / "timeseries.csv").read_bytes()


def _fake_run(d: Path, drop: str | None = None, ticks: int = 200) -> Path:
    """A minimal run folder (2 s at 100 Hz, straight line) written by hand."""
    d.mkdir(parents=True, exist_ok=True)
    cols = ["t"] + [f"{p}.{c}" for p in ("x", "y") for c in ("u", "v", "r", "x", "y", "psi")]
    cols = [c for c in cols if c != drop]
    t = np.arange(ticks) * 0.01
    table = np.zeros((ticks, len(cols)))
    table[:, 0] = t
    for i, c in enumerate(cols):
        if c.endswith(".x"):
            table[:, i] = 0.5 * t
    with open(d / "timeseries.csv", "w") as fh:
        fh.write(",".join(cols) + "\n")
        np.savetxt(fh, table, fmt="%.10g", delimiter=",")
    (d / "summary.json").write_text(json.dumps({
        "ticks": ticks, "control_period_s": 0.01,
        "scenario": {"name": "fake", "waypoints": [[3.0, 0.0]], "faults": []}}))
    return d


@pytest.mark.parametrize("case, kwargs, words", [
    ("missing folder", {}, "does not exist"),
    ("no summary", {}, "summary.json"),
    ("missing column", {}, "x.psi"),
    ("odd size", {"size": (481, 270)}, "even"),
    ("odd height", {"size": (480, 271)}, "even"),
    ("size not integers", {"size": (480.0, 270)}, "integers"),
    ("tiny size", {"size": (16, 16)}, "outside"),
    ("zero fps", {"fps": 0}, "fps"),
    ("negative fps", {"fps": -30.0}, "fps"),
    ("nan fps", {"fps": float("nan")}, "fps"),
    ("zero speedup", {"speedup": 0.0}, "speedup"),
    ("inf speedup", {"speedup": math.inf}, "speedup"),
    ("too short", {"fps": 0.4}, "shorter than one frame"),
    ("missing out folder", {}, "does not exist"),
])
def test_bad_input_is_a_one_line_video_error(tmp_path, case, kwargs, words):
    if case == "missing folder":
        d = tmp_path / "nope"
    elif case == "no summary":
        d = _fake_run(tmp_path / "run")
        (d / "summary.json").unlink()
    elif case == "missing column":
        d = _fake_run(tmp_path / "run", drop="x.psi")
    else:
        d = _fake_run(tmp_path / "run")
    if case == "missing out folder":
        kwargs = {"out": tmp_path / "no" / "such" / "video.mp4"}
    with pytest.raises(video.VideoError) as e:
        video.render_video(d, **kwargs)
    msg = str(e.value)
    assert words in msg and "\n" not in msg and msg.strip() == msg
    assert not list(tmp_path.rglob("*.mp4"))


def test_fake_run_renders(tmp_path):
    # The hand-made folder of the error cases is itself valid (so those errors are the
    # intended ones): 2 s at 2 fps, no FDI columns.
    stats = video.render_video(_fake_run(tmp_path / "run"), fps=2.0, size=(320, 180))
    assert stats["frames"] == 4 and not stats["ghost"]


def _headless_python(code: str, **env) -> subprocess.CompletedProcess:
    """``python -c code`` without a display and with ``env`` (MUJOCO_GL unset unless given)."""
    e = {k: v for k, v in os.environ.items()
         if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL", "PYOPENGL_PLATFORM")}
    e.update(env)
    return subprocess.run([sys.executable, "-c", code], env=e, capture_output=True, text=True,
                          timeout=120)


def test_ensure_gl_backend_picks_egl_when_headless():
    p = _headless_python(
        "import os; from mujoco_rover import video; b = video.ensure_gl_backend(); "
        "import mujoco; print(b, os.environ['MUJOCO_GL'], mujoco.GLContext.__module__)")
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == ["egl", "egl", "mujoco.egl"]


def test_no_gl_context_is_a_one_line_error_naming_the_fix():
    # The user chose GLFW, which needs a display: no fallback behind the user's back.
    p = _headless_python(
        "import mujoco\nfrom mujoco_rover import video\n"
        "try:\n    video.ensure_gl_backend()\nexcept video.VideoError as e:\n"
        "    print(repr(str(e)))\n", MUJOCO_GL="glfw")
    assert p.returncode == 0, p.stderr
    msg = eval(p.stdout.strip())
    assert "\n" not in msg and msg.endswith(video.GL_FIX), msg


def test_chart_uses_the_detectors_filter():
    """The chart's smoothed residuals are the detector's trailing mean (one filter, one home)."""
    from analytic_model import evaluation
    assert video.trailing_mean is evaluation.trailing_mean


@pytest.fixture(scope="module")
def diagnosed_dir(tmp_path_factory):
    """The issue's case, shortened: -1 V on the left motors at 4 s of 12 s, with the real
    diagnosis.json (the alarm at 5.49 s comes from r_y.u, which the chart once lacked)."""
    sc = scenario.bundled("paper-input-fault").replace(
        duration_s=12.0, faults=(FaultSpec("input.left", -1.0, 4.0),))
    d = tmp_path_factory.mktemp("diagnosed")
    output.write_run(runner.run(sc), d, plots=False)
    return d


@pytest.fixture(scope="module")
def diagnosed_run(diagnosed_dir):
    return video._load_run(diagnosed_dir)


#: The chart's size in a 640x360 frame (the issue's size).
CHART_640 = (640 - 2 * int(round(0.5 * video.VIEW_SHARE * 640)), 360)


def _pure_red(img: np.ndarray) -> int:
    """Pixels of exactly the alarm's colour (255, 0, 0): only the alarm line and its label are
    drawn in it (the traces are matplotlib's C0-C3, the onset orange, the cursor grey)."""
    return int(((img[..., 0] == 255) & (img[..., 1] == 0) & (img[..., 2] == 0)).sum())


def test_chart_draws_every_fired_residual(diagnosed_run):
    run = diagnosed_run
    assert run.alarm_s is not None and "r_y.u" in run.fired
    chart = video._Chart(run, *CHART_640)
    # Every residual that fired is on the chart (and so is every one the detector watches).
    from analytic_model import evaluation
    assert set(run.fired) <= set(chart.drawn)
    assert set(chart.drawn) == set(evaluation.RESIDUALS)
    # ... each with an event (its marker and name) at its firing time, and the alarm's.
    times = [e[0] for e in chart.events]
    for n, f in run.fired.items():
        assert f in times, (n, f, times)
    assert run.alarm_s in times


def test_chart_draws_the_statistic_that_crosses_its_line_where_it_fired(diagnosed_run):
    """Issue 30: the chart's residual panels draw the statistic the detector tests (its CUSUM
    over its threshold: the line at 1), read from the detector itself; each trace first
    crosses the line at the residual's fired_s in diagnosis.json, a residual that never fired
    stays under it, and the input residuals are drawn in volts beside them."""
    run = diagnosed_run
    assert run.stages is not None
    chart = video._Chart(run, *CHART_640)
    t = run.cols["t"]
    for n, y in chart.values.items():
        over = np.flatnonzero(y > chart.stat_line)
        first = None if not len(over) else round(float(t[over[0]]), 9)
        assert first == run.fired.get(n), (n, first, run.fired.get(n))
    assert len(run.fired) >= 2                      # the check above is not empty
    titles = [ax.get_title(loc="left") for ax in chart.axes]
    assert titles[0] == "input (V)" and all("CUSUM / threshold" in x for x in titles[1:]), titles


@pytest.mark.parametrize("faults", [("input.left=-1@4",), ("sensor.x=-1@6",), ()],
                         ids=["input", "sensor", "fault-free"])
def test_chart_statistics_cross_where_they_fired_with_default_sensors(tmp_path, faults):
    """Issue 30's cases with the default sensors: on the chart each residual's statistic first
    crosses its line at its fired_s (a fault-free run: never), as in the figures."""
    from mujoco_rover.faults import parse_fault_spec
    sc = _scenario(tuple(parse_fault_spec(f) for f in faults), duration_s=12.0).replace(
        noise="default")
    diag = output.write_run(runner.run(sc), tmp_path, plots=False)
    run = video._load_run(tmp_path)
    chart = video._Chart(run, *CHART_640)
    t = run.cols["t"]
    for n, y in chart.values.items():
        over = np.flatnonzero(y > chart.stat_line)
        got = None if not len(over) else round(float(t[over[0]]), 9)
        assert got == diag["residuals"][n]["fired_s"], (n, got)
    assert bool(run.fired) == bool(faults) == diag["alarm"]["raised"]


def test_chart_of_another_rover_reads_its_own_calibration(tmp_path):
    """A 4WD3 run folder: the chart's statistics are those its diagnosis was decided on (the
    rover's own calibration; under the Jackal's the firing times differ, measured), so loading
    it raises nothing and each drawn trace crosses its line at its fired_s."""
    sc = _scenario((FaultSpec("input.left", -1.0, 4.0),), duration_s=12.0).replace(
        rover="4wd3", noise="default")
    output.write_run(runner.run(sc), tmp_path, plots=False)
    run = video._load_run(tmp_path)
    chart = video._Chart(run, *CHART_640)
    t = run.cols["t"]
    for n, y in chart.values.items():
        over = np.flatnonzero(y > chart.stat_line)
        assert (None if not len(over) else round(float(t[over[0]]), 9)) == run.fired.get(n), n
    assert run.fired


@pytest.mark.parametrize("faults", [
    # a later fault, after the first finding: the input fault's alarm at 5.05 s is a held
    # residual's, so its window counts judged time across the serpentine's held turn
    # (7.8-11.1 s); the second fault's r_y.x fires at 11.12 s, after the 3 s of the pose
    # residuals' own clock, so it starts the later watch instead of joining the signature
    ("input.left=-1@4", "sensor.x=-1@11"),
    ("sensor.y:dropout@7",)])                    # a sensor that stops
def test_chart_draws_the_later_watch_and_the_dropout_it_decided_on(tmp_path, faults):
    """The chart shows the other statistics the verdict read, over their lines at 1: a later
    watch's CUSUM (after a finding) first crosses at ``isolation.later``'s alarm, and a channel
    that stopped crosses its dropout persistence at the alarm, where its square is drawn."""
    from mujoco_rover.faults import parse_fault_spec
    sc = _scenario(tuple(parse_fault_spec(f) for f in faults), duration_s=16.0).replace(
        noise="default")
    diag = output.write_run(runner.run(sc), tmp_path, plots=False)
    run = video._load_run(tmp_path)
    chart = video._Chart(run, *CHART_640)
    t = run.cols["t"]

    def first(y, k0=0):
        over = np.flatnonzero(y[k0:] >= chart.stat_line) if y is not None else []
        return None if not len(over) else round(float(t[k0 + over[0]]), 9)
    later = diag["isolation"]["later"]
    if len(faults) == 2:
        assert later and later[0]["alarm_s"] is not None and not chart.missing_values
        firsts = [first(yl, k0) for n in later[0]["watched"]
                  for k0, yl in chart.later_values[n]]
        assert min(f for f in firsts if f is not None) == later[0]["alarm_s"], firsts
    else:
        (f,) = [f for f in diag["diagnosis"] if f["kind"] == "dropout"]
        assert set(chart.missing_values) == {f["residual"]} and not chart.later_values
        assert first(chart.missing_values[f["residual"]]) == f["detected_s"] == run.alarm_s
        assert run.alarm_s in [e[0] for e in chart.events]
        # and the run renders: the sensed pose is NaN from the stop, its marker not drawn
        assert not np.isfinite(run.cols["y.y"]).all()
        info = video.render_video(tmp_path, tmp_path / "video.mp4", fps=2.0, size=SIZE)
        assert info["frames"] == 32 and (tmp_path / "video.mp4").stat().st_size > 1000, info


def test_a_diagnosis_the_residuals_do_not_give_is_one_line(diagnosed_dir, tmp_path):
    """A diagnosis.json whose firing time its residuals do not reproduce (edited, or of another
    run) is one VideoError line, not a chart of a decision the detector did not take."""
    import shutil
    d = tmp_path / "edited"
    shutil.copytree(diagnosed_dir, d)
    doc = json.loads((d / "diagnosis.json").read_text())
    fired = next(n for n, v in doc["residuals"].items() if v["fired_s"] is not None)
    doc["residuals"][fired]["fired_s"] += 1.0
    (d / "diagnosis.json").write_text(json.dumps(doc))
    with pytest.raises(video.VideoError) as e:
        video._load_run(d)
    msg = str(e.value)
    assert "\n" not in msg and fired in msg and "not this run's" in msg, msg


def test_chart_shows_nothing_after_the_cursor(diagnosed_run):
    run = diagnosed_run
    chart = video._Chart(run, *CHART_640)
    out = np.zeros((CHART_640[1], CHART_640[0], 3), np.uint8)
    cw = chart.cursor_px
    for t in (1.0, run.alarm_s - 0.3, run.alarm_s - 0.01):     # all before the alarm
        chart.paint(out, t)
        xc = chart.cursor_x(t)
        # No alarm mark: not one pixel of its colour, and no later event (firing, alarm) drawn.
        assert _pure_red(out) == 0, t
        assert all(e <= t for e in chart.shown_events(t)) and run.alarm_s not in chart.shown_events(t)
        # Right of the cursor: the bare frame (axes, thresholds, legends), no trace ...
        np.testing.assert_array_equal(out[:, xc + cw:], chart.base[:, xc + cw:])
        # ... where the traces are drawn (so the check is not empty) ...
        assert (chart.full[:, xc + cw:] != chart.base[:, xc + cw:]).any()
        # ... and left of it the traces up to the cursor, and the events already happened.
        left = out[:, :xc - cw]
        shown = chart.full[:, :xc - cw].copy()
        for when, rr, cc, px in chart.events:
            if when <= t:
                keep = cc < xc - cw
                shown[rr[keep], cc[keep]] = px[keep]
        np.testing.assert_array_equal(left, shown)
    # From the alarm on, its event is drawn (at the alarm instant the cursor covers it); a
    # second later the line (through the panels: more than half the chart's height, at least
    # one pure column) and the ALARM label show.
    assert run.alarm_s in chart.shown_events(run.alarm_s)
    chart.paint(out, run.alarm_s + 1.0)
    assert _pure_red(out) > 0.5 * CHART_640[1]


def test_chart_text_scales_with_the_frame(diagnosed_run):
    """Text at least 8 px high at 360 rows (the issue measured ~5 px), twice that at 720."""
    sizes = {}
    for h in (360, 720):
        chart = video._Chart(diagnosed_run, 2 * int(round(0.19 * h * 16 / 9)), h)
        texts = [a for a in chart.fig.findobj(lambda a: hasattr(a, "get_fontsize"))
                 if a.get_visible() and a.get_text()]
        sizes[h] = min(a.get_fontsize() for a in texts)   # points at 72 dpi: pixels
        assert chart.fig.dpi == 72.0
    assert sizes[360] >= 8.0, sizes
    assert sizes[720] >= 1.9 * sizes[360], sizes


# ----------------------------------------------------------------------------------------------
# Issue 28: the package, the chart's text, the run line, the model out of the view.

def test_video_is_a_package_whose_modules_import_no_cycle():
    """mujoco_rover.video is a package (GL back end, reader, scene, chart, writer); no module
    imports one that imports it back; the names the command line, the tests and the benchmarks
    use are still the package's."""
    import ast
    pkg = Path(video.__file__)
    assert pkg.name == "__init__.py"
    mods = {p.stem: p for p in pkg.parent.glob("*.py") if p.stem != "__init__"}
    assert {"gl", "reader", "scene", "chart", "writer"} <= set(mods)
    deps = {}
    for name, path in mods.items():
        deps[name] = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 1:
                deps[name] |= {node.module} if node.module else {a.name for a in node.names}
        assert deps[name] <= set(mods), (name, deps[name])

    def reaches(a, b, seen=()):
        return any(d == b or (d not in seen and reaches(d, b, seen + (d,))) for d in deps[a])
    assert not [m for m in mods if reaches(m, m)], deps
    for n in ("VideoError", "GL_FIX", "ensure_gl_backend", "render_video", "frame_ticks",
              "_check_args", "_load_run", "read_run", "_Chart", "_View3D", "VIEW_SHARE",
              "_Run", "_fault_label", "_fault_active", "trailing_mean"):
        assert hasattr(video, n), n
    # the folder is read in one function (the one to switch to mujoco_rover.folders)
    from mujoco_rover.video import writer
    assert writer.read_run is video.read_run is video._load_run


def _chart_sizes():
    return [(w - 2 * int(round(0.5 * video.VIEW_SHARE * w)), h) for w, h in ((640, 360),
                                                                             (1280, 720))]


def _chart_texts(chart):
    from matplotlib.text import Text
    ticks = {id(t) for ax in chart.fig.axes for t in ax.get_xticklabels() + ax.get_yticklabels()}
    return [a for a in chart.fig.findobj(Text) if a.get_text().strip() and id(a) not in ticks]


@pytest.mark.parametrize("size", _chart_sizes())
def test_chart_title_and_key_fit_the_frame(diagnosed_run, size):
    """The chart's title and key line (once cut at both edges at 640x360 and 1280x720) and every
    text fit in the chart's width and height."""
    chart = video._Chart(diagnosed_run, *size)
    renderer = chart.fig.canvas.get_renderer()
    texts = _chart_texts(chart)
    assert any("onset" in t.get_text() and "alarm" in t.get_text() for t in texts)
    for a in texts:
        e = a.get_window_extent(renderer)
        assert e.x0 >= -0.5 and e.x1 <= size[0] + 0.5, (a.get_text(), e.x0, e.x1, size)
        assert e.y0 >= -0.5 and e.y1 <= size[1] + 0.5, (a.get_text(), e.y0, e.y1, size)
    # ... and the title's lines stay above the first panel's title
    title = chart.fig._suptitle.get_window_extent(renderer)
    assert title.y0 >= chart.axes[0].title.get_window_extent(renderer).y1


@pytest.mark.parametrize("size", _chart_sizes())
def test_chart_labels_clear_the_cursor_the_lines_and_each_other(diagnosed_run, size):
    run = diagnosed_run
    chart = video._Chart(run, *size)
    texts = [text for _, text, _ in chart.labels]
    assert "ALARM" in texts and set(run.fired) <= set(texts)
    kinds = [b[0] for b in chart.bands]
    assert kinds.count("alarm") == 1 and kinds.count("onset") == len(run.faults)
    boxes = [box for _, _, box in chart.labels]
    for when, text, (x0, y0, x1, y1) in chart.labels:
        # drawn at its time left of the cursor: the cursor, moving right, never crosses it
        assert x1 <= chart.cursor_x(when) - chart.cursor_px, (text, x1, chart.cursor_x(when))
        for kind, t_line, b0, b1 in chart.bands:       # clear of the onset and alarm lines
            assert x1 <= b0 or x0 >= b1, (text, (x0, x1), kind, (b0, b1))
        assert 0 <= x0 and x1 <= size[0] and 0 <= y0 and y1 <= size[1], text
    for i, a in enumerate(boxes):                      # and of each other
        for b in boxes[i + 1:]:
            assert a[2] <= b[0] or b[2] <= a[0] or a[3] <= b[1] or b[3] <= a[1], (a, b)
    # painted: from its time on, a label's pixels are in the frame, and the cursor's are not
    # on them
    out = np.zeros((size[1], size[0], 3), np.uint8)
    t = run.duration_s - 0.5
    chart.paint(out, t)
    xc = chart.cursor_x(t)
    for _, text, (x0, y0, x1, y1) in chart.labels:
        assert x1 < xc - chart.cursor_px


def _ghost_run(d: Path, offset_m: float) -> Path:
    """_fake_run with an open-loop model ``offset_m`` to the rover's left (+Y)."""
    _fake_run(d)
    ts = d / "timeseries.csv"
    lines = ts.read_text().splitlines()
    header = lines[0].split(",")
    ix, iy, ip = (header.index(c) for c in ("x.x", "x.y", "x.psi"))
    rows = [lines[0] + ",yhat_ol.x,yhat_ol.y,yhat_ol.psi"]
    for ln in lines[1:]:
        v = ln.split(",")
        rows.append(ln + f",{v[ix]},{float(v[iy]) + offset_m:.10g},{v[ip]}")
    ts.write_text("\n".join(rows) + "\n")
    return d


def test_model_out_of_the_view_gets_an_edge_marker_with_its_distance(tmp_path):
    size = (320, 180)
    near = video.read_run(_ghost_run(tmp_path / "near", 1.5))
    far = video.read_run(_ghost_run(tmp_path / "far", 30.0))
    from mujoco_rover.video import scene
    for run, offset in ((near, 1.5), (far, 30.0)):
        view = video._View3D(run, *size, ghost=True)
        try:
            k = 100
            frame = view.render(k, k * run.dt).copy()
            ghost = (run.cols["yhat_ol.x"][k], run.cols["yhat_ol.y"][k], view.z0)
            col, row, depth = view.project(ghost)
            if offset < video.GHOST_FIT_M:
                # in the view: no marker, and the projection is where the ghost is drawn
                assert view.marker is None
                assert 0 <= col < size[0] and 0 <= row < size[1] and depth > 0
                cyan = _masks(frame, width=size[0])["cyan"]
                cx, cy = _centroid(cyan)
                assert math.hypot(cx - col, cy - row) < 0.5 * math.sqrt(cyan.sum()), (
                    (cx, cy), (col, row))
            else:
                mk = view.marker
                assert mk is not None and not (0 <= col < size[0] and 0 <= row < size[1])
                assert mk["text"] == f"model {offset:.1f} m"
                # inside the frame, towards its edge on the way from the centre to the model
                # (clear of the text overlays), pointing at it
                x, y = mk["x"], mk["y"]
                assert 0 < x < size[0] and 0 < y < size[1]
                c = np.array([0.5 * size[0], 0.5 * size[1]])
                to_model, to_mark = np.array([col, row]) - c, np.array([x, y]) - c
                u = np.array([mk["ux"], mk["uy"]])
                assert np.dot(to_model, u) > 0.99 * np.linalg.norm(to_model)
                assert np.dot(to_mark, u) > 0.99 * np.linalg.norm(to_mark)
                assert 0.3 * min(c) < np.linalg.norm(to_mark) < np.linalg.norm(to_model)
                # painted: the arrowhead's colour at its centre
                px = frame[int(round(y)), int(round(x))]
                assert tuple(px) == scene.MARKER_RGB, px
        finally:
            view.close()


def test_run_line_says_simulation_and_render_wall_times_apart(capsys, tmp_path):
    import time as _time
    from mujoco_rover.cli import main
    t0 = _time.perf_counter()
    assert main(["run", "--duration", "1", "--no-plots", "--video", "--size", "160x90",
                 "--fps", "2", "--out", str(tmp_path / "r")]) == 0
    elapsed = _time.perf_counter() - t0
    lines = capsys.readouterr().out.splitlines()
    m = re.search(r": 1 s simulated in ([\d.]+) s wall, video rendered in ([\d.]+) s wall; ",
                  lines[0])
    assert m, lines[0]
    sim, render = float(m[1]), float(m[2])
    (vline,) = [ln for ln in lines if ln.startswith("video: ")]
    assert f"in {render:.1f} s" in vline or abs(
        float(re.search(r"in ([\d.]+) s", vline)[1]) - render) <= 0.051, (vline, render)
    assert render > 0 and sim > 0 and sim + render <= elapsed + 0.01, (sim, render, elapsed)
