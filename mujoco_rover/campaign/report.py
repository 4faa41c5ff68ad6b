"""A campaign's ``report.md`` and its figures (issue 20, item 7), from the metrics and the rows.

Everything here reads :func:`mujoco_rover.campaign.metrics.compute_metrics`'s output and the
ledger's rows (classified by :mod:`.outcome`); nothing simulates, and nothing here imports
``metrics``. Figures (matplotlib, Agg backend, imported here only; written by
:func:`.files.save_figure`, whole and with the umask's mode):

- ``confusion-<method>.png``: the confusion matrix of each method (injected location against
  diagnosed outcome, counts; the colour is the share of the injected row, with its colour bar);
- ``detection_delay.png``: the distribution of the detection delay per location, one panel per
  method;
- ``detection_probability.png``: the share of runs detected and isolated correctly (the
  criterion of ``min_detectable``) against the signed fault magnitude, one panel per location in
  its unit (:data:`UNITS`), one line per method and sign: the minimum-detectable-fault curves;
- ``roc.png``: detection rate against false-alarm rate at every stored threshold scale, one
  curve per method.

Where methods share a point each keeps its own marker and line style (:data:`METHOD_STYLES`);
a location a method cannot isolate at all (``observable`` false in the metrics) is marked
:data:`NOT_OBSERVABLE` in its rows and panel; an interrupted ledger's report opens with the
number of runs not run yet.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Mapping

from .files import atomic, save_figure
from .outcome import correct as _correct
from .outcome import detected as _detected

REPORT_TITLE = "# Fault campaign"
FIXED_FIGURES: tuple[str, ...] = ("detection_delay.png", "detection_probability.png", "roc.png")

#: The columns of the metrics tables: (header, key in a group's metrics, formatter kind); one
#: table of detection and one of isolation, so that each fits a page.
DETECTION_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("faulty runs", "faulty_runs", "int"),
    ("fault-free runs", "nominal_runs", "int"),
    ("detected", "detection_rate", "pct"),
    ("missed", "missed_rate", "pct"),
    ("early alarm", "early_alarm_rate", "pct"),
    ("false alarm", "false_alarm_rate", "pct"),
    ("false alarms / h", "false_alarms_per_hour", "num"),
    ("delay median (s)", "detection_delay_s.median", "s"),
    ("delay p95 (s)", "detection_delay_s.p95", "s"),
)
ISOLATION_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("faulty runs", "faulty_runs", "int"),
    ("isolated right", "isolation_accuracy", "pct"),
    ("isolated wrong", "wrong_isolation_rate", "pct"),
    ("not isolated", "not_isolated_rate", "pct"),
    ("delay median (s)", "isolation_delay_s.median", "s"),
    ("delay p95 (s)", "isolation_delay_s.p95", "s"),
    ("onset error median (s)", "onset_error_s.median", "s"),
    ("size error median", "size_error_rel.median", "pct"),
    ("size error p95", "size_error_rel.p95", "pct"),
)
TABLE_COLUMNS = {"detection": DETECTION_COLUMNS, "isolation": ISOLATION_COLUMNS}
#: What the isolation table's delay is (the detection table's is the first alarm's).
ISOLATION_DELAY_NOTE = ("The isolation delay is the finding's `decided_s` (the last tick its "
                        "verdict read) minus the onset, over the correctly isolated runs; the "
                        "detection delay is the first alarm's.")
NONE = "-"


def confusion_figure(method: str) -> str:
    """The file name of a method's confusion matrix (the name made safe for a file)."""
    return f"confusion-{re.sub(r'[^A-Za-z0-9_.-]+', '_', method)}.png"


def figure_names(methods) -> list[str]:
    """Every figure :func:`write_report` writes for these methods."""
    return [confusion_figure(m) for m in methods] + list(FIXED_FIGURES)


def _get(group: Mapping, key: str):
    v = group
    for part in key.split("."):
        v = v.get(part) if isinstance(v, Mapping) else None
    return v


def fmt(v, kind: str) -> str:
    """A table cell: ``pct`` as a percentage with one decimal, ``s`` and ``num`` with two
    decimals, ``m`` with three (millimetres), ``int`` as is; null as ``-``."""
    if v is None:
        return NONE
    if kind == "pct":
        return f"{100 * v:.1f} %"
    if kind in ("s", "num"):
        return f"{v:.2f}"
    if kind == "m":
        return f"{v:.3f}"
    return str(v)


