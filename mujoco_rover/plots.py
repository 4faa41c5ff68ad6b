"""Figures of a run: the analogues of the paper's Fig. 2, 4, 5, 7 and 9 (trajectory, voltages,
residuals) and the detector's view (:func:`plot_detector`; docs/figures.md says what each mark
means).

matplotlib is imported here only, with the non-interactive Agg backend, so runs without plots
never pay for it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from analytic_model.evaluation import trailing_mean as moving_mean  # the detector's own filter

from .runner import RunResult


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


#: At most this many active stretches of one fault are drawn on the trajectory.
MAX_PATH_SPANS = 200


def _fault_note(result: RunResult) -> str:
    f = result.scenario.faults
    return "no fault" if not f else ", ".join(fault_label(x) for x in f)


#: Colours of the faults' active spans, one per fault in order (the onset marks stay orange).
_SPAN_COLOURS = ("C1", "C4", "C6", "C8", "C9")


def fault_label(f) -> str:
    """A fault's kind and spec, as the figures label its active spans."""
    return f"{f.kind}: {f}"


def shade_faults(ax, faults, t_end: float, legend: bool = True) -> list[tuple[float, float]]:
    """Shade each fault's active intervals on a time axis (``axvspan``, gid ``"fault_span"``),
    labelled once with :func:`fault_label`; returns the spans drawn, s. An intermittent fault
    with more than :data:`mujoco_rover.faults.MAX_SPANS` bursts in the run is shaded as its
    whole span, hatched."""
    from .faults import MAX_SPANS
    drawn = []
    for i, f in enumerate(faults):
        colour = _SPAN_COLOURS[i % len(_SPAN_COLOURS)]
        spans = f.intervals(t_end)
        hatch = None
        if len(spans) > MAX_SPANS:
            spans, hatch = [(spans[0][0], spans[-1][1])], "//"
        for j, (a, b) in enumerate(spans):
            ax.axvspan(a, b, color=colour, alpha=0.13, lw=0, zorder=0, hatch=hatch,
                       gid="fault_span", label=fault_label(f) if legend and j == 0 else None)
            drawn.append((a, b))
    return drawn


def draw_conditions(ax, scenario, pts: np.ndarray) -> None:
    """The ground of the run under the trajectory (issue 29): rough terrain as shaded height
    (the heightfield in its own frame, which differs from the world's by the slope's cosine,
    at most 1 % at 8 degrees), the slope as an arrow downhill, friction patches as rectangles
    labelled with their friction. Nothing for the default conditions. Keeps the view on the
    route (``pts``)."""
    c = scenario.conditions
    if c.is_default:
        return
    from matplotlib.patches import Rectangle

    from . import conditions as cond
    lo, hi = pts.min(axis=0) - 1.5, pts.max(axis=0) + 1.5
    field = cond.field_for(c, scenario.region())
    if field is not None:
        xs = np.linspace(lo[0], hi[0], 300)
        ys = np.linspace(lo[1], hi[1], 300)
        X, Y = np.meshgrid(xs, ys)
        h = field.height(X, Y) * 100.0
        im = ax.pcolormesh(X, Y, h, cmap="gist_earth", shading="auto", alpha=0.45, zorder=0,
                           rasterized=True)
        ax.figure.colorbar(im, ax=ax, shrink=0.6, pad=0.01,
                           label=f"terrain height (cm; {c.roughness_m * 100:g} cm RMS, "
                                 f"{c.terrain_wavelength_m:g} m)")
    for p in c.patches:
        (cx, cy), (sx, sy) = p.center_m, p.size_m
        ax.add_patch(Rectangle((cx - sx, cy - sy), 2 * sx, 2 * sy, facecolor=cond.patch_rgba(p.friction),
                               edgecolor="C9", lw=1.0, alpha=0.6, zorder=0,
                               label=f"friction patch ({p.friction:g})"))
        ax.annotate(f"\u03bc {p.friction:g}", (cx, cy), ha="center", va="center", fontsize=8,
                    color="C9")
    if c.slope_deg:
        az = np.radians(c.slope_azimuth_deg)
        L = 0.35 * float(np.min(hi - lo))
        x0, y0 = 0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])      # centred on the view
        d = 0.5 * L * np.array([np.cos(az), np.sin(az)])
        ax.annotate("", (x0 + d[0], y0 + d[1]), (x0 - d[0], y0 - d[1]), zorder=1,
                    arrowprops={"arrowstyle": "-|>", "color": "C5", "lw": 2.0, "alpha": 0.7})
        ax.text(x0, y0 + 0.1 * L, f"downhill, {c.slope_deg:g}\u00b0", color="C5", fontsize=9,
                ha="center", va="bottom", zorder=1)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])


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
    draw_conditions(ax, result.scenario, pts)
    if reference is not None:
        # above the true path and the fault's highlight, which would hide it where the two
        # paths run together
        ax.plot(reference.x[:, 3], reference.x[:, 4], color="0.45", lw=1.2, ls="--",
                zorder=2.5, gid="reference_path", label="true path, fault-free run")
    ax.plot(result.x[:, 3], result.x[:, 4], color="C0", lw=1.6, gid="true_path", label="true path")
    if not np.array_equal(result.x[:, 3:5], result.y[:, 3:5]):
        ax.plot(result.y[:, 3], result.y[:, 4], color="C3", lw=1.0, ls="-.", label="sensed path")
    if "yhat_ol.x" in result.extra:
        ax.plot(result.extra["yhat_ol.x"], result.extra["yhat_ol.y"], color="C2", lw=1.0, ls=":",
                label="model (open-loop parallel model)")
    t_end = float(result.t[-1]) + result.scenario.control_period_s
    for i, f in enumerate(result.scenario.faults):
        k = int(np.searchsorted(result.t, f.onset_s))
        if k < len(result.t):
            ax.plot(*result.x[k, 3:5], "v", color="C1", ms=9, label=f"fault onset ({f})")
        # the true path while the fault is active, in the span colour of the time axes
        colour = _SPAN_COLOURS[i % len(_SPAN_COLOURS)]
        for j, (a, b) in enumerate(f.intervals(t_end)[:MAX_PATH_SPANS]):
            k0, k1 = np.searchsorted(result.t, (a, b))
            ax.plot(result.x[k0:k1 + 1, 3], result.x[k0:k1 + 1, 4], color=colour, lw=4.0,
                    alpha=0.35, solid_capstyle="butt", zorder=1.5, gid="fault_path",
                    label=f"active ({fault_label(f)})" if j == 0 else None)
    ax.set_aspect("equal")
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.set_title(f"{result.scenario.name}: trajectory ({_fault_note(result)})", wrap=True)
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
    span = f"+-{hi:g} V" if lo == -hi else f"{lo:g} to {hi:g} V"
    for i, v in enumerate((lo, hi)):
        ax.axhline(v, color="0.5", lw=0.8, ls=":", gid="actuator_range",
                   label=f"actuator range ({span})" if i == 0 else None)
    for f in result.scenario.faults:
        ax.axvline(f.onset_s, color="C1", lw=1.0, ls="--")
    shade_faults(ax, result.scenario.faults, float(t[-1]) + result.scenario.control_period_s)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("voltage (V)")
    ax.set_title(f"{result.scenario.name}: motor voltages ({_fault_note(result)})", wrap=True)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8, ncol=2)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


