"""The video's FDIR mode banner (issue 31): at each frame the mode in force, from the run
folder's ``fdir.mode`` column and the details of diagnosis.json ``responses``; a run without
FDIR shows none and renders exactly as without the banner code. And FDIR's estimated pose
(the ``nav.*`` columns) beside the sensed and true ones where it replaces a sensor.

The FDIR runs are made here by ``mujoco-rover run --fdir`` (20 s, a dropout and an open motor,
both answered within a second); the slower responses (an offset is decided about 20 s after
its onset, docs/fdir.md) and the hold are checked on hand-made run folders.
"""

from __future__ import annotations

from mujoco_rover import video

video.ensure_gl_backend()  # before anything imports mujoco

import json  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from analytic_model.fdir import MODE_CODES  # noqa: E402
from mujoco_rover.cli import main  # noqa: E402
from mujoco_rover.video import reader, scene  # noqa: E402

SIZE = (640, 360)        # the size docs/figures.md promises the banner is readable at
W3 = 2 * int(round(0.5 * video.VIEW_SHARE * SIZE[0]))


def _fdir_run(d: Path, fault: str, fdir: bool = True) -> Path:
    args = ["run", "paper-nominal", "--duration", "20", "--fault", fault, "--no-plots",
            "--quiet", "--out", str(d)]
    assert main(args + (["--fdir"] if fdir else [])) == 0
    return d


@pytest.fixture(scope="module")
def dropout_dir(tmp_path_factory):
    return _fdir_run(tmp_path_factory.mktemp("drop") / "r", "sensor.x:dropout@6,until=12")


def _at(run, t: float) -> str | None:
    """The banner of the frame that shows time ``t`` (the writer's tick of that time)."""
    k = int(np.floor(t / run.dt + 1e-9))
    return reader.mode_banner(run, k, t)


def _responses(d: Path) -> list[dict]:
    return json.loads((d / "diagnosis.json").read_text())["responses"]


def test_dropout_banner_is_nominal_then_dead_reckoning_then_nominal(dropout_dir):
    run = video.read_run(dropout_dir)
    recs = _responses(dropout_dir)
    assert [r["response"] for r in recs] == ["exclude", "restore"], recs
    t_ex, t_back = recs[0]["t_s"], recs[1]["t_s"]
    assert 6.0 < t_ex < t_back
    assert _at(run, 1.0) == "NOMINAL"
    assert _at(run, t_ex - 2 * run.dt) == "NOMINAL"         # before the response
    assert _at(run, t_ex + run.dt) == "DEAD RECKONING x"
    assert _at(run, 0.5 * (t_ex + t_back)) == "DEAD RECKONING x"
    assert _at(run, t_back + 2 * run.dt) == "NOMINAL"        # restored
    assert _at(run, 19.9) == "NOMINAL"


def test_open_motor_banner_is_reallocating_that_motor(tmp_path):
    d = _fdir_run(tmp_path / "r", "motor.fl:open@6")
    run = video.read_run(d)
    (rec,) = _responses(d)
    assert rec["response"] == "reallocate"
    assert _at(run, rec["t_s"] - 2 * run.dt) == "NOMINAL"
    assert _at(run, rec["t_s"] + run.dt) == "REALLOCATING motor.fl"
    assert _at(run, 19.9) == "REALLOCATING motor.fl"


def _hand_run(d: Path, modes: list[tuple[float, str]], responses: list[dict]) -> Path:
    """A 10 s straight-line run folder by hand with an ``fdir.mode`` column that switches to
    each ``(time, mode)`` of ``modes`` and the given diagnosis.json ``responses``."""
    d.mkdir(parents=True, exist_ok=True)
    ticks, dt = 1000, 0.01
    cols = ["t"] + [f"{p}.{c}" for p in ("x", "y") for c in ("u", "v", "r", "x", "y", "psi")]
    t = np.arange(ticks) * dt
    table = np.zeros((ticks, len(cols) + 1))
    table[:, 0] = t
    for i, c in enumerate(cols):
        if c.endswith(".x"):
            table[:, i] = 0.5 * t
    for t0, m in modes:
        table[t >= t0 - 1e-9, -1] = MODE_CODES.get(m, -1 if m == "bad" else 0)
    with open(d / "timeseries.csv", "w") as fh:
        fh.write(",".join(cols + ["fdir.mode"]) + "\n")
        np.savetxt(fh, table, fmt="%.10g", delimiter=",")
    (d / "summary.json").write_text(json.dumps({
        "ticks": ticks, "control_period_s": dt,
        "scenario": {"name": "hand", "waypoints": [[6.0, 0.0]], "faults": []}}))
    (d / "diagnosis.json").write_text(json.dumps({"responses": responses}))
    return d