def _table(header0: str, rows: list[tuple[str, Mapping]],
           columns: tuple[tuple[str, str, str], ...]) -> list[str]:
    lines = ["| " + " | ".join([header0] + [h for h, _, _ in columns]) + " |",
             "|" + "---|" * (len(columns) + 1)]
    for name, g in rows:
        lines.append("| " + " | ".join([name] + [fmt(_get(g, k), kind)
                                                 for _, k, kind in columns]) + " |")
    return lines


def _tables(header0: str, rows: list[tuple[str, Mapping]]) -> list[str]:
    out = []
    for title, columns in TABLE_COLUMNS.items():
        out += [f"{title.capitalize()}:", ""] + _table(header0, rows, columns) + [""]
        if title == "isolation":
            out += [ISOLATION_DELAY_NOTE, ""]
    return out


#: The mission table's columns (issue 31): (header, key in a mission group, formatter kind).
MISSION_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("runs", "runs", "int"),
    ("completed", "completion_rate", "pct"),
    ("after-fault RMS median (m)", "cross_track_rms_after_fault_m.median", "m"),
    ("after-fault RMS p95 (m)", "cross_track_rms_after_fault_m.p95", "m"),
    ("recovered", "recovered_rate", "pct"),
    ("time to recover median (s)", "time_to_recover_s.median", "s"),
    ("safe stop", "safe_stop_rate", "pct"),
    ("FDIR responses", "responses", "int"),
    ("to wrong findings", "wrong_findings.responses", "int"),
    ("runs with them", "wrong_findings.runs", "int"),
    ("their completion", "wrong_findings.completion_rate", "pct"),
    ("their after-fault RMS median (m)", "wrong_findings.cross_track_rms_after_fault_m.median",
     "m"),
)
#: The side-by-side table's measures (issue 31): (header, key in a mission group, kind).
SIDE_BY_SIDE: tuple[tuple[str, str, str], ...] = (
    ("completed", "completion_rate", "pct"),
    ("after-fault RMS median (m)", "cross_track_rms_after_fault_m.median", "m"),
    ("after-fault RMS p95 (m)", "cross_track_rms_after_fault_m.p95", "m"),
    ("time to recover median (s)", "time_to_recover_s.median", "s"),
    ("safe stop", "safe_stop_rate", "pct"),
)
MISSION_NOTE = ("Mission outcome from the true pose (`docs/output.md`, \"The mission block\"): "
                "completed, the last waypoint reached; after-fault RMS, the cross-track error "
                "against the active leg from the onset to the last waypoint; recovered, the "
                "faulty runs whose error stays under the 95th percentile of their fault-free "
                "twin's (the same scenario, noise, seed and conditions, in this campaign) for "
                "5 s, over those that have a twin; time to recover from the onset. FDIR "
                "responses to wrong findings: triggered by a finding whose location or kind "
                "the run's fault does not have (or decided before its onset; every finding of "
                "a fault-free run), and the completion and after-fault RMS of the runs that "
                "had one.")


def mission_section(mission: Mapping) -> list[str]:
    """``report.md``'s mission table: per ``fdir`` value, every run, the fault-free runs and
    each location's faulty runs (empty without a run that has the mission record)."""
    if not any(v["all"]["runs"] for v in mission.values()):
        return []
    rows = []
    for value, g in mission.items():
        label = "FDIR" if value == "true" else "no FDIR"
        rows.append((f"{label}: all", g["all"]))
        rows.append((f"{label}: fault-free", g["fault_free"]))
        rows += [(f"{label}: {loc}", lg) for loc, lg in g["per_location"].items()]
    out = ["## Mission outcome", "", MISSION_NOTE, ""] + _table("group", rows, MISSION_COLUMNS) + [""]
    return out + side_by_side(mission)