_UNITS = {"x": "m", "y": "m", "psi": "rad", "u": "m/s", "v": "m/s", "r": "rad/s"}


#: Height of one panel row and of the key's row in the residual figures, inches.
_ROW_IN, _KEY_ROW_IN = 3.2, 0.85


def _paper_and_detector(plt, nrow: int, paper_width: float, extra: list[str]):
    """A figure of ``nrow`` rows, the paper's panels on the left and the detector's view of each
    on the right; below them, in a section of their own, the detector's view of the ``extra``
    residuals two to a row, and the detector's key (in the free cell of the last row, or in a
    row of its own), so no cell is empty.

    Returns ``(fig, axes, extra_axes, key_ax, section)``: ``axes`` (nrow, 2), one axes per
    ``extra`` residual, the key's axes and the lower section's subfigure (None without it)."""
    width = paper_width + 6.5
    n = len(extra)
    panel_rows = -(-n // 2)
    key_row = n % 2 == 0            # an even count fills its rows: the key gets one of its own
    heights = [_ROW_IN] * panel_rows + ([_KEY_ROW_IN] if key_row else [])
    top_h = _ROW_IN * nrow
    fig = plt.figure(figsize=(width, top_h + sum(heights) + 0.65), dpi=110, layout="constrained")
    top, low = fig.subfigures(2, 1, height_ratios=[top_h + 0.3, sum(heights) + 0.35], hspace=0.0)
    axes = top.subplots(nrow, 2, sharex=True, squeeze=False,
                        gridspec_kw={"width_ratios": [paper_width, 6.5]})
    gs = low.add_gridspec(len(heights), 2, height_ratios=heights,
                          width_ratios=[paper_width, 6.5])
    extra_axes = [low.add_subplot(gs[i // 2, i % 2]) for i in range(n)]
    key_ax = low.add_subplot(gs[-1, :] if key_row else gs[-1, 1])
    for ax in extra_axes:
        ax.sharex(axes[0, 0])
    return fig, axes, extra_axes, key_ax, low


def _extra_rows(view: "_DetectorView | None", shown: tuple[str, ...]) -> list[str]:
    """Residuals the detector panels add below the figure's own: the one that raised the alarm
    (always plotted), then the others of the figure's family (``r_y.`` or ``r_u.``) that fired,
    where the figure's own panels lack them."""
    if view is None:
        return []
    family = shown[0].split(".")[0] + "."
    alarm = view.alarm_residuals()
    fired = [n for n, v in view.residuals.items()
             if v["fired_s"] is not None and n.startswith(family) and n not in alarm]
    return [n for n in alarm + fired if n not in shown]


#: The residual families as the titles name them.
_FAMILY = {"r_y.": ("output residual", "output residuals"),
           "r_u.": ("input residual", "input residuals")}


def _other_family(extra: list[str], family: str) -> list[str]:
    """The residuals of ``extra`` outside the figure's ``family`` (``"r_y."`` or ``"r_u."``)."""
    return [n for n in extra if not n.startswith(family)]


def _title_others(view, extra: list[str], family: str) -> str:
    """What the figure's title adds for residuals of the other family it draws (the one that
    raised the alarm): ``", and the input residual r_u.left that raised the alarm"``."""
    others = _other_family(extra, family)
    if not others:
        return ""
    kind = _FAMILY[others[0].split(".")[0] + "."][0]
    alarm = view.alarm_residuals()
    why = " that raised the alarm" if all(n in alarm for n in others) else " that fired"
    return f", and the {kind}{'s' if len(others) > 1 else ''} {', '.join(others)}{why}"


def _finish_extra(axes, view, extra: list[str], extra_axes, key_ax, section, out: dict) -> None:
    """The lower section: the detector's view of each ``extra`` residual, its key, its title."""
    for ax, n in zip(extra_axes, extra):
        out[n] = _detector_panel(ax, view, n, xlabel=True)
    if extra:   # the last paper panel keeps its time axis labels above the added section
        for ax in axes[-1]:
            ax.tick_params(labelbottom=True)
    alarm = view.alarm_residuals()
    raised = [n for n in extra if n in alarm]
    fired = [n for n in extra if n not in alarm]
    parts = ([f"{', '.join(raised)} raised the alarm"] if raised else []) + \
            ([f"{', '.join(fired)} fired"] if fired else [])
    section.suptitle("the detector's view of the residuals the panels above lack: "
                     + "; ".join(parts) if parts else "key to the detector's view (right)",
                     fontsize=10, x=0.01, ha="left")
    _detector_key(key_ax, view.warm, faults=view.faults, later=bool(view.later),
                  ncol=2 if len(extra) % 2 else 4, missing=bool(view.stages[0].missing))


def plot_output_residuals(result: RunResult, path: Path,
                          channels: tuple[str, ...] = ("x", "y", "psi", "u", "v", "r"),
                          diagnosis: dict | None = None) -> dict[str, DetectorAxis]:
    """Output residuals ``r_y`` (paper Fig. 7) of ``channels``: the drift-bounded generator's,
    and the open-loop parallel model's for comparison.

    With ``diagnosis`` (the run's ``diagnosis.json`` content) each row also shows, on the right,
    the detector's view of that residual (:func:`plot_detector`'s panel: the detector's input
    signal above the statistic it tests against its threshold, onset, alarm, fired marker), and
    rows are added for the residual that
    raised the alarm and any other that fired when ``channels`` lack them. Returns what the
    detector panels drew (empty without ``diagnosis``)."""
    plt = _plt()
    ex, t = result.extra, result.t
    view = _DetectorView.of(result, diagnosis) if diagnosis is not None else None
    extra = _extra_rows(view, tuple(f"r_y.{c}" for c in channels))
    out: dict[str, DetectorAxis] = {}
    if view is None:
        ncol = 2 if len(channels) > 3 else 1
        nrow = -(-len(channels) // ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(11 if ncol == 2 else 10, 2.4 * nrow + 0.4),
                                 dpi=110, sharex=True, squeeze=False)
        paper_axes = list(axes.T.ravel())
    else:
        fig, axes, extra_axes, key_ax, section = _paper_and_detector(plt, len(channels), 7.5,
                                                                     extra)
        paper_axes = [axes[i, 0] for i in range(len(channels))]
    for ax, c in zip(paper_axes, channels):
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
        shade_faults(ax, result.scenario.faults, float(t[-1]) + result.scenario.control_period_s,
                     legend=False)
        ax.set_ylabel(f"r_y.{c} ({unit})")
        ax.grid(alpha=0.3)
    if view is not None:
        for i, c in enumerate(channels):
            out[f"r_y.{c}"] = _detector_panel(axes[i, 1], view, f"r_y.{c}",
                                               xlabel=i == len(channels) - 1)
        _finish_extra(axes, view, extra, extra_axes, key_ax, section, out)
        axes[0, 0].set_title("the paper's residuals", fontsize=9, loc="left")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    others = _title_others(view, extra, "r_y.") if view is not None else ""
    fig.suptitle(f"{result.scenario.name}: output residuals{others} ({_fault_note(result)})")
    if view is None:
        fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return out


def plot_input_residuals(result: RunResult, path: Path, window_s: float = 1.0,
                         ylim: tuple[float, float] | None = None,
                         diagnosis: dict | None = None) -> dict[str, DetectorAxis]:
    """Input residuals ``r_u = u_hat - u`` from GENISA (paper Fig. 9), per tick and as a
    trailing mean over ``window_s``.

    With ``diagnosis``, the detector's view beside each side and below them the residual that
    raised the alarm and any other that fired, as in :func:`plot_output_residuals`."""
    plt = _plt()
    ex, t = result.extra, result.t
    n = max(1, int(round(window_s / result.scenario.control_period_s)))
    view = _DetectorView.of(result, diagnosis) if diagnosis is not None else None
    sides = ("left", "right")
    extra = _extra_rows(view, tuple(f"r_u.{s}" for s in sides))
    out: dict[str, DetectorAxis] = {}
    if view is None:
        fig, grid = plt.subplots(2, 1, figsize=(10, 5.5), dpi=110, sharex=True, squeeze=False)
    else:
        fig, grid, extra_axes, key_ax, section = _paper_and_detector(plt, 2, 7.5, extra)
    for i, (side, col) in enumerate(zip(sides, ("C0", "C3"))):
        ax = grid[i, 0]
        r = ex[f"r_u.{side}"]
        ax.plot(t, r, color=col, lw=0.5, alpha=0.35, label="per tick")
        ax.plot(t, moving_mean(r, n), color=col, lw=1.4, label=f"{window_s:g} s trailing mean")
        for f in result.scenario.faults:
            ax.axvline(f.onset_s, color="C1", lw=1.0, ls="--")
        shade_faults(ax, result.scenario.faults, float(t[-1]) + result.scenario.control_period_s,
                     legend=False)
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
        if view is not None:
            out[f"r_u.{side}"] = _detector_panel(grid[i, 1], view, f"r_u.{side}", xlabel=i == 1)
    if view is not None:
        _finish_extra(grid, view, extra, extra_axes, key_ax, section, out)
        grid[0, 0].set_title("the paper's residuals", fontsize=9, loc="left")
    for ax in grid[-1]:
        ax.set_xlabel("time (s)")
    others = _title_others(view, extra, "r_u.") if view is not None else ""
    fig.suptitle(f"{result.scenario.name}: input residuals from GENISA{others} "
                 f"({_fault_note(result)})")
    if view is None:
        fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return out


@dataclass(frozen=True)
class DetectorAxis:
    """What a detector panel drew for one residual (read back from its artists).

    A panel is two stacked axes: above, the residual in its own unit; below, the statistic the
    detector tests, in the statistic's unit, against its threshold.

    Attributes
    ----------
    residual : str
        The residual, e.g. ``"r_y.u"``.
    smoothed : ndarray
        The y data of the detection signal drawn above (the trailing mean the CUSUM normalises;
        the pose residuals over the bounded horizon), residual units.
    statistic_t, statistic : ndarray
        The x (s) and y data of the statistic drawn below (the CUSUM the detector tests,
        :class:`analytic_model.evaluation.Statistic`), up to the tick it fired (the whole run
        if it never did).
    after : ndarray or None
        The y data of the faint rest of it, after the firing (from the firing tick on).
    unit : str
        The statistic's unit (``"spread-ticks"``).
    threshold_lines : tuple of float
        y of the threshold line(s) on the statistic's axes, statistic units (one line: the CUSUM
        is the larger of its two sides, never negative).
    onset_lines : tuple of float
        x of the injected-onset lines, s.
    alarm_line : float or None
        x of the alarm line, s (None: no alarm drawn).
    fired_s : float or None
        x of the fired marker on the statistic, s (None: not marked as fired).
    fired_value : float or None
        y of that marker, statistic units.
    later_lines : tuple of float
        x of the later-alarm lines (``isolation.later``), s.
    later : tuple of (ndarray, ndarray)
        x and y data of each later watch's statistic of this residual (after a finding), from
        that watch's start.
    missing : tuple of (ndarray, ndarray, float, float) or None
        Where the residual went missing: x, y of how long (s), the dropout persistence line (s)
        and x of the marker where the channel was declared stopped.
    """

    residual: str
    smoothed: np.ndarray
    statistic_t: np.ndarray
    statistic: np.ndarray
    unit: str
    after: np.ndarray | None
    threshold_lines: tuple[float, ...]
    onset_lines: tuple[float, ...]
    alarm_line: float | None
    fired_s: float | None
    fired_value: float | None
    later_lines: tuple[float, ...] = ()
    later: tuple = ()
    missing: tuple | None = None


def _gid_x(ax, gid: str) -> list[float]:
    return [float(np.asarray(a.get_xdata())[0]) for a in ax.lines if a.get_gid() == gid]


def _describe(top, bottom, twin, name: str, unit: str) -> DetectorAxis:
    def lines(ax, gid):
        return [a for a in (ax.lines if ax is not None else ()) if a.get_gid() == gid]
    alarm, fired = _gid_x(bottom, "alarm"), _gid_x(bottom, "fired")
    (stat,) = lines(bottom, "statistic")
    missing = None
    if twin is not None:
        (m,) = lines(twin, "missing")
        (mth,) = lines(twin, "dropout_threshold")
        missing = (np.asarray(m.get_xdata(), float), np.asarray(m.get_ydata(), float),
                   float(np.asarray(mth.get_ydata())[0]), _gid_x(twin, "dropped")[0])
    return DetectorAxis(
        residual=name,
        smoothed=np.asarray(lines(top, "smoothed")[0].get_ydata(), dtype=float),
        statistic_t=np.asarray(stat.get_xdata(), dtype=float),
        statistic=np.asarray(stat.get_ydata(), dtype=float),
        unit=unit,
        after=(np.asarray(lines(bottom, "statistic_after")[0].get_ydata(), dtype=float)
               if lines(bottom, "statistic_after") else None),
        threshold_lines=tuple(sorted(float(np.asarray(a.get_ydata())[0])
                                     for a in lines(bottom, "threshold"))),
        onset_lines=tuple(_gid_x(bottom, "onset")),
        alarm_line=alarm[0] if alarm else None,
        fired_s=fired[0] if fired else None,
        fired_value=(float(np.asarray(lines(bottom, "fired")[0].get_ydata())[0])
                     if fired else None),
        later_lines=tuple(_gid_x(bottom, "later_alarm")),
        later=tuple((np.asarray(a.get_xdata(), float), np.asarray(a.get_ydata(), float))
                    for a in lines(bottom, "statistic_later")),
        missing=missing)


#: Residual units (the detector's names).
_RES_UNITS = {"r_u.left": "V", "r_u.right": "V", **{f"r_y.{c}": u for c, u in _UNITS.items()}}


class DiagnosisMismatch(ValueError):
    """The diagnosis given does not come from this run's residuals: the statistics the detector
    tests do not fire where ``diagnosis.json`` says (one line)."""


def decision_stages(columns, t, diagnosis: dict, extra) -> list:
    """The ``combined`` detector's statistics of a run (:meth:`analytic_model.detect.
    ResidualDetector.statistics`) with the thresholds of its ``diagnosis.json``, checked against
    it: each residual's statistic fires at its ``fired_s`` there, and the first watch alarms at
    ``alarm.first_s``. Raises :class:`DiagnosisMismatch` where not (the figure would show a
    decision other than the one recorded). Shared by the figures, ``examples/plot_residuals.py``
    and the video's chart."""
    from analytic_model.detect import combined
    res = diagnosis["residuals"]
    stages = combined.statistics(columns, t, {n: float(v["threshold"]) for n, v in res.items()},
                                 extra=extra)
    for n, v in res.items():
        st = stages[0].statistics.get(n)
        got = None if st is None else st.fired_s
        want = v.get("fired_s")
        # diagnosis.json rounds times to 9 decimals (json_time) and ticks are at least 1 ms
        # apart: 1e-6 s tells ticks apart and absorbs the rounding
        if (got is None) != (want is None) or (got is not None and abs(got - want) > 1e-6):
            raise DiagnosisMismatch(f"diagnosis.json says {n} fired at {want} s, its statistic "
                                    f"recomputed from the residuals fires at {got} s: the "
                                    f"diagnosis is not this run's, or an older detector's "
                                    f"(run the scenario again)")
    return stages


def folder_stages(run_dir: Path, diagnosis: dict | None = None) -> list:
    """:func:`decision_stages` of a run folder (``timeseries.csv``, ``summary.json``,
    ``diagnosis.json``; the detector's input as a campaign reads it,
    :func:`mujoco_rover.onboard_inputs.read_run_folder`), under the calibration of the rover
    that ran (``scenario.rover`` of summary.json), as ``mujoco-rover run`` diagnosed it.
    ``diagnosis``: the folder's diagnosis.json content, if already read. Raises a ValueError
    (one line): :class:`mujoco_rover.folders.RunFolderError`, an unknown rover, or
    :class:`DiagnosisMismatch`."""
    from .onboard_inputs import read_run_folder
    from .folders import DIAGNOSIS, SUMMARY, read_run
    from .rovers import calibration_context
    columns, t, extra, _ = read_run_folder(Path(run_dir))
    run = read_run(Path(run_dir), columns=["t"], require=(SUMMARY, DIAGNOSIS))
    scen = run.summary.get("scenario") if isinstance(run.summary, dict) else None
    rover = str((scen if isinstance(scen, dict) else {}).get("rover", "jackal"))
    with calibration_context(rover):
        return decision_stages(columns, t, diagnosis if diagnosis is not None else run.diagnosis,
                               extra)


@dataclass(frozen=True)
class _DetectorView:
    """What every detector panel of one run needs: the residuals, the statistics the detector
    tested (:func:`decision_stages`), firing times, onsets, alarm, warm-up."""

    t: np.ndarray
    dt: float
    raw: dict
    stages: list
    residuals: dict
    onsets: tuple
    alarm: float | None
    warm: float
    faults: tuple = ()
    #: the alarms after a finding (``isolation.later``: a later fault's), s
    later: tuple = ()

    @classmethod
    def of(cls, result: RunResult, diagnosis: dict) -> "_DetectorView":
        from analytic_model import evaluation

        from .onboard_inputs import detector_columns, detector_extra
        t = result.t
        dt = float(t[1] - t[0])
        raw = {n: np.asarray(result.extra[n], dtype=float) for n in evaluation.RESIDUALS}
        stages = decision_stages(detector_columns(result), t, diagnosis,
                                 detector_extra(result))
        return cls(t=t, dt=dt, raw=raw, stages=stages,
                   residuals=diagnosis["residuals"],
                   onsets=tuple(f["onset_s"] for f in diagnosis["faults_injected"]),
                   alarm=diagnosis["alarm"]["first_s"] if diagnosis["alarm"]["raised"] else None,
                   warm=diagnosis.get("evaluation", {}).get("warmup_s", evaluation.WARMUP_S),
                   faults=tuple(result.scenario.faults),
                   later=tuple(x["alarm_s"] for x in
                               (diagnosis.get("isolation") or {}).get("later", ())
                               if x.get("alarm_s") is not None))

    def alarm_residuals(self) -> list[str]:
        """The residual(s) whose firing raised the alarm."""
        if self.alarm is None:
            return []
        return [n for n, v in self.residuals.items()
                if v["fired_s"] is not None and abs(v["fired_s"] - self.alarm) < 1e-9]


#: The statistic's axes show it from 0 to this many times its threshold (a fault drives the
#: CUSUM to thousands of spread-ticks, which would flatten the crossing to a pixel); beyond it
#: the trace is clipped and the panel notes its peak.
STAT_SPAN = 2.5


def json_time(v):
    """A time as diagnosis.json writes it (:func:`analytic_model.detect.detectors.json_time`)."""
    from analytic_model.detect.detectors import json_time as jt
    return jt(v)


def _split(ax):
    """Replace the axes ``ax`` by two stacked axes in its cell (residual above, statistic
    below); returns them."""
    parent = ax.get_figure()
    gs = ax.get_subplotspec().subgridspec(2, 1, hspace=0.0, height_ratios=[1.0, 1.0])
    ax.remove()
    top = parent.add_subplot(gs[0])
    bottom = parent.add_subplot(gs[1], sharex=top)
    top.tick_params(labelbottom=False)
    return top, bottom


def _detector_panel(ax, view: _DetectorView, n: str, xlabel: bool = False) -> DetectorAxis:
    """Draw residual ``n`` as the detector decides on it, in ``ax``'s cell, as two stacked
    axes: above, in the residual's unit, the per-tick value (faint) and the detection signal the
    detector normalises (its trailing mean; a pose residual over the bounded horizon); below,
    the statistic it tests (the CUSUM, spread-ticks) against its threshold line, with a marker
    where it first passed it (``fired_s``), a later watch's statistic after a finding, and where
    the channel went missing how long, against the dropout persistence. Both carry the warm-up,
    the fault spans, onsets and alarms."""
    t, dt, alarm, warm = view.t, view.dt, view.alarm, view.warm
    top, bottom = _split(ax)
    st = view.stages[0].statistics[n]
    fired = view.residuals[n]["fired_s"]        # st.fired_s as diagnosis.json holds it
    settled = t >= warm
    sig, raw = st.signal, view.raw[n]
    unit = _RES_UNITS[n]
    # the residual's axes scaled to the detection signal after the warm-up (the per-tick
    # values, GENISA's start-up volts and the turn spikes, would flatten it: clipped)
    peak = float(np.nanmax(np.abs(sig[settled]))) if settled.any() else 0.0
    lim = 1.15 * peak if peak > 0 else 1.0
    top.plot(t, raw, color="0.55", lw=0.4, alpha=0.5, label="per tick")
    what = "bounded-horizon trailing mean" if n in ("r_y.x", "r_y.y", "r_y.psi") \
        else "trailing mean"
    top.plot(t, sig, color="C0", lw=1.2, gid="smoothed",
             label=f"{view.residuals[n]['window_s']:g} s {what} (detector's input)")
    top.axhline(0.0, color="0.4", lw=0.6)
    top.set_ylim(-lim, lim)
    top.set_ylabel(f"{n} ({unit})", fontsize=7)
    # the statistic and its threshold line
    th = st.threshold
    hi = STAT_SPAN * th
    # Solid up to the tick it fired; after it, faint: the residual has fired, and its statistic
    # decides nothing more in this watch (a later watch, after a finding, starts its own), so a
    # later return across the line is not a firing.
    k_end = len(t) if st.fired_k is None else st.fired_k + 1
    bottom.plot(t[:k_end], st.value[:k_end], color="C2", lw=1.2, gid="statistic",
                label="CUSUM statistic")
    if k_end < len(t):
        bottom.plot(t[k_end - 1:], st.value[k_end - 1:], color="C2", lw=0.8, alpha=0.35,
                    gid="statistic_after", label="after it fired")
    bottom.axhline(th, color="k", lw=1.0, ls="--", gid="threshold", label=f"threshold {th:.4g}")
    for stage in view.stages[1:]:
        later = stage.statistics.get(n)
        if later is not None:
            k = later.start_k
            bottom.plot(t[k:], later.value[k:], color="C4", lw=1.0, ls="-.",
                        gid="statistic_later", label="later watch's CUSUM")
    peak_g = float(np.max(st.value)) if len(st.value) else 0.0
    if peak_g > hi:
        bottom.text(0.995, 0.96, f"peak {peak_g:.3g}, clipped", transform=bottom.transAxes,
                    ha="right", va="top", fontsize=6.5, color="0.3")
    bottom.set_ylim(0.0, hi)
    bottom.set_ylabel(f"CUSUM ({st.unit})", fontsize=7)
    twin = None
    miss = view.stages[0].missing.get(n)
    if miss is not None:
        twin = bottom.twinx()
        twin.plot(t, miss.value, color="C5", lw=1.0, gid="missing", label="missing for (s)")
        twin.axhline(miss.threshold, color="C5", lw=1.0, ls=":", gid="dropout_threshold")
        # its line at a quarter of the height, clear of the CUSUM's threshold (at 1 / STAT_SPAN)
        twin.set_ylim(0.0, 4.0 * miss.threshold)
        twin.plot([json_time(miss.fired_s)], [miss.value[miss.fired_k]], "s", ms=6, mfc="C5", mec="k",
                  mew=0.8, zorder=5, gid="dropped")
        twin.set_ylabel("missing (s)", fontsize=7, color="C5")
        twin.tick_params(labelsize=6)
    for a in (top, bottom):
        a.axvspan(0.0, warm, color="0.85", alpha=0.5, lw=0, zorder=0)
        shade_faults(a, view.faults, float(t[-1]) + dt, legend=False)
        # The onset over the alarm line: an alarm a fraction of a second after the onset (a
        # pixel at this scale) would hide it otherwise.
        if alarm is not None:
            a.axvline(alarm, color="red", lw=1.3, gid="alarm", zorder=3)
        for x in view.later:
            a.axvline(x, color="red", lw=1.1, ls=":", gid="later_alarm", zorder=3)
        for o in view.onsets:
            a.axvline(o, color="C1", lw=1.1, ls="--", gid="onset", zorder=4)
        a.tick_params(labelsize=7)
        a.grid(alpha=0.3)
        a.set_xlim(float(t[0]), float(t[-1]))
    if xlabel:
        bottom.set_xlabel("time (s)")
    if fired is not None:
        ax_f = bottom
        ax_f.plot([fired], [min(st.value[st.fired_k], hi)], "o", ms=7, mfc="red", mec="k",
                  mew=0.8, zorder=5, gid="fired", label="fired")
        why = " - raised the alarm" if n in view.alarm_residuals() else ""
        top.set_title(f"{n}: FIRED at {fired:.2f} s{why}", fontsize=9, loc="left",
                      color="red", fontweight="bold")
    elif miss is not None:
        why = " - raised the alarm" if alarm is not None and abs(miss.fired_s - alarm) < 1e-9 \
            else ""
        top.set_title(f"{n}: STOPPED REPORTING, declared at {miss.fired_s:.2f} s{why}",
                      fontsize=9, loc="left", color="C5", fontweight="bold")
    else:
        top.set_title(f"{n}: not fired (peak {peak_g:.3g} of {th:.4g} {st.unit})", fontsize=9,
                      loc="left", color="0.3")
    return _describe(top, bottom, twin, n, st.unit)


def _detector_key(ax, warm: float, fontsize: float = 8.5, faults=(), later: bool = False,
                  ncol: int = 1, missing: bool = False) -> None:
    """The detector panels' key on an empty axes: one proxy artist per mark."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    ax.axis("off")
    handles = [
        Line2D([], [], color="0.55", lw=0.6, label="per-tick residual (upper axes, its unit)"),
        Line2D([], [], color="C0", lw=1.4, label="trailing mean (the detector's input)"),
        Line2D([], [], color="C2", lw=1.4,
               label="CUSUM statistic the detector tests\n(lower axes, spread-ticks; faint "
                     "once fired)"),
        Line2D([], [], color="k", lw=1.0, ls="--", label="its threshold"),
        Patch(color="0.8", label=f"warm-up, ignored (< {warm:g} s)"),
        Line2D([], [], color="C1", lw=1.1, ls="--", label="injected fault onset"),
        *[Patch(color=_SPAN_COLOURS[i % len(_SPAN_COLOURS)], alpha=0.3,
                label=f"active: {fault_label(f)}") for i, f in enumerate(faults)],
        Line2D([], [], color="red", lw=1.3, label="alarm (first residual fired)"),
        *([Line2D([], [], color="red", lw=1.1, ls=":", label="later alarm (after a finding)"),
           Line2D([], [], color="C4", lw=1.0, ls="-.",
                  label="later watch's CUSUM (from its start)")] if later else []),
        Line2D([], [], color="red", marker="o", mec="k", ls="", ms=7,
               label="fired: the statistic first\npasses its threshold"),
        *([Line2D([], [], color="C5", marker="s", mec="k", ms=6, lw=1.0,
                  label="missing for (s, right axis): stopped\nat the dotted line "
                        "(dropout persistence)")] if missing else [])]
    ax.legend(handles=handles, loc="center", fontsize=fontsize, frameon=False, ncol=ncol)


def plot_detector(result: RunResult, diagnosis: dict, path: Path | None) -> dict[str, DetectorAxis]:
    """The detector's view of a run: every monitored residual as the detector sees it.

    One panel per residual of :data:`analytic_model.evaluation.RESIDUALS`, two stacked axes
    (:func:`_detector_panel`): above, its per-tick value (faint) and the detector's input signal
    (the trailing mean over ``WINDOW_S``; the pose residuals over the bounded horizon) in the
    residual's unit; below, the statistic the detector tests (its CUSUM, spread-ticks) against
    its threshold line, from :func:`decision_stages` (the detector's own arrays, checked against
    ``diagnosis``). Both show the warm-up the detector ignores (grey), the injected fault
    onset(s) (orange, dashed) and the alarm instant (red). A residual that fired
    (``diagnosis["residuals"][name]["fired_s"]``) carries a marker on its statistic there, the
    first tick it passes the line, and a red title; the one that raised the alarm (fired at
    ``diagnosis["alarm"]["first_s"]``) says so.

    Parameters
    ----------
    result : RunResult
        A run with the onboard FDI columns (``result.extra``).
    diagnosis : dict
        Its ``diagnosis.json`` content (:func:`mujoco_rover.output.diagnose`): thresholds,
        firing times, alarm. :class:`DiagnosisMismatch` if the run's statistics do not fire
        where it says.
    path : Path or None
        The PNG to write (None: draw only, for tests).

    Returns
    -------
    dict of str -> DetectorAxis
        Per residual, what was drawn, read back from the axes' artists.
    """
    from analytic_model import evaluation
    plt = _plt()
    view = _DetectorView.of(result, diagnosis)
    alarm, warm = view.alarm, view.warm
    # Rows as the detector groups them: input residuals (and the key), velocity, pose.
    rows = (evaluation.INPUT_RESIDUALS, evaluation.VELOCITY_RESIDUALS, evaluation.POSE_RESIDUALS)
    ncol = max(len(r) for r in rows)
    fig, grid = plt.subplots(len(rows), ncol, figsize=(15, 12.0), dpi=110, sharex=True,
                             squeeze=False)
    placed = [(grid[i, j], n) for i, r in enumerate(rows) for j, n in enumerate(r)]
    spare = [grid[i, j] for i, r in enumerate(rows) for j in range(len(r), ncol)]
    out: dict[str, DetectorAxis] = {}
    for ax, n in placed:
        row = next(j for j, r in enumerate(rows) if n in r)
        out[n] = _detector_panel(ax, view, n, xlabel=row == len(rows) - 1)
    verdict = (f"alarm at {alarm:.2f} s" if alarm is not None else "no alarm")
    if diagnosis.get("diagnosis"):
        # every finding, in order of onset (a later fault: docs/detection.md, "Several faults")
        verdict += "; diagnosed " + ", then ".join(
            f"{f['location']} "
            + (f"{f['magnitude']:+.2f}" if f.get("magnitude") is not None
               else f.get("kind", "unknown"))
            + f" from {f['residual']}" for f in diagnosis["diagnosis"])
    elif alarm is not None:
        verdict += "; not isolated"
    if spare:
        _detector_key(spare[0], warm, faults=view.faults, later=bool(view.later),
                      missing=bool(view.stages[0].missing))
        for ax in spare[1:]:
            ax.set_visible(False)
    fig.suptitle(f"{result.scenario.name}: the detector's view ({_fault_note(result)}; {verdict})",
                 fontsize=11)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path)
    plt.close(fig)
    return out


def write_figures(result: RunResult, folder: Path, diagnosis: dict | None = None) -> list[str]:
    """Write every figure of a run into ``folder``; returns the file names.

    ``diagnosis`` (the run's ``diagnosis.json`` content) adds ``detector.png``
    (:func:`plot_detector`)."""
    plot_trajectory(result, folder / "trajectory.png")
    plot_voltages(result, folder / "voltages.png")
    names = ["trajectory.png", "voltages.png"]
    if "r_y.x" in result.extra:
        plot_output_residuals(result, folder / "output_residuals.png", diagnosis=diagnosis)
        names.append("output_residuals.png")
    if "r_u.left" in result.extra:
        plot_input_residuals(result, folder / "input_residuals.png", diagnosis=diagnosis)
        names.append("input_residuals.png")
    if diagnosis is not None:
        plot_detector(result, diagnosis, folder / "detector.png")
        names.append("detector.png")
    return names
