"""The strip chart beside the 3D view (:class:`_Chart`): what the detector sees up to the
cursor, drawn once with matplotlib (Agg) and painted per frame by array copies.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

# The chart draws the very filter the detector's thresholds apply to.
from analytic_model.evaluation import WINDOW_S, trailing_mean

from .reader import _fault_label, _fault_spec, _num, _Run

#: Trailing-mean window of the input residuals on the chart when diagnosis.json gives none, s
#: (as in plots.py). A residual with a ``window_s`` in diagnosis.json is drawn as that trailing
#: mean, the value its threshold applies to (the output residuals, smooth, are drawn per tick
#: otherwise).
RU_WINDOW_S = 1.0
#: Chart title text height as a share of the frame height, and its floor in pixels (10 px at
#: 360p; legends and tick labels are 0.85 and 0.8 of it).
CHART_FONT_FRAC = 0.028
CHART_FONT_MIN_PX = 9.0
#: The statistic panels show the CUSUM over its threshold from 0 to this (the line at 1: the
#: residual fires where its trace first passes it); a fault drives it to hundreds, clipped.
STAT_TOP = 2.5



@dataclass
class _Label:
    """An event's label on the chart, placed by :func:`_place_labels` once the layout is fixed.

    ``anchor`` is (time s, value) of what it names (value None: ``slot`` places it, counted
    from the top of its axes from 0, from the bottom from -1); ``radius`` the px its marker
    takes beside the anchor; ``arts`` the event's artists, which the label joins."""

    text: str
    colour: str
    time: float
    arts: list
    ax: object
    anchor: tuple
    radius: float
    slot: int | None = None
    fontsize: float = 0.0


def _text_width(fig, renderer, text: str, fontsize: float) -> float:
    t = fig.text(0.0, 0.0, text, fontsize=fontsize)
    w = t.get_window_extent(renderer).width
    t.remove()
    return w


def _wrap(fig, renderer, words: list[str], sep: str, fontsize: float, width: float) -> list[str]:
    """``words`` joined by ``sep`` into lines no wider than ``width`` px (a word wider than that
    is a line of its own)."""
    lines: list[str] = []
    for w in words:
        if lines and _text_width(fig, renderer, lines[-1] + sep + w, fontsize) <= width:
            lines[-1] += sep + w
        else:
            lines.append(w)
    return [ln.strip() for ln in lines if ln.strip()]


def _overlap(a, b, gap: float) -> bool:
    return a[0] < b[2] + gap and b[0] < a[2] + gap and a[1] < b[3] + gap and b[1] < a[3] + gap


def _clear_of_bands(right: float, w: float, bands, gap: float) -> float:
    """The right edge at or left of ``right`` of a box ``w`` wide that crosses no band."""
    moved = True
    while moved:
        moved = False
        for _, _, x0, x1 in bands:
            if right - w < x1 + gap and right > x0 - gap:
                right, moved = x0 - gap, True
    return right