def side_by_side(mission: Mapping) -> list[str]:
    """FDIR against no FDIR, one row per group (all, fault-free, each location), each measure
    as ``no FDIR / FDIR``; empty unless the campaign has both ``fdir`` values."""
    if set(mission) != {"false", "true"}:
        return []
    off, on = mission["false"], mission["true"]
    groups = [("all", off["all"], on["all"]), ("fault-free", off["fault_free"], on["fault_free"])]
    groups += [(loc, off["per_location"].get(loc, {}), on["per_location"].get(loc, {}))
               for loc in dict.fromkeys(list(off["per_location"]) + list(on["per_location"]))]
    lines = ["FDIR against no FDIR (each cell: no FDIR / FDIR; the same runs but for `fdir`):", "",
             "| group | " + " | ".join(h for h, _, _ in SIDE_BY_SIDE) + " | FDIR responses |",
             "|" + "---|" * (len(SIDE_BY_SIDE) + 2)]
    for name, a, b in groups:
        cells = [f"{fmt(_get(a, k), kind)} / {fmt(_get(b, k), kind)}" for _, k, kind in SIDE_BY_SIDE]
        lines.append("| " + " | ".join([name] + cells + [fmt(_get(b, "responses"), "int")]) + " |")
    w_off, w_on = off.get("wall_s_per_simulated_s"), on.get("wall_s_per_simulated_s")
    if w_off and w_on:
        lines += ["", f"Throughput: {w_off:.4f} s of wall time per simulated second without FDIR, "
                      f"{w_on:.4f} with it: FDIR runs at {100 * w_off / w_on:.0f} % of the "
                      "throughput without it."]
    return lines + [""]


def _mag(v) -> str:
    return NONE if v is None else f"{v:g}"


#: The location cell of a per-location row whose location the method cannot isolate at all
#: (``metrics.observable``): its 0 % is by construction, not a measured weakness.
NOT_OBSERVABLE = "not observable by this detector"
#: The ROC table shows the scales that are multiples of this (all of them if fewer than two are).
ROC_TABLE_STEP = 0.5


def _uniform_step(values: list[float]) -> float | None:
    """The common difference of ``values`` (None if they are not evenly spaced, or too few)."""
    if len(values) < 2:
        return None
    d = [round(b - a, 9) for a, b in zip(values, values[1:])]
    return d[0] if all(abs(x - d[0]) <= 1e-9 for x in d) and d[0] > 0 else None


def _scales_text(values: list[float]) -> str:
    """``0.5 ... 3 in steps of 0.1`` or ``1 ... 4 (1, 2, 4)``, from the values themselves."""
    if len(values) == 1:
        return f"{values[0]:g}"
    step = _uniform_step(values)
    if step is not None:
        return f"{values[0]:g} ... {values[-1]:g} in steps of {step:g}"
    return f"{values[0]:g} ... {values[-1]:g} ({', '.join(f'{v:g}' for v in values)})"


def roc_table_scales(scales: list[float]) -> list[float]:
    """The scales the report's ROC table shows: the multiples of :data:`ROC_TABLE_STEP`, or
    every scale where fewer than two are."""
    shown = [c for c in scales if abs(c / ROC_TABLE_STEP - round(c / ROC_TABLE_STEP)) < 1e-9]
    return shown if len(shown) >= 2 else list(scales)


def _location_label(loc: str, group: Mapping) -> str:
    return f"{loc} ({NOT_OBSERVABLE})" if group.get("observable") is False else loc