def test_banner_says_power_cut_where_the_motor_power_is_off(tmp_path):
    d = _hand_run(tmp_path / "h", [(8.0, "hold")], [_rec(8.0, "hold", None)])
    lines = (d / "timeseries.csv").read_text().splitlines()
    head = lines[0].split(",")
    rows = [line.split(",") for line in lines[1:]]
    # u.motor_power before fdir.mode (mujoco_rover.runner.FDIR_COLUMNS): cut from 8.5 s on
    out = [",".join(head[:-1] + ["u.motor_power", head[-1]])]
    for r in rows:
        out.append(",".join(r[:-1] + ["0" if float(r[0]) >= 8.5 - 1e-9 else "1", r[-1]]))
    (d / "timeseries.csv").write_text("\n".join(out) + "\n")
    run = video.read_run(d)
    assert _at(run, 8.2) == "SAFE STOP"
    assert _at(run, 9.0) == "SAFE STOP, POWER CUT"
    assert _at(run, 5.0) == "NOMINAL"
    # the park's cut (mission complete with a compensation): the detail no longer acts
    d = _hand_run(tmp_path / "p", [(2.0, "compensate")],
                  [_rec(2.0, "compensate", "input.right", estimate=-1.046)])
    lines = (d / "timeseries.csv").read_text().splitlines()
    out = [lines[0].rsplit(",", 1)[0] + ",u.motor_power,fdir.mode"]
    for line in lines[1:]:
        a, b = line.rsplit(",", 1)
        out.append(f"{a},{0 if float(a.split(',')[0]) >= 9.0 - 1e-9 else 1},{b}")
    (d / "timeseries.csv").write_text("\n".join(out) + "\n")
    run = video.read_run(d)
    assert _at(run, 8.5) == "COMPENSATING input.right -1.05 V"
    assert _at(run, 9.5) == "POWER CUT"


def _rec(t, name, loc, estimate=None, magnitude=None):
    return {"t_s": t, "response": name, "estimate": estimate,
            "finding": {"location": loc, "kind": "offset", "onset_s": 1.0,
                        "magnitude": magnitude, "decided_s": t}}


def test_banner_texts_of_every_mode(tmp_path):
    recs = [_rec(2.0, "compensate", "input.left", estimate=-1.046),
            _rec(4.0, "correct", "sensor.x", estimate=0.4995),
            _rec(6.0, "correct", "sensor.psi", estimate=-0.1),
            _rec(8.0, "hold", None)]
    recs[-1]["finding"] = None       # a hold FDIR decided itself
    run = video.read_run(_hand_run(tmp_path / "h", [(2.0, "compensate"), (4.0, "correct"),
                                                    (8.0, "hold")], recs))
    assert _at(run, 1.99) == "NOMINAL"
    assert _at(run, 2.0) == "COMPENSATING input.left -1.05 V"
    # the highest mode in force is shown (correct over compensate), the latest of its records
    assert _at(run, 5.0) == "CORRECTING sensor.x +0.50 m"
    assert _at(run, 7.0) == "CORRECTING sensor.psi -0.10 rad"
    assert _at(run, 9.0) == "SAFE STOP"


def test_banner_falls_back_to_the_findings_magnitude_and_reads_no_future_record(tmp_path):
    recs = [_rec(2.0, "compensate", "input.right", magnitude=0.8),
            _rec(5.0, "compensate", "input.left", estimate=-0.5)]
    run = video.read_run(_hand_run(tmp_path / "h", [(2.0, "compensate")], recs))
    assert _at(run, 3.0) == "COMPENSATING input.right +0.80 V"
    assert _at(run, 4.9) == "COMPENSATING input.right +0.80 V"   # the 5 s record not yet
    assert _at(run, 5.0) == "COMPENSATING input.left -0.50 V"


def test_a_mode_code_no_mode_has_is_one_line(tmp_path):
    d = _hand_run(tmp_path / "h", [(2.0, "bad")], [])
    with pytest.raises(video.VideoError) as e:
        video.read_run(d)
    msg = str(e.value)
    assert "fdir.mode" in msg and "-1" in msg and "\n" not in msg


def test_run_without_fdir_has_no_banner(tmp_path):
    run = video.read_run(_fdir_run(tmp_path / "r", "motor.fl:open@6", fdir=False))
    assert "fdir.mode" not in run.cols
    assert all(_at(run, t) is None for t in (1.0, 10.0, 19.9))


def _frames(run, ticks, monkeypatch=None, disable=False) -> list[bytes]:
    if disable:
        monkeypatch.setattr(scene, "mode_banner", lambda *a: None)
    view = video._View3D(run, W3, SIZE[1], ghost=run.has(video.GHOST_COLUMNS))
    try:
        return [view.render(int(k), k * run.dt).tobytes() for k in ticks]
    finally:
        view.close()
        if disable:
            monkeypatch.undo()


