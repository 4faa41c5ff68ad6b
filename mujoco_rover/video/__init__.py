"""Offscreen video of a finished run (issue 6): ``video.mp4`` from ``timeseries.csv`` and
``summary.json``, without re-simulating.

Each frame shows, on the left (62 % of the width), the MuJoCo scene seen by a camera that
follows the rover:

- the rover (the MJCF, yellow) at its true pose ``x.x, x.y, x.psi``; its wheels turn with the
  side speeds ``x.u -/+ x.r * track / 2`` (cosmetic);
- the waypoints as posts with translucent discs of their circles of acceptance (light grey
  ahead, orange the active one, dark grey once reached) and the path driven so far (a white
  ribbon);
- the open-loop parallel model ``yhat_ol.x, yhat_ol.y, yhat_ol.psi`` as a translucent cyan
  "ghost" rover (slightly larger than the rover, so the two never z-fight), with its path in
  green (the model's colour in ``plots.py``): after an input fault the model "veers" away from
  the rover;
- the pose the sensors report, ``y.x, y.y, y.psi``, as a red sphere on a post with a heading
  arrow (a sensor fault on x shows as a marker 1 m away from the rover);
- as text: the simulation time, for an FDIR run (an ``fdir.mode`` column) the mode banner
  (:func:`.reader.mode_banner`: ``NOMINAL``, ``DEAD RECKONING x`` ...), the fault (and whether it is active yet), the model's distance
  from the rover (the ghost leaves the view beyond 5 m), and once raised the FDI alarm and the
  isolated fault of ``diagnosis.json``;
- once the ghost is out of the view, a cyan arrowhead at the frame's edge pointing at it, with
  its distance;

and on the right a strip chart of what the detector sees (:class:`_Chart`): the input residuals
``r_u.left, r_u.right`` (V; per tick, faint, and their trailing mean) with their thresholds
(dashed, +-), and the velocity (``r_y.u, r_y.v, r_y.r``) and pose (``r_y.x, r_y.y, r_y.psi``)
residuals as trailing means over the detector's windows divided by their thresholds (dashed
+-1: the threshold), the detector's warm-up (grey), the fault onsets (orange, dashed), the
alarm instant (red, "ALARM"), a dot and the residual's name where each residual fired
(``diagnosis.json``), and a time cursor. Only what has happened is drawn: the traces up to the
cursor, the marks from their time on. Each label sits left of what it names (so the cursor never
crosses it), clear of the vertical lines and the other labels; the title and key wrap to the
chart's width. Text and lines scale with the frame height.

Frame ``i`` shows the simulation time ``t_i = i * speedup / fps`` and samples the last tick at or
before it; a run of ``duration = ticks * control_period_s`` gives ``floor(duration * fps /
speedup)`` frames. The camera's framing (distance, offset towards the ghost) is a low-pass
filtered function of the 100 Hz data, so it does not depend on the frame rate.

A run without the onboard FDI columns is rendered without the ghost (no ``yhat_ol.*``) and
without the chart (no ``r_u.*``/``r_y.*``; the 3D view then takes the whole frame), rather
than refused.

Frames go to ffmpeg (``imageio-ffmpeg``, H.264, ``yuv420p``) as they are produced, into a
temporary file beside ``out`` that is renamed at the end: a failed render leaves no
``video.mp4``.

OpenGL: MuJoCo picks its GL backend from ``MUJOCO_GL`` once, when ``mujoco`` is first imported;
:func:`ensure_gl_backend` chooses EGL on a machine without a display. The package imports
``mujoco`` (and matplotlib) only inside its functions.

The package's modules, each importing only those before it: :mod:`.errors`
(:class:`VideoError`), :mod:`.gl` (the OpenGL back end), :mod:`.reader` (the run folder, in one
function, :func:`read_run`), :mod:`.scene` (the 3D view), :mod:`.chart` (the strip chart),
:mod:`.writer` (the encoder and :func:`render_video`). The names below are the package's
interface (the command line, the tests and the benchmarks use them).
"""

from __future__ import annotations

from analytic_model.evaluation import trailing_mean  # the chart's filter (tests check it)

from .chart import CHART_FONT_FRAC, CHART_FONT_MIN_PX, RU_WINDOW_S, _Chart
from .errors import VideoError
from .gl import GL_FIX, ensure_gl_backend
from .reader import (CHART_COLUMNS, CHART_OPTIONAL_COLUMNS, GHOST_COLUMNS, OPTIONAL_COLUMNS,
                     REQUIRED_COLUMNS, _fault_active, _fault_label, _fault_spec, _load_run, _num,
                     _Run, read_run)
from .scene import (CAM_AZIMUTH_DEG, CAM_DISTANCE_M, CAM_ELEVATION_DEG, GHOST_FIT_M, OFFSAMPLES,
                    _View3D)
from .writer import MAX_SIZE, MIN_SIZE, VIEW_SHARE, _check_args, frame_ticks, render_video

__all__ = ["VideoError", "GL_FIX", "ensure_gl_backend", "render_video", "frame_ticks",
           "read_run", "VIEW_SHARE", "MIN_SIZE", "MAX_SIZE"]