def report_text(metrics: Mapping, spec: Mapping) -> str:
    """The text of ``report.md`` (every number from ``metrics``)."""
    methods = metrics["methods"]
    runs = metrics["runs"]
    sim_h = metrics["simulated_s"] / 3600
    wall = metrics.get("wall_s")
    name = spec.get("name", "campaign") if spec else "campaign"
    out = [f"{REPORT_TITLE}: {name}", ""]
    if runs.get("not_run"):
        out += [f"**Incomplete: {runs['not_run']} of {runs['planned']} runs not run yet** (the "
                f"ledger holds {runs['total']}: the campaign was interrupted, or runs were "
                "lost). Every number below is over the runs the ledger holds; run the same "
                "`mujoco-rover campaign` command again to do the rest.", ""]
    out += [f"Runs: {runs['total']} ({runs['done']} done, {runs['failed']} failed); "
           f"{metrics['simulated_s']:.0f} s simulated ({sim_h:.2f} h)"
           + (f" in {wall:.0f} s wall." if wall is not None else "."), "",
           "Methods: `forward` (output residuals only, the parallel model), `inverse` (input "
           "residuals only, GENISA), `combined` (both: the detector behind `diagnosis.json`)"
           + (", and " + ", ".join(f"`{m}`" for m in methods if m not in
                                   ("forward", "inverse", "combined")) + " (user detectors)"
              if any(m not in ("forward", "inverse", "combined") for m in methods) else "")
           + ". Definitions: `docs/detectors.md`.", ""]
    if not methods:
        out += ["No finished run: nothing to report.", ""]
        return "\n".join(out)
    out += ["## Metrics per method", ""]
    out += _tables("method", [(m, metrics["metrics"][m]["all"]) for m in methods])
    per_rover = metrics.get("per_rover") or {}
    if len(per_rover) > 1:     # a rovers axis (issue 29): each rover's runs alone
        out += ["## Metrics per rover", ""]
        for m in methods:
            out += [f"### {m}", ""]
            out += _tables("rover", [(rv, d[m]["all"]) for rv, d in per_rover.items() if m in d])
    out += ["## Metrics per location", ""]
    for m in methods:
        per = metrics["metrics"][m]["per_location"]
        out += [f"### {m}", ""]
        out += _tables("location", [(_location_label(loc, g), g) for loc, g in per.items()])
        blind = [loc for loc, g in per.items() if g.get("observable") is False]
        if blind:
            out += [f"{', '.join(blind)}: {NOT_OBSERVABLE}: no fault signature of "
                    + ("this location" if len(blind) == 1 else "these locations")
                    + f" shows in the residuals `{m}` reads, so it cannot isolate "
                    + ("it" if len(blind) == 1 else "them")
                    + " and its 0 % there is by construction; an alarm there comes from a "
                    "side effect (`docs/detectors.md`, \"The three methods\").", ""]
    if metrics.get("per_conditions"):   # the conditions axis (issue 29)
        out += ["## Metrics per condition set", ""]
        for m in methods:
            out += [f"### {m}", ""]
            out += _tables("conditions", [(c, per[m]) for c, per in
                                          metrics["per_conditions"].items() if m in per])
    out += mission_section(metrics.get("mission") or {})
    out += ["## Minimum detectable fault", "",
            "The smallest size at which every run (at least 95 % where there are 20 or more) "
            "was detected and isolated correctly; `-` where no size in the campaign was.", ""]
    locs = sorted({loc for m in methods for loc in metrics["metrics"][m]["min_detectable"]})
    out += ["| location | sign | " + " | ".join(methods) + " |",
            "|" + "---|" * (len(methods) + 2)]
    for loc in locs:
        signs = sorted({s for m in methods
                        for s in metrics["metrics"][m]["min_detectable"].get(loc, {})})
        for s in signs:
            out.append(f"| {loc} | {s} | " + " | ".join(
                _mag(metrics["metrics"][m]["min_detectable"].get(loc, {}).get(s))
                for m in methods) + " |")
    out += ["", "## Confusion", ""]
    for m in methods:
        conf = metrics["metrics"][m]["confusion"]
        cols = sorted({c for row in conf.values() for c in row})
        out += [f"### {m}", "", "| injected \\ diagnosed | " + " | ".join(cols) + " |",
                "|" + "---|" * (len(cols) + 1)]
        for inj, row in conf.items():
            out.append(f"| {inj} | " + " | ".join(str(row.get(c, 0)) for c in cols) + " |")
        out += ["", f"![confusion matrix, {m}]({confusion_figure(m)})", ""]
    scales = list(metrics["roc"][methods[0]]["scales"])
    shown = roc_table_scales(scales)
    if shown == scales:
        table_says = "the table shows every one"
    else:
        step = _uniform_step(shown)
        table_says = (f"the table shows every {step:g}" if step is not None else
                      f"the table shows {', '.join(f'{c:g}' for c in shown)}")
    out += ["## ROC", "",
            (f"Every threshold scaled by {_scales_text(scales)} ({len(scales)} scales, all "
             f"in `metrics.json` and `roc.png`; {table_says})" if scales else
             "No threshold scale was stored")
            + "; detection: the first alarm at or after the onset; false alarm: any alarm in a "
            "fault-free run.", "",
            "| scale | " + " | ".join(f"{m}: detected | {m}: false alarm | {m}: early alarm"
                                      for m in methods) + " |",
            "|" + "---|" * (3 * len(methods) + 1)]
    for c in shown:
        cells = []
        for m in methods:
            r = metrics["roc"][m]
            j = r["scales"].index(c) if c in r["scales"] else None
            cells += [NONE if j is None else fmt(r[k][j], "pct")
                      for k in ("detection_rate", "false_alarm_rate", "early_alarm_rate")]
        out.append(f"| {c:g} | " + " | ".join(cells) + " |")
    out += ["", "![ROC curves](roc.png)", "", "## Figures", "",
            "![detection delay per location](detection_delay.png)", "",
            "![detection probability against fault size](detection_probability.png)", ""]
    return "\n".join(out)