def _place_labels(labels: list[_Label], bands, renderer, font: float, cursor_left):
    """Draw each label left of what it names (what is left of the cursor has happened, so the
    cursor never crosses a label drawn at its time), clear of the vertical lines (``bands``:
    ``(kind, time, x0, x1)`` px) and of the labels placed before it: moved up or down a row in
    its axes, else further left (over the tick labels if need be). A label with no room left (too early in the run) goes right of
    its anchor. Returns ``(time, text, (x0, y0, x1, y1))`` per label, display px (origin
    bottom-left)."""
    gap = max(2.0, 0.25 * font)
    placed: list[tuple] = []
    out = []
    for lab in labels:
        fs = lab.fontsize or 0.85 * font
        pad = 0.1 * fs
        ann = lab.ax.annotate(lab.text, (0.0, 0.0), xycoords="figure pixels", ha="left",
                              va="bottom", fontsize=fs, fontweight="bold", color=lab.colour,
                              zorder=7, annotation_clip=False,
                              bbox=dict(boxstyle="square,pad=0.1", fc="white", ec="none"))
        ext = ann.get_window_extent(renderer)
        w, h = ext.width + 2 * pad, ext.height + 2 * pad
        box = lab.ax.get_window_extent(renderer)
        xa = lab.ax.transData.transform((lab.anchor[0], 0.0))[0]
        right = min(xa - lab.radius - gap, cursor_left(lab.time) - gap)
        if lab.slot is None:
            yc = lab.ax.transData.transform(lab.anchor)[1]
        elif lab.slot >= 0:
            yc = box.y1 - gap - 0.5 * h - lab.slot * (h + gap)
        else:
            yc = box.y0 + gap + 0.5 * h + (-lab.slot - 1) * (h + gap)
        yc = float(np.clip(yc, box.y0 + 0.5 * h, box.y1 - 0.5 * h))
        steps = [0] + [s * k for k in range(1, 8) for s in (1, -1)]
        spot = None
        for _ in range(len(placed) + len(bands) + 2):
            right = _clear_of_bands(right, w, bands, gap)
            if right - w < 1.0:       # over the tick labels if need be, not off the chart
                break
            for st in steps:
                y = yc + st * (h + gap)
                if y - 0.5 * h < box.y0 or y + 0.5 * h > box.y1:
                    continue
                cand = (right - w, y - 0.5 * h, right, y + 0.5 * h)
                if not any(_overlap(cand, b, gap) for b in placed):
                    spot = cand
                    break
            if spot is not None:
                break
            in_way = [b[0] for b in placed if b[2] > right - w - gap and b[0] < right + gap]
            if not in_way:
                break
            right = min(in_way) - gap
        if spot is None:
            x0 = xa + lab.radius + gap
            spot = (x0, yc - 0.5 * h, x0 + w, yc + 0.5 * h)
        placed.append(spot)
        ann.xy = ann.xyann = (spot[0] + pad, spot[1] + pad)
        lab.arts.append(ann)
        out.append((lab.time, lab.text, spot))
    return out


