"""The maintained benchmarks, ``benchmarks/tools/``: each one's ``--quick`` mode runs and prints
what the full run prints, on fewer or shorter runs (seconds each). ``benchmarks/studies/``
holds one-off studies, which are not run here.

Most tools run in this process through ``main(argv)``; the two that start processes of their
own or set the OpenGL backend at import (``campaign_throughput``, ``video_chart``) run as a
subprocess, as a user runs them. Every path ``benchmarks/...py`` that the docs, the README and
the tests cite must exist.
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TOOLS = ROOT / "benchmarks" / "tools"
STUDIES = ROOT / "benchmarks" / "studies"

#: Per tool: the lines its --quick output must hold (regular expressions, one match each at
#: least), and whether it runs as a subprocess.
EXPECTED: dict[str, tuple[tuple[str, ...], bool]] = {
    "campaign_throughput": ((r"^2 runs, 10 s simulated",
                             r"^single-run pipeline, one process: +[\d.]+ sim s",
                             r"^campaign, 1 worker\(s\): +[\d.]+ sim s / wall s",
                             r"^driver peak RSS, +3 runs of 2 s: +[\d.]+ MiB"), True),
    "conditions_physics": ((r"^payload 4 kg: acceleration ratio [\d.]+, predicted [\d.]+",
                            r"^slope 4 deg: extra voltage [\d.]+ V, predicted [\d.]+ V",
                            r"^battery 10 V, 0\.01 ohm, asking 12 V at rest: limit"), False),
    "contact_law": ((r"^V_L +3\.0, V_R +3\.0 V: .*wheels in contact [\d.]+ of 4",
                     r"^Turning on the spot: Coulomb stick predicts",
                     r"^ +dV 0\.30 V per side: mean yaw rate"), False),
    "datadriven_comparison": ((r"^quick: 2 faulty runs, 1 fault-free runs",
                               r"^\| combined \| \d+ \[\d+, \d+\] \| ",
                               r"^\| pca \| \d+ \[\d+, \d+\] \| [\d.]+ \[[\d.]+, [\d.]+\] \(\d+\) \| ",
                               r"^\| isolation-forest \| \d+ \["), False),
    "decided_cut": ((r"^random-110 +none +sensor\.u=0\.2@30 +sensor\.u unknown detected [\d.]+ "
                     r"decided [\d.]+ cut at decided same",
                     r"^none: 3 runs, 3 findings; reproduced by the cut at decided_s 3/3",
                     r"dropouts alarmed 1/1"), False),
    "detector_campaigns": ((r"^none: 1 fault-free runs", r"^none: 2 faulty runs: correct \d+",
                            r"size class 2 "), False),
    "encoder_held_out": ((r"^random-110 +none +fault-free +change",
                          r"^random-110 +none +motor\.fl:gain=0\.5@30 +change",
                          r"^tests: front-rear shift 0\.0\d+ \(H1", r"^wheel:radius +none +1 "), False),
    "mission_baseline": ((r"^routes: 1 held-out \(validation-slalom-3101\), default noise",
                          r"^3 runs in \d+ s CPU",
                          r"^fault-free: 1 runs, completed \d/1, cross-track RMS median [\d.]+ m",
                          r"^input offset +1 +\d/1 .* [\d.]+x +[\d.]+x",
                          r"^sensor dropout +1 +\d/1 .* [\d.]+x +[\d.]+x",
                          r"^median over 2 kinds: after-fault RMS / fault-free same window "
                          r"[\d.]+x"), False),
    "motor_isolation": ((r"^field: fault-free 1 runs",
                         r"^field motor:gain: named 1/1 .*; with the kind 1/1",
                         r"^field all motor faults: named \d+/1",
                         r"^motors\.isolate, 20 s serpentine, field: [\d.]+ ms, [\d.]+ us per tick"),
                        False),
    "onboard_stream": ((r"^kernels (compiled \(numba\)|run by CPython); their first call \d+ ms",
                        r"^residuals \(OnboardFDI\.step\): \d+ us per tick",
                        r"^before the alarm: \d+ us per tick \(p99 \d+\); the object less its "
                        r"residuals \d+ us inside a frame",
                        r"^of a block end, the currents' block test \(motors\.AlarmStream\.block\) "
                        r"\d+ us",
                        r"^after the alarm: \d+ us per tick over \d+ ticks; \d+ evaluations",
                        r"^verdict at the end equals diagnosis\.json: yes"), False),
    "fdir_cost": ((r"^bare run: \d+ us per tick",
                   r"^onboard stream in the loop: \d+ us per tick \([\d.]+x bare\)",
                   r"^fdir in the loop: \d+ us per tick \([\d.]+x bare, [\d.]+x the stream"),
                  False),
    "fdir_held_out_score": ((r"^\| motor\.fl:open \| \d/2 / \d/2 \| [\d.]+ / [\d.]+ \| ",
                             r"^\| sensor\.x:offset \| \d/2 / \d/2 \| [\d.]+ / [\d.]+ \| ",
                             r"^FDIR: \d/4 faulty runs completed .*; 2 fault-free runs with FDIR",
                             r"^pooled FDIR: \d/4 completed .*median [\d.]+x, p95 [\d.]+x",
                             r"^completion >= 95% per fault: ",
                             r"^\| motor\.fl \| [\d.]+ / [\d.]+ \| (yes|no) \|",
                             r"^better than without FDIR for every fault location: "), False),
    "fdir_safe_stop": ((r"^fault +route +seed decided_s safe_stop_s",
                        r"^motor\.rl:resistance=2 +random-125 +3211 +[\d.]+ +[\d.]+ +[\d.]+ ",
                        r"^sensor\.x\+y:dropout +random-125 +3211 +[\d.]+ +[\d.]+ +[\d.]+ ",
                        r"^2 runs in \d+ s CPU: safe stop within 5 s of the finding in "
                        r"\d/2"), False),
    "fdi_sweep": ((r"^sensor\.x [\d.]+: -[\d.]+: .+; \+[\d.]+: .+$",), False),
    "genisa_noise": ((r"^== default ", r"GENISA with the filter converged on [\d.]+ %",
                      r"^  input\.left=-1@30 \(target filter\): step of r_u\.left",
                      r"^  one-pass FDI \(target filter\): \d+ ms per 45 s"), False),
    "genisa_options": ((r"^3499 steps", r"^batch, jacobian=fd-once: [\d.]+ ms",
                        r"^streaming, plain Genisa, previous input.*not converged \d+"), False),
    "method_comparison": ((r"^paper-nominal +input\.left +-1\.00 \| forward: .* \| inverse: .* \| "
                           r"combined: ",
                           r"^paper-nominal +sensor\.x +\+1\.00 \| forward: "), False),
    "residual_numbers": ((r"^peak \|r_y\.x\| [\d.]+ m", r"^analytic plant: max",
                          r"^== GENISA", r"^paper-nominal: 3999 steps"), False),
    "score_cost": ((r"^paper-input-fault, 40 s +[\d.]+s +[\d.]+ms",), False),
    "several_faults": ((r"^random-110 +none +input\.\w+=-?1@30 \+ sensor\.\w+=",
                        r"^random-110 +none +sensor\.\w+=-?[\d.]+@30 \+ input\.",
                        r"^second fault 20 s after the first", r"^none +2 +\d+"), False),
    "traction_regimes": ((r"^model: gamma = [\d.]+", r"^ +3 -> 2\.5, dV 0 \| +[\d.]+ s",
                          r"^ +6 -> 5, dV 0 \| +[\d.]+ s"), False),
    "turn_mismatch": ((r"^families zigzag-tight, spin; seeds 3001 \(role: validation\)",
                       r"^2 runs, \d not finished",
                       r"^straight +[\d.]+ %( +[\d.]+/[\d.]+){5}",
                       r"^tight turn +[\d.]+ %( +[\d.]+/[\d.]+){5}",
                       r"^turn +[\d.]+ %( +[\d.]+/[\d.]+){5}",
                       r"^GENISA per class: straight [\d.]+ % saturated, [\d.]+ % not conv",
                       r"^per family, the turn row", r"^spin +[\d.]+ %"), False),
    "video_chart": ((r"^strip chart \d+x180: build [\d.]+ s CPU",
                     r"^render_video 320x180, 40 frames: [\d.]+ s wall"), True),
}


#: Tools that need a module of an optional extra (skipped without it): the data-driven
#: detectors' comparison trains isolation-forest (scikit-learn, extra [data]).
NEEDS: dict[str, str] = {"datadriven_comparison": "sklearn"}


def _tools() -> list[str]:
    return sorted(p.stem for p in TOOLS.glob("*.py"))


def test_every_tool_has_a_quick_check_and_only_tools_are_checked():
    assert _tools(), "no benchmarks/tools/*.py"
    assert sorted(EXPECTED) == _tools()
    for name in _tools():
        doc = (TOOLS / f"{name}.py").read_text()
        assert f"python benchmarks/tools/{name}.py" in doc, f"{name}: usage line"
        assert "--quick" in doc, f"{name}: --quick in its docstring"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"benchmark_tool_{name}", TOOLS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_tool_quick(name, capsys, tmp_path):
    patterns, subprocess_ = EXPECTED[name]
    if name in NEEDS:           # a tool of the optional extra [data]
        pytest.importorskip(NEEDS[name])
    if subprocess_:
        env = {**os.environ, "MUJOCO_GL": "egl"}
        p = subprocess.run([sys.executable, str(TOOLS / f"{name}.py"), "--quick"],
                           capture_output=True, text=True, cwd=tmp_path, env=env, timeout=300)
        assert p.returncode == 0, p.stderr[-3000:]
        out = p.stdout
    else:
        rc = _load(name).main(["--quick"])
        out = capsys.readouterr().out
        assert rc in (0, None)
    missing = [pat for pat in patterns if not re.search(pat, out, re.MULTILINE)]
    assert not missing, f"{name} --quick printed no line matching {missing}:\n{out}"


def test_a_tool_refuses_what_it_cannot_run(capsys):
    """The argument checks the quick modes rely on: detector_campaigns needs folders or --quick,
    fdi_sweep knows its locations."""
    with pytest.raises(SystemExit) as e:
        _load("detector_campaigns").main([])
    assert e.value.code == 2
    with pytest.raises(SystemExit) as e:
        _load("fdi_sweep").main(["sensor.q"])
    assert e.value.code == 2
    assert "sensor.q" in capsys.readouterr().err


def _cited() -> dict[str, list[str]]:
    files = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")),
             *sorted((ROOT / "tests").glob("*.py")), *sorted((ROOT / "benchmarks").rglob("*.py")),
             *sorted((ROOT / "mujoco_rover").rglob("*.py")),
             *sorted((ROOT / "analytic_model").rglob("*.py"))]
    out: dict[str, list[str]] = {}
    for f in files:
        for m in re.finditer(r"benchmarks/[\w/]+\.py", f.read_text()):
            out.setdefault(m.group(0), []).append(str(f.relative_to(ROOT)))
    return out


def test_every_cited_benchmark_exists():
    cited = _cited()
    assert any(c.startswith("benchmarks/tools/") for c in cited)
    missing = {c: sorted(set(w)) for c, w in cited.items() if not (ROOT / c).is_file()}
    assert not missing, missing
    # every script lives in tools/ or studies/, none at the top
    assert not list((ROOT / "benchmarks").glob("*.py"))
    assert STUDIES.is_dir() and list(STUDIES.glob("*.py"))


def test_detector_campaigns_reads_the_route_family_off_a_generated_route():
    """The per-family lines of turns-held-out(-faults) group runs by the generated route's
    family, validation or design seeds alike; a bundled or random route has none."""
    fam = _load("detector_campaigns").family
    assert fam("routes/validation-zigzag-tight-3101.toml") == "zigzag-tight"
    assert fam("routes/design-spin-2002.toml") == "spin"
    assert fam("routes/random-31.toml") is None and fam("paper-nominal") is None