# ------------------------------------------------------------------------------------ figures


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path: Path) -> None:
    """Whole or not at all, with the umask's mode (``files.save_figure``)."""
    save_figure(fig, path)


#: The unit of a fault's magnitude per location prefix (``docs/faults.md``); a campaign's
#: locations are those of ``mujoco_rover.faults.LOCATIONS``.
UNITS: dict[str, str] = {"input.": "V", "sensor.u": "m/s", "sensor.v": "m/s",
                         "sensor.r": "rad/s", "sensor.x": "m", "sensor.y": "m",
                         "sensor.psi": "rad", "motor.": "factor", "wheel.": "factor"}

#: How each method is drawn where several share a point (the ROC, the detection curves): a
#: marker of its own, drawn smaller and filled in the later methods, so that every method's
#: marker shows around or inside another's; a line style of its own.
METHOD_STYLES: dict[str, dict] = {
    "forward": {"marker": "o", "ms": 11, "mfc": "none", "mew": 1.6, "ls": "-"},
    "inverse": {"marker": "s", "ms": 7.5, "mfc": "none", "mew": 1.4, "ls": "--"},
    "combined": {"marker": "D", "ms": 4, "ls": ":"},
}
_OTHER_MARKERS = ("v", "P", "*", "X", "^", "<", ">", "h")
#: Tick and label sizes, pt (matplotlib's default text is 10 pt).
TICK_PT, LABEL_PT, TITLE_PT = 9, 10, 10


def unit(location: str) -> str:
    """The unit of a fault magnitude at ``location`` ("" if not known)."""
    for prefix, u in UNITS.items():
        if location == prefix or (prefix.endswith(".") and location.startswith(prefix)):
            return u
    return ""


def method_style(method: str, i: int) -> dict:
    """Line keywords of method ``method``, the ``i``-th of the campaign (colour ``C{i}``)."""
    st = METHOD_STYLES.get(method)
    if st is None:
        st = {"marker": _OTHER_MARKERS[i % len(_OTHER_MARKERS)], "ms": 5,
              "ls": (0, (3, 1, 1, 1))}
    return {"color": f"C{i}", "alpha": 0.9, **st}


def _wrap(text: str, width_in: float, pt: float) -> str:
    """``text`` wrapped to lines that fit ``width_in`` inches at ``pt`` points (an average
    glyph of DejaVu Sans is about 0.6 em wide)."""
    import textwrap
    return textwrap.fill(text, max(12, int(width_in * 72 / (0.6 * pt))))


def plot_confusion(metrics: Mapping, method: str, path: Path) -> None:
    import numpy as np
    plt = _plt()
    conf = metrics["metrics"][method]["confusion"]
    rows = list(conf)
    cols = sorted({c for r in conf.values() for c in r})
    m = np.array([[conf[r].get(c, 0) for c in cols] for r in rows], dtype=float)
    share = m / np.maximum(m.sum(axis=1, keepdims=True), 1)
    width = 3.4 + 0.8 * max(len(cols), 1)          # the rows' names, the matrix, the colour bar
    fig, ax = plt.subplots(figsize=(width, 1.8 + 0.45 * max(len(rows), 1)), dpi=100,
                           layout="constrained")
    im = ax.imshow(share, cmap="Blues", vmin=0, vmax=1, aspect="auto")
    bar = fig.colorbar(im, ax=ax, fraction=0.08, pad=0.03)
    bar.set_label("share of the injected row", fontsize=TICK_PT)
    bar.ax.tick_params(labelsize=TICK_PT)
    for i in range(len(rows)):
        for j in range(len(cols)):
            if m[i, j]:
                ax.text(j, i, f"{int(m[i, j])}", ha="center", va="center",
                        color="white" if share[i, j] > 0.6 else "black", fontsize=TICK_PT)
    ax.set_xticks(range(len(cols)), cols, rotation=35, ha="right", fontsize=TICK_PT)
    ax.set_yticks(range(len(rows)), rows, fontsize=TICK_PT)
    ax.set_xlabel("diagnosed", fontsize=LABEL_PT)
    ax.set_ylabel("injected", fontsize=LABEL_PT)
    # the title over the matrix alone: it must fit the matrix's width (about half the figure)
    ax.set_title(_wrap(f"{method}: runs per injected and diagnosed location", 0.5 * width,
                       TITLE_PT), fontsize=TITLE_PT)
    _save(fig, path)