class _Chart:
    """The strip chart of the residuals as the detector sees them, revealed up to the cursor.

    With the detector's statistics (``run.stages``, :func:`mujoco_rover.plots.decision_stages`),
    four panels: the input residuals ``r_u.left, r_u.right`` in volts (per tick, faint, and the
    detector's input signal, their trailing mean), then the statistic the detector tests for
    the input, the velocity (``r_y.u, r_y.v, r_y.r``) and the pose residuals (``r_y.x, r_y.y,
    r_y.psi``): each residual's CUSUM divided by its threshold, so the line at 1 is every
    threshold and a trace fires where it first passes it (``values`` holds what is drawn,
    ``stat_line`` the line); after a finding, the later watch's the same way from its start
    (dash-dot, ``later_values``), and for a channel that stopped how long it has been missing
    over the dropout persistence (dotted, ``missing_values``), with a square where it was
    declared stopped. Without them (an older folder), three panels: the input residuals
    and the output residuals' trailing means (``window_s`` of diagnosis.json, else the
    detector's :data:`~analytic_model.evaluation.WINDOW_S`), over a residual-unit threshold
    where the folder gives one. Every residual the detector watches is drawn, so the ones that
    fire are.

    Drawn once with matplotlib (Agg) as three layers: the static frame (axes, thresholds,
    legends, warm-up), the same with the traces, and one overlay per event (a fault onset, the
    alarm, a residual firing: ``(time, pixels)``). A frame at time ``t`` shows the traces only
    left of the cursor (whose width covers a trace's half line width, so no pixel of later data
    shows) and the overlays of the events at or before ``t``: nothing of the future.

    The events' labels (ALARM, an onset's fault, a residual's name) are placed once the layout is
    fixed (:func:`_place_labels`): left of what they name, clear of the lines and of each
    other; ``labels`` lists ``(time, text, box)`` and ``bands`` the lines' columns, px. The title
    and its key are wrapped to the width (``title_lines``).

    Sizes scale with the frame: panel titles are :data:`CHART_FONT_FRAC` of the frame height
    (at least :data:`CHART_FONT_MIN_PX`), legends and tick labels 0.85 and 0.8 of that, lines a
    fixed share of the height.
    """

    def __init__(self, run: _Run, width: int, height: int):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.lines import Line2D

        self.w, self.h = width, height
        # 72 dpi: one point is one pixel, so the sizes below are in pixels.
        font = max(CHART_FONT_MIN_PX, CHART_FONT_FRAC * height)
        lw = max(1.0, height / 360.0)          # a trace: 1 px at 360p, 2 px at 720p
        fig = Figure(figsize=(width / 72.0, height / 72.0), dpi=72.0, facecolor="white")
        self.fig = fig
        canvas = FigureCanvasAgg(fig)
        c, t = run.cols, run.cols["t"]
        dt = run.dt

        def smooth(name: str) -> np.ndarray:
            win = run.windows.get(name, WINDOW_S.get(name, RU_WINDOW_S))
            return trailing_mean(c[name], max(1, int(round(win / dt))))

        warm = run.warmup_s
        settled = t >= (warm if warm is not None else RU_WINDOW_S)
        if not settled.any():
            settled = np.ones(len(t), bool)

        def lim(ax, series, ths):
            vals = np.concatenate([s[settled & np.isfinite(s)] for s in series])
            lo, hi = (np.percentile(vals, [0.5, 99.5]) if len(vals) else (0.0, 0.0))
            if ths:
                lo, hi = min(lo, -1.25 * max(ths)), max(hi, 1.25 * max(ths))
            lo, hi = min(lo, 0.0), max(hi, 0.0)
            pad = 0.1 * (hi - lo) if hi > lo else 1.0
            ax.set_ylim(lo - pad, hi + pad)

        ins = (("r_u.left", "left", "C0"), ("r_u.right", "right", "C3"))
        vel = (("r_y.u", "u", "C0"), ("r_y.v", "v", "C3"), ("r_y.r", "r", "C2"))
        pose = (("r_y.x", "x", "C0"), ("r_y.y", "y", "C3"), ("r_y.psi", "psi", "C2"))
        stats = run.stages[0].statistics if run.stages else None
        if stats is not None:
            # The decision: the input residuals in volts (the detector's input signal), then
            # every residual's statistic, the CUSUM the detector tests, over its threshold.
            groups = [("input (V)", ins, "volts"),
                      ("input: CUSUM / threshold", ins, "stat"),
                      ("velocity: CUSUM / threshold", vel, "stat"),
                      ("pose: CUSUM / threshold", pose, "stat")]
        else:
            # A folder without the detector's statistics (no diagnosis.json of today's form):
            # the residuals' trailing means, over the level given, else in their units.
            groups = [("input (V)", ins, "volts")]
            for title, units, names in (("velocity", "m/s, rad/s", vel), ("pose", "m, rad", pose)):
                names = tuple(x for x in names if x[0] in c)   # an older run may lack r_y.u, v, r
                rel = all(n in run.thresholds for n, _, _ in names)
                if names:
                    groups.append((title + (" / threshold" if rel else f" ({units})"), names,
                                   "rel" if rel else "units"))
        axes = fig.subplots(len(groups), 1, sharex=True)
        data, events = [], []        # artists of the traces; (time, [artists], kind) of the events
        labels: list[_Label] = []    # the events' labels, placed after the layout
        self.drawn: dict[str, int] = {}     # residual -> panel index
        self.values: dict[str, np.ndarray] = {}   # residual -> the y drawn
        #: the statistic panels' line (statistic over threshold: 1) and their upper limit
        self.stat_line, self.stat_top = 1.0, STAT_TOP
        #: residual -> [(first tick, y drawn)] of each later watch (after a finding)
        self.later_values: dict[str, list] = {}
        #: residual -> y drawn of how long it has been missing over the dropout persistence
        self.missing_values: dict[str, np.ndarray] = {}

        for i, (ax, (title, names, mode)) in enumerate(zip(axes, groups)):
            series, ths = [], []
            for n, label, col in names:
                if mode == "stat":
                    st = stats[n]
                    # clipped just above the panel's top, so the trace leaves it there
                    y = np.minimum(st.value / st.threshold, 1.02 * STAT_TOP)
                elif stats is not None:
                    y = stats[n].signal
                else:
                    y = smooth(n)
                th = run.thresholds.get(n) if stats is None else None
                if mode == "rel":
                    y = y / th
                if n.startswith("r_u.") and mode != "stat":
                    data.extend(ax.plot(t, c[n], color=col, lw=0.5 * lw, alpha=0.3))
                if mode == "stat" and stats[n].fired_k is not None:
                    # solid up to its firing, faint after: it decides nothing more (as in the
                    # figures), so a later return across the line is not a firing
                    k = stats[n].fired_k + 1
                    data.extend(ax.plot(t[:k], y[:k], color=col, lw=1.5 * lw, label=label))
                    data.extend(ax.plot(t[k - 1:], y[k - 1:], color=col, lw=0.8 * lw, alpha=0.35))
                else:
                    data.extend(ax.plot(t, y, color=col, lw=1.5 * lw, label=label))
                series.append(y)
                if mode == "stat" or stats is None:
                    self.drawn[n], self.values[n] = i, y
                if th is not None and mode == "volts":
                    ths.append(th)
                    for s in (-1, 1):
                        ax.axhline(s * th, color=col, lw=lw, ls="--", alpha=0.9)
                f = run.fired.get(n)
                if f is not None and (mode == "stat" or stats is None):
                    k = min(int(round(f / dt)), len(t) - 1)
                    mark = ax.plot([f], [y[k]], "o", ms=4.0 * lw + 3, mfc=col, mec="black",
                                   mew=lw, zorder=6)
                    arts = list(mark)
                    events.append((f, arts, "fired"))
                    # its name, placed once the layout is fixed (_place_labels)
                    labels.append(_Label(n, col, f, arts, ax, (f, y[k]), 0.5 * (4.0 * lw + 3)))
                if mode == "stat":
                    # after a finding, the later watch's statistic from its start (dash-dot);
                    # a channel that stopped, how long it has been missing over the dropout
                    # persistence (dotted, line at 1 too) and a square where it was declared
                    for stage in run.stages[1:]:
                        later = stage.statistics.get(n)
                        if later is not None:
                            k0 = later.start_k
                            yl = np.minimum(later.value / later.threshold, 1.02 * STAT_TOP)
                            data.extend(ax.plot(t[k0:], yl[k0:], color=col, lw=lw, ls="-."))
                            self.later_values.setdefault(n, []).append((k0, yl))
                    miss = run.stages[0].missing.get(n)
                    if miss is not None:
                        ym = np.minimum(miss.value / miss.threshold, 1.02 * STAT_TOP)
                        data.extend(ax.plot(t, ym, color=col, lw=lw, ls=":"))
                        self.missing_values[n] = ym
                        f = float(t[miss.fired_k])
                        mark = ax.plot([f], [ym[miss.fired_k]], "s", ms=4.0 * lw + 3, mfc=col,
                                       mec="black", mew=lw, zorder=6)
                        events.append((f, list(mark), "fired"))
                        labels.append(_Label(f"{n} stopped", col, f, list(mark), ax,
                                             (f, ym[miss.fired_k]), 0.5 * (4.0 * lw + 3)))
            if mode == "rel":
                ths = [1.0]
                for s in (-1, 1):
                    ax.axhline(s, color="0.25", lw=lw, ls="--")
            if mode == "stat":
                ax.axhline(1.0, color="0.15", lw=lw, ls="--")
                ax.set_ylim(-0.08 * STAT_TOP, STAT_TOP)
            elif names:
                lim(ax, series, ths)
            if warm is not None:
                ax.axvspan(0.0, warm, color="0.88", lw=0, zorder=0)
            # Each fault's active intervals, shaded with the traces (drawn up to the cursor
            # only: a span shows as it happens), under them.
            data[:0] = self._fault_spans(ax, run)
            ax.set_title(title, fontsize=font, loc="left", pad=0.3 * font)
            ax.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=3, fontsize=0.85 * font,
                      frameon=False, borderaxespad=0.0, handlelength=1.0, handletextpad=0.3,
                      columnspacing=0.6, borderpad=0.1)
            ax.tick_params(labelsize=0.8 * font, width=0.6 * lw, length=2 * lw, pad=1)
            ax.grid(alpha=0.3, lw=0.6 * lw)
        for a in axes:
            a.set_xlim(0.0, run.duration_s)
        axes[-1].set_xlabel("simulation time (s)", fontsize=0.85 * font, labelpad=1)
        specs = [_fault_spec(f) for f in run.faults]
        if len(run.faults) > 1 and all(specs):    # several: kind and location (spans labelled)
            faults = ", ".join(f"{f.kind}: {f.location}" for f in specs)
        else:
            faults = ", ".join((f"{spec.kind}: " if spec else "") + _fault_label(f)
                               for spec, f in zip(specs, run.faults)) or "no fault"
        key = (["orange: onset", "red: alarm"] + (["grey: warm-up"] if warm is not None else [])
               + (["shaded: fault active"] if run.faults else []))
        renderer = canvas.get_renderer()
        # The title and the key, wrapped to the chart's width (a line of it too long for a
        # narrow chart was cut at both edges).
        tsize = 0.85 * font
        lines = (_wrap(fig, renderer, f"{run.name} ({faults})".split(" "), " ", tsize,
                       width - 0.6 * font)
                 + _wrap(fig, renderer, key, ", ", tsize, width - 0.6 * font))
        self.title_lines = lines
        fig.suptitle("\n".join(lines), fontsize=tsize, linespacing=1.1)
        with warnings.catch_warnings():
            # A chart a few dozen pixels high (a thumbnail, --size 160x90) has no room for its
            # panels' labels: tight_layout then keeps the axes where they are and warns, which
            # is no news to the user who asked for that size (the frames are still drawn).
            warnings.filterwarnings("ignore", "Tight layout not applied", UserWarning)
            fig.tight_layout(rect=(0, 0, 1, 1), pad=0.3, h_pad=0.2)
        # the suptitle's lines: leave them their room above the first title
        top = 1.0 - (len(lines) * 1.2 * tsize + 1.5 * font) / height
        fig.subplots_adjust(top=top)

        # Vertical marks across all panels (figure coordinates), from the top of the first
        # axes to the bottom of the last.
        y_top = axes[0].get_position().y1
        y_bot = axes[-1].get_position().y0
        x_of = axes[0].transData
        fig_x = fig.transFigure.inverted()
        bands = []                   # (kind, time, x0, x1): the lines' columns, px

        def vline(x_s, kind, **kw):
            xp = x_of.transform((x_s, 0.0))[0]
            half = 0.5 * kw["lw"] + 1.0
            bands.append((kind, float(x_s), xp - half, xp + half))
            xf = fig_x.transform((xp, 0.0))[0]
            return fig.add_artist(Line2D([xf, xf], [y_bot, y_top], transform=fig.transFigure,
                                         **kw))
        from ..plots import _SPAN_COLOURS
        for i, f in enumerate(run.faults):
            onset = _num(f.get("onset_s"), math.nan)
            if math.isfinite(onset):
                arts = [vline(onset, "onset", color="C1", lw=lw, ls="--", zorder=5)]
                spec = _fault_spec(f)
                if spec is not None:
                    # The span's label, kind and location in its colour, left of the onset
                    # (drawn at the onset whole: right of it, it would show the future).
                    labels.insert(0, _Label(
                        f"{spec.kind}: {spec.location}", _SPAN_COLOURS[i % len(_SPAN_COLOURS)],
                        onset, arts, axes[0], (onset, None), 0.0, slot=-(1 + i),
                        fontsize=0.8 * font))
                events.append((onset, arts, "onset"))
        if run.alarm_s is not None:
            alw = max(3.0, 1.5 * lw + 1.5)  # >= 3 px, so it survives yuv420p's half-res chroma
            arts = [vline(run.alarm_s, "alarm", color="red", lw=alw, zorder=5)]
            labels.insert(0, _Label("ALARM", "red", run.alarm_s, arts, axes[0],
                                    (run.alarm_s, None), 0.0, slot=0))
            events.append((run.alarm_s, arts, "alarm"))
        self.bands = bands
        self.cursor_px = int(math.ceil(0.75 * lw)) + 1
        tr = axes[0].transData
        self.px0 = tr.transform((0.0, 0.0))[0]
        self.px_per_s = (tr.transform((run.duration_s, 0.0))[0] - self.px0) / run.duration_s
        self.labels = _place_labels(labels, bands, renderer, font,
                                    lambda s: self.px0 + self.px_per_s * s - self.cursor_px - 1)

        # The layers: the static frame drawn once, then each layer's artists drawn alone on a
        # copy of it (matplotlib's blitting: restore the frame, draw the artists, read back).
        every = data + [a for _, arts, _ in events for a in arts]
        for a in every:
            a.set_visible(False)
        canvas.draw()
        frame = canvas.copy_from_bbox(fig.bbox)
        self.base = self._read(canvas)

        def layer(arts) -> np.ndarray:
            canvas.restore_region(frame)
            for a in arts:
                a.set_visible(True)
                fig.draw_artist(a)
                a.set_visible(False)
            return self._read(canvas)
        self.full = layer(data)
        # (time, rows, cols, pixels) in time order, the onsets last: painted in this order, an
        # onset shows above an alarm line a pixel from it
        self.events = []
        renderer = canvas.get_renderer()
        for when, arts, _ in sorted(events, key=lambda e: (e[2] == "onset", e[0])):
            img = layer(arts)
            mask = (img != self.base).any(axis=2)
            for a in arts:      # a label's white box too (it hides the traces under the text)
                patch = getattr(a, "get_bbox_patch", lambda: None)()
                if patch is not None:
                    x0, y0, x1, y1 = patch.get_window_extent(renderer).extents
                    mask[max(0, int(height - y1)):max(0, int(math.ceil(height - y0))),
                         max(0, int(x0)):max(0, int(math.ceil(x1)))] = True
            rr, cc = np.nonzero(mask)
            self.events.append((float(when), rr, cc, img[rr, cc]))
        self.axes = axes
        # Pixel geometry: rows of the panels (display origin is bottom-left); x of a time
        # (px0, px_per_s) and the cursor's half width (cursor_px: it covers the half width of
        # the widest trace and its antialiasing pixel, so every data pixel left of it belongs
        # to a time before the cursor's) are set above, before the labels are placed.
        self.rows = (int(np.clip(round(height - y_top * height), 0, height)),
                     int(np.clip(round(height - y_bot * height), 0, height)))

    @staticmethod
    def _fault_spans(ax, run: _Run) -> list:
        """Shade every fault's active intervals on ``ax`` (the figures' colours, kind and spec
        in the legend of the first panel); returns the patches."""
        from ..faults import MAX_SPANS
        from ..plots import _SPAN_COLOURS
        patches = []
        for i, rec in enumerate(run.faults):
            spec = _fault_spec(rec)
            if spec is None:
                continue
            spans = spec.intervals(run.duration_s)
            hatch = None
            if len(spans) > MAX_SPANS:
                spans, hatch = [(spans[0][0], spans[-1][1])], "//"
            for a, b in spans:
                patches.append(ax.axvspan(a, b, color=_SPAN_COLOURS[i % len(_SPAN_COLOURS)],
                                          alpha=0.15, lw=0, zorder=0, hatch=hatch))
        return patches

    def _read(self, canvas) -> np.ndarray:
        img = np.asarray(canvas.buffer_rgba())[..., :3]
        out = np.full((self.h, self.w, 3), 255, dtype=np.uint8)
        hh, ww = min(self.h, img.shape[0]), min(self.w, img.shape[1])
        out[:hh, :ww] = img[:hh, :ww]
        return out

    def cursor_x(self, t: float) -> int:
        """Pixel column of time ``t`` (the cursor's centre)."""
        return min(max(int(round(self.px0 + self.px_per_s * t)), 0), self.w)

    def shown_events(self, t: float) -> list[float]:
        """Times of the events (onsets, alarm, firings) drawn at time ``t``."""
        return [e[0] for e in self.events if e[0] <= t]

    def paint(self, out: np.ndarray, t: float) -> None:
        """Write the chart at time ``t`` into ``out`` (h, w, 3)."""
        xc = self.cursor_x(t)
        cw = self.cursor_px
        out[:] = self.base
        out[:, :max(xc - cw, 0)] = self.full[:, :max(xc - cw, 0)]
        for when, rr, cc, px in self.events:
            if when <= t:
                out[rr, cc] = px
        r0, r1 = self.rows
        out[r0:r1, max(xc - cw, 0):xc + cw] = (30, 30, 30)