@pytest.mark.slow
def test_non_fdir_frames_are_unchanged_and_fdir_frames_carry_the_banner(
        tmp_path, dropout_dir, monkeypatch):
    plain = video.read_run(_fdir_run(tmp_path / "plain", "sensor.x:dropout@6,until=12",
                                     fdir=False))
    ticks = (100, 900, 1500)      # 1 s; during the dropout; after it
    # a run without FDIR: the same bytes with the banner code as without it
    assert _frames(plain, ticks) == _frames(plain, ticks, monkeypatch, disable=True)
    # an FDIR run: every frame differs there (NOMINAL and DEAD RECKONING are drawn), so the
    # comparison above would see a banner
    fd = video.read_run(dropout_dir)
    with_b, without = _frames(fd, ticks), _frames(fd, ticks, monkeypatch, disable=True)
    assert all(a != b for a, b in zip(with_b, without))


@pytest.mark.slow
def test_banner_fits_the_3d_view_at_640x360(dropout_dir):
    run = video.read_run(dropout_dir)
    view = video._View3D(run, W3, SIZE[1], ghost=True)
    try:
        view.render(900, 9.0)
        # the longest banner the modes give, on the overlay with the time and a fault line
        for text in ("COMPENSATING input.right -1.05 V", "CORRECTING sensor.psi -0.10 rad",
                     "DEAD RECKONING psi"):
            x0, _, x1, _ = view._text_box(["time", "FDIR", "fault"],
                                          ["  9.00 s", text, "sensor.x:dropout@6"], top=True)
            assert x1 - x0 < W3, (text, x1, W3)
        assert view.mjr.charHeight >= 9       # no smaller than the chart's 9 px floor (figures.md)
    finally:
        view.close()


def test_the_overlay_names_a_finding_once_decided_and_a_dropout_by_its_kind():
    """The 3D view's "isolated" lines show what the rover knew at the frame's time: a finding
    from its decided_s (not from the alarm before it), sized, or by its kind where it has no
    size (a dropout's magnitude is null)."""
    from mujoco_rover.video.scene import finding_lines
    offset = {"location": "input.left", "kind": "offset", "magnitude": -1.05, "onset_s": 30.0,
              "detected_s": 30.5, "decided_s": 50.0}
    drop = {"location": "sensor.x", "kind": "dropout", "magnitude": None, "onset_s": 6.0,
            "detected_s": 6.2, "decided_s": 6.2}
    assert finding_lines([offset], 30.5, 40.0) == []          # alarmed, not yet decided
    assert finding_lines([offset], 30.5, 50.0) == ["input.left -1.05 from 30.00 s"]
    assert finding_lines([drop], 6.2, 6.2) == ["sensor.x dropout from 6.00 s"]
    old = {k: v for k, v in offset.items() if k != "decided_s"}   # an older diagnosis.json
    assert finding_lines([old], 30.5, 30.5) == ["input.left -1.05 from 30.00 s"]


def test_estimated_pose_drawn_where_it_replaces_the_sensor(dropout_dir):
    """The nav.* columns hold the pose guidance read: the sensed one when nominal (not drawn),
    FDIR's dead-reckoned x while the dropout is excluded (drawn, the sensed x missing)."""
    from mujoco_rover.video.scene import estimate_shown
    run = video.read_run(dropout_dir)
    assert run.has(reader.NAV_COLUMNS)
    c = run.cols
    recs = _responses(dropout_dir)
    t_ex, t_back = recs[0]["t_s"], recs[1]["t_s"]

    def shown(t):
        k = int(np.floor(t / run.dt + 1e-9))
        return estimate_shown((c["y.x"][k], c["y.y"][k], c["y.psi"][k]),
                              (c["nav.x"][k], c["nav.y"][k], c["nav.psi"][k]))
    assert not shown(1.0) and not shown(19.9)                  # nominal: the sensed pose
    assert shown(0.5 * (t_ex + t_back))                        # dead reckoning x
    k = int(np.floor(0.5 * (t_ex + t_back) / run.dt))
    assert np.isnan(c["y.x"][k]) and abs(c["nav.x"][k] - c["x.x"][k]) < 0.5   # near the truth
    assert estimate_shown((0.0, 0.0, 0.0), (0.0, 0.0, 2 * np.pi)) is False    # wrapped heading
    assert estimate_shown((0.0, 0.0, 0.0), (0.3, 0.0, 0.0)) is True          # a correction
    plain = video.read_run(_fdir_run(dropout_dir.parent / "plain", "motor.fl:open@6",
                                     fdir=False))
    assert not plain.has(reader.NAV_COLUMNS)


@pytest.mark.slow
def test_estimated_pose_frames(dropout_dir, monkeypatch):
    """A frame during the exclusion draws the estimate (it differs from the same frame without
    it); a nominal frame is the same with and without the estimate code."""
    run = video.read_run(dropout_dir)
    ticks = (100, 900)           # 1 s, nominal; 9 s, dead reckoning x
    drawn = _frames(run, ticks)
    monkeypatch.setattr(scene, "estimate_shown", lambda *a: False)
    plain = _frames(run, ticks)
    monkeypatch.undo()
    assert drawn[0] == plain[0] and drawn[1] != plain[1]