def plot_detection_delay(metrics: Mapping, rows: list[Mapping], path: Path) -> None:
    plt = _plt()
    methods = metrics["methods"]
    locs = sorted({r["location"] for r in rows if r.get("location") is not None
                   and r.get("status") == "done" and r.get("score")})
    fig, axes = plt.subplots(1, len(methods), figsize=(3.0 + 3.4 * len(methods), 4.6), dpi=100,
                             squeeze=False, sharey=True, layout="constrained")
    for ax, m in zip(axes[0], methods):
        data = []
        for loc in locs:
            data.append([r["score"]["diagnoses"][m]["alarm"]["first_s"] - r["onset_s"]
                         for r in rows if r.get("location") == loc and r.get("status") == "done"
                         and r.get("score") and m in r["score"]["diagnoses"]
                         and _detected(r, r["score"]["diagnoses"][m])])
        if locs:
            ax.boxplot([d if d else [float("nan")] for d in data], showfliers=True)
            ax.set_xticks(range(1, len(locs) + 1),
                          [f"{loc}\n(n={len(d)})" for loc, d in zip(locs, data)],
                          rotation=30, ha="right", fontsize=TICK_PT)
        ax.tick_params(axis="y", labelsize=TICK_PT)
        ax.set_title(m, fontsize=TITLE_PT)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("detection delay (s): first alarm - onset", fontsize=LABEL_PT)
    fig.suptitle("detection delay per location (detected runs; n: their number)",
                 fontsize=TITLE_PT + 1)
    _save(fig, path)


def detection_curves(rows: list[Mapping], method: str) -> dict[str, dict[str, list]]:
    """Per location and sign: ``{"size": [...], "detected": [...], "isolated": [...]}``, the
    shares of runs per magnitude detected, and detected and isolated correctly."""
    out: dict[str, dict[str, dict]] = {}
    for r in rows:
        if r.get("status") != "done" or not r.get("score") or r.get("location") is None \
                or not r.get("magnitude") or method not in r["score"]["diagnoses"]:
            continue
        d = r["score"]["diagnoses"][method]
        sign = "negative" if r["magnitude"] < 0 else "positive"
        g = out.setdefault(r["location"], {}).setdefault(sign, {}).setdefault(
            abs(r["magnitude"]), [0, 0, 0])
        g[0] += 1
        g[1] += _detected(r, d)
        g[2] += _detected(r, d) and _correct(r, d)
    curves: dict[str, dict[str, list]] = {}
    for loc, signs in sorted(out.items()):
        curves[loc] = {}
        for sign, mags in sorted(signs.items()):
            sizes = sorted(mags)
            curves[loc][sign] = {"size": sizes,
                                 "detected": [mags[s][1] / mags[s][0] for s in sizes],
                                 "isolated": [mags[s][2] / mags[s][0] for s in sizes]}
    return curves


def plot_detection_probability(metrics: Mapping, rows: list[Mapping], path: Path) -> None:
    """One panel per location, in its unit: the share detected and isolated correctly against
    the signed magnitude (x from -max to +max size, through 0, whatever sizes the campaign
    holds), one line per method and sign."""
    plt = _plt()
    methods = metrics["methods"]
    curves = {m: detection_curves(rows, m) for m in methods}
    locs = sorted({loc for c in curves.values() for loc in c})
    n = max(len(locs), 1)
    ncol = min(n, 3)
    nrow = (n + ncol - 1) // ncol
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.4 * nrow + 0.6), dpi=100,
                             squeeze=False, layout="constrained")
    for ax in axes.flat[len(locs):]:
        ax.set_visible(False)
    for ax, loc in zip(axes.flat, locs):
        top = 0.0
        for i, m in enumerate(methods):
            labelled = False
            for sign, c in curves[m].get(loc, {}).items():
                x = [s if sign == "positive" else -s for s in c["size"]]
                top = max([top, *c["size"]])
                ax.plot(x, c["isolated"], label=m if not labelled else f"_{m}, {sign}",
                        **method_style(m, i))
                labelled = True
        blind = [(i, m) for i, m in enumerate(methods) if metrics["metrics"][m]
                 ["per_location"].get(loc, {}).get("observable") is False]
        for k, (i, m) in enumerate(blind):
            ax.text(0.5, 0.1 + 0.08 * k, f"{m}: {NOT_OBSERVABLE}", transform=ax.transAxes,
                    ha="center", va="bottom", color=f"C{i}", fontsize=TICK_PT)
        span = 1.15 * top if top > 0 else 1.0
        ax.set_xlim(-span, span)
        ax.axvline(0.0, color="0.6", lw=0.8)
        ax.axhline(0.95, color="0.5", lw=0.8, ls=":")
        ax.set_ylim(-0.05, 1.08)
        u = unit(loc)
        ax.set_title(loc, fontsize=TITLE_PT)
        ax.set_xlabel(f"fault magnitude ({u})" if u else "fault magnitude", fontsize=LABEL_PT)
        ax.tick_params(labelsize=TICK_PT)
        ax.grid(alpha=0.3)
    if locs:
        for ax in axes[:, 0]:
            ax.set_ylabel("detected and isolated", fontsize=LABEL_PT)
        axes.flat[0].legend(fontsize=TICK_PT, loc="lower left")
    fig.suptitle("detection and correct isolation against fault size, per location in its "
                 "unit (dotted: 95 %)", fontsize=TITLE_PT + 1)
    _save(fig, path)


def plot_roc(metrics: Mapping, path: Path) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 5), dpi=100, layout="constrained")
    drawn = 0
    scales: list[float] = []
    for i, m in enumerate(metrics["methods"]):
        r = metrics["roc"][m]
        scales = scales or list(r["scales"])
        pts = [(f, d, c) for f, d, c in zip(r["false_alarm_rate"], r["detection_rate"], r["scales"])
               if f is not None and d is not None]
        if not pts:
            continue
        drawn += 1
        f, d, c = zip(*pts)
        ax.plot(f, d, label=m, **method_style(m, i))
        for fx, dx, cx in pts:
            if abs(cx - 1.0) < 1e-9:
                ax.plot(fx, dx, "+", color=f"C{i}", ms=16, mew=1.2)
    ax.set_xlim(-0.04, 1.04)
    ax.set_ylim(-0.04, 1.06)
    ax.set_xlabel("false-alarm rate (fault-free runs with an alarm)", fontsize=LABEL_PT)
    ax.set_ylabel("detection rate (faulty runs, alarm at or after the onset)", fontsize=LABEL_PT)
    ax.tick_params(labelsize=TICK_PT)
    ax.set_title(_wrap(f"ROC: every threshold x {_scales_text(scales)} (+: x 1)"
                       if scales else "ROC", 5.5, TITLE_PT), fontsize=TITLE_PT)
    ax.grid(alpha=0.3)
    if drawn:
        ax.legend(fontsize=TICK_PT, loc="lower right")
    else:
        # a campaign without fault-free runs (or without faulty ones) has no ROC point
        ax.text(0.5, 0.5, "no curve: the campaign needs fault-free and faulty runs",
                ha="center", va="center", fontsize=TICK_PT, transform=ax.transAxes)
    _save(fig, path)


def write_report(metrics: Mapping, rows: list[Mapping], out_dir: Path, *,
                 spec: Mapping | None = None) -> list[str]:
    """Write the figures and ``report.md`` into ``out_dir``; return the figure names."""
    out_dir = Path(out_dir)
    figures: list[str] = []
    if metrics["methods"]:
        for m in metrics["methods"]:
            plot_confusion(metrics, m, out_dir / confusion_figure(m))
            figures.append(confusion_figure(m))
        plot_detection_delay(metrics, rows, out_dir / "detection_delay.png")
        plot_detection_probability(metrics, rows, out_dir / "detection_probability.png")
        plot_roc(metrics, out_dir / "roc.png")
        figures += list(FIXED_FIGURES)
    with atomic(out_dir / "report.md") as fh:
        fh.write(report_text(metrics, spec or {}) + "\n")
    return figures
