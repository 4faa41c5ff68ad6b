"""The 3D view of one frame (:class:`_View3D`): the MuJoCo scene of the rover, its path, the
waypoints, the open-loop model's ghost and the sensed pose, seen by a camera that follows the
rover, with a text overlay.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import VideoError
from .gl import _close_gl, _open_gl
from .reader import NAV_COLUMNS, _fault_active, _fault_label, _num, _Run, mode_banner

# Colours (RGBA, 0..1) of the 3D decorations.
GHOST_RGBA = (0.0, 0.9, 1.0, 0.35)
SENSED_RGBA = (0.9, 0.05, 0.05, 1.0)
#: FDIR's navigation pose where it is not the sensed one (a correction, an exclusion's
#: estimate, a held dropout): magenta, drawn as the sensed pose is.
ESTIMATE_RGBA = (0.85, 0.15, 0.95, 1.0)
#: The navigation pose counts as the sensed one within this (m, rad): far below anything a
#: correction or an estimate moves, above the CSV's 10 significant digits.
SAME_POSE_TOL = 1e-6
PATH_RGBA = (0.97, 0.97, 0.97, 1.0)
GHOST_PATH_RGBA = (0.15, 0.65, 0.15, 0.9)
WP_RGBA = {"ahead": (0.9, 0.9, 0.9, 1.0), "active": (1.0, 0.5, 0.0, 1.0),
           "reached": (0.25, 0.25, 0.25, 1.0)}
DISC_ALPHA = 0.18

# Camera: a 3/4 elevated view at a fixed world azimuth (azimuth 60 deg: looking 60 deg left of
# +X, so forward along the serpentine from its right-hand side), 30 deg down, its look-at point
# on the rover, pulled back and shifted towards the ghost while the two drift apart (up to
# GHOST_FIT_M; beyond it the ghost leaves the view).
CAM_AZIMUTH_DEG = 60.0
CAM_ELEVATION_DEG = -30.0
CAM_DISTANCE_M = 3.5
CAM_TAU_S = 1.0
GHOST_FIT_M = 5.0
#: Height of the path, waypoint and sensed-pose decorations above non-level ground, m: clear
#: of rough ground's bumps between the ground points the ribbon joins (mujoco_rover.conditions).
DECOR_LIFT_M = 0.03
#: The arrowhead at the frame's edge that points at the model once it is out of the view: its
#: size as a share of the frame height, and its colour (the ghost's cyan, opaque).
MARKER_FRAC = 0.035
MARKER_RGB = (0, 230, 255)

#: Multisample anti-aliasing of the offscreen buffer (the MJCF's default is 4). Off: in software
#: GL (llvmpipe) 4x MSAA makes a frame ~1.7x as expensive (52 vs 31 ms at 794x720) for edges
#: that H.264 softens anyway. Set ``mujoco_rover.video.scene.OFFSAMPLES = 4`` before calling
#: render_video for smoother edges.
OFFSAMPLES = 0


# ----------------------------------------------------------------------------------------------
# Small numerics


def _lowpass(x: np.ndarray, dt: float, tau: float) -> np.ndarray:
    """First-order causal low-pass along axis 0, starting at ``x[0]``."""
    a = 1.0 - math.exp(-dt / tau)
    y = np.empty_like(x)
    acc = x[0].copy() if x.ndim > 1 else float(x[0])
    for i in range(len(x)):
        acc = acc + a * (x[i] - acc)
        y[i] = acc
    return y


def _rotz(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ribbon(p: np.ndarray, width: float, z: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flat boxes joining consecutive points ``p`` (m, 2) at height ``z``: pos (m-1, 3),
    mat (m-1, 9), size (m-1, 3); each overlaps the next by half a width so turns have no gaps."""
    d = np.diff(p, axis=0)
    L = np.hypot(d[:, 0], d[:, 1])
    a = np.arctan2(d[:, 1], d[:, 0])
    c, s = np.cos(a), np.sin(a)
    z0, o = np.zeros_like(c), np.ones_like(c)
    mat = np.stack([c, -s, z0, s, c, z0, z0, z0, o], axis=1)
    mid = 0.5 * (p[1:] + p[:-1])
    pos = np.column_stack([mid, np.full(len(mid), z)])
    size = np.column_stack([0.5 * L + 0.5 * width, np.full(len(L), 0.5 * width),
                            np.full(len(L), 0.002)])
    return pos, mat, size


def _triangle(buf: np.ndarray, mk: dict, height: int) -> None:
    """Paint the edge marker ``mk`` (:meth:`_View3D.edge_marker`) into ``buf`` (GL rows, bottom
    first): a cyan arrowhead pointing at the model, outlined in black."""
    ux, uy = mk["ux"], -mk["uy"]                    # y up in GL rows
    cx, cy = mk["x"], height - mk["y"]
    for size, colour in ((mk["size"] + 2.0, (0, 0, 0)), (mk["size"], MARKER_RGB)):
        tip = (cx + size * ux, cy + size * uy)
        back = (cx - 0.6 * size * ux, cy - 0.6 * size * uy)
        a = (back[0] - 0.7 * size * uy, back[1] + 0.7 * size * ux)
        b = (back[0] + 0.7 * size * uy, back[1] - 0.7 * size * ux)
        xs, ys = (tip[0], a[0], b[0]), (tip[1], a[1], b[1])
        x0, x1 = max(int(min(xs)), 0), min(int(math.ceil(max(xs))) + 1, buf.shape[1])
        y0, y1 = max(int(min(ys)), 0), min(int(math.ceil(max(ys))) + 1, buf.shape[0])
        if x0 >= x1 or y0 >= y1:
            continue
        X, Y = np.meshgrid(np.arange(x0, x1) + 0.5, np.arange(y0, y1) + 0.5)

        def side(p, q):
            return (q[0] - p[0]) * (Y - p[1]) - (q[1] - p[1]) * (X - p[0])
        s1, s2, s3 = side(tip, a), side(a, b), side(b, tip)
        inside = ((s1 >= 0) & (s2 >= 0) & (s3 >= 0)) | ((s1 <= 0) & (s2 <= 0) & (s3 <= 0))
        buf[y0:y1, x0:x1][inside] = colour


def _decimate(xy: np.ndarray, max_points: int = 1500, step_m: float = 0.2) -> np.ndarray:
    """Tick indices of path points every ``step_m`` of arc length (coarser if the path would
    need more than ``max_points``); always includes tick 0."""
    ds = np.hypot(*np.diff(xy, axis=0).T)
    s = np.r_[0.0, np.cumsum(np.where(np.isfinite(ds), ds, 0.0))]
    step = max(step_m, s[-1] / max_points)
    bins = np.floor(s / step).astype(np.int64)
    idx = np.flatnonzero(np.r_[True, bins[1:] != bins[:-1]])
    return idx


# ----------------------------------------------------------------------------------------------
# 3D view

def estimate_shown(sensed, nav) -> bool:
    """Is FDIR's navigation pose ``nav`` (x, y, psi) drawn beside the ``sensed`` one? Where it
    is finite and not the sensed pose (a sensed channel missing, or the two apart by more than
    :data:`SAME_POSE_TOL`): where an estimate or a correction replaces a sensor."""
    if not all(math.isfinite(v) for v in nav):
        return False
    if not all(math.isfinite(v) for v in sensed):
        return True
    dpsi = (nav[2] - sensed[2] + math.pi) % (2.0 * math.pi) - math.pi
    return max(abs(nav[0] - sensed[0]), abs(nav[1] - sensed[1]), abs(dpsi)) > SAME_POSE_TOL


def finding_lines(findings, alarm_s: float, t: float) -> list[str]:
    """The overlay's "isolated" lines at time ``t``: each finding from when its verdict was
    decided (``decided_s``, the last tick it read; ``detected_s`` for an older diagnosis), not
    from the alarm, so the frame at ``t`` shows what the rover knew at ``t``; its size, or its
    kind where it has none (a dropout)."""
    out = []
    for f in findings:
        if t >= _num(f.get("decided_s", f.get("detected_s")), alarm_s):
            mag = _num(f.get("magnitude"), math.nan)
            onset = _num(f.get("onset_s"), math.nan)
            what = f"{mag:+.2f}" if math.isfinite(mag) else str(f.get("kind") or "")
            out.append(f"{f.get('location', '?')} {what} from {onset:.2f} s")
    return out


class _View3D:
    """The MuJoCo scene of one frame: the rover, decorations, camera, text overlay."""

    def __init__(self, run: _Run, width: int, height: int, ghost: bool):
        import mujoco
        from .. import plant
        from ..rovers import RoverError, resolve
        self.mj = mujoco
        self.run, self.w, self.h, self.ghost = run, width, height, ghost
        try:                                     # the MJCF of the rover that ran
            mjcf = resolve(run.rover).mjcf
        except RoverError as e:
            raise VideoError(str(e)) from None
        spec = mujoco.MjSpec.from_file(str(mjcf))
        # Video-only dressing of the loaded MJCF (the file is unchanged): a 1 m grid on the
        # ground so motion reads on screen, a far clipping plane beyond the view, and an
        # offscreen buffer of the view's size.
        spec.add_texture(name="video_grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                         builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=256, height=256,
                         rgb1=[0.58, 0.53, 0.45], rgb2=[0.52, 0.48, 0.40],
                         mark=mujoco.mjtMark.mjMARK_EDGE, markrgb=[0.42, 0.39, 0.33])
        mat = spec.add_material(name="video_grid", texrepeat=[0.5, 0.5], texuniform=True,
                                reflectance=0.0)
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "video_grid"
        spec.geom("ground").material = "video_grid"
        # The run's ground (slope, rough terrain, friction patches), built as the plant built it.
        from .. import conditions as cond_mod
        self.cond = None
        if run.conditions is not None:
            try:
                self.cond = cond_mod.from_dict(run.conditions)
            except cond_mod.ConditionsError as e:
                raise VideoError(f"summary.json: {e}") from None
            cond_mod.edit_spec(spec, self.cond, run.region)
            if spec.geom("terrain") is not None:
                spec.geom("terrain").material = "video_grid"
        self.level = self.cond is None or (self.cond.level and not self.cond.patches)
        spec.visual.global_.offwidth = max(width, spec.visual.global_.offwidth)
        spec.visual.global_.offheight = max(height, spec.visual.global_.offheight)
        spec.visual.map.zfar = 200.0
        spec.visual.quality.offsamples = OFFSAMPLES
        spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
        spec.visual.headlight.diffuse = [0.55, 0.55, 0.55]
        m = self.model = spec.compile()
        self.data = mujoco.MjData(m)
        if not self.level:
            mujoco.mj_forward(m, self.data)      # the static ground placed, for mj_ray

        body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, plant.CHASSIS_BODY)
        jnt = m.body_jntadr[body]
        self.qadr = int(m.jnt_qposadr[jnt])
        self.z0 = float(m.qpos0[self.qadr + 2])
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "chassis_body")
        self.box_size = m.geom_size[g].copy()
        self.box_pos = m.geom_pos[g].copy()
        self.wheels = []  # (qpos address, position in the chassis frame)
        for name in plant.WHEEL_JOINTS:
            j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
            wb = m.jnt_bodyid[j]
            self.wheels.append((int(m.jnt_qposadr[j]), m.body_pos[wb].copy()))
        wv = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "wheel_fl_visual")
        self.wheel_size = m.geom_size[wv].copy()  # radius, half width
        self.wheel_radius = float(m.geom_size[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM,
                                                                 "wheel_fl")][0])
        track = 2.0 * abs(self.wheels[0][1][1])

        c = run.cols
        n, dt = run.n, run.dt
        # Cosmetic wheel spin: rolling angle of each side from the side speeds.
        u = c.get("x.u", np.zeros(n))
        r = c.get("x.r", np.zeros(n))
        rw = float(self.wheel_size[0])
        self.spin_left = np.r_[0.0, np.cumsum((u - 0.5 * track * r) * dt)[:-1]] / rw
        self.spin_right = np.r_[0.0, np.cumsum((u + 0.5 * track * r) * dt)[:-1]] / rw

        xy = self.xy = np.column_stack([c["x.x"], c["x.y"]])
        self.path_idx = _decimate(xy)
        self.path = (_ribbon(xy[self.path_idx], 0.06, 0.004 + self._lifts(xy[self.path_idx])),
                     0.06, 0.004)
        if ghost:
            gxy = self.gxy = np.column_stack([c["yhat_ol.x"], c["yhat_ol.y"]])
            self.gpath_idx = _decimate(gxy)
            self.gpath = (_ribbon(gxy[self.gpath_idx], 0.035,
                                  0.006 + self._lifts(gxy[self.gpath_idx])), 0.035, 0.006)
            sep = gxy - xy
            dist = self.ghost_sep = np.hypot(sep[:, 0], sep[:, 1])
            # Beyond GHOST_FIT_M the ghost is let go (the filter below eases the change).
            fit = np.where(dist <= GHOST_FIT_M, dist, 0.0)
            unit = sep / np.maximum(dist, 1e-9)[:, None]
            offset = 0.5 * fit[:, None] * unit
            # The view holds the rover and the ghost: half the separation plus a rover's length
            # must fit in the half-height of the view (fovy 45 deg: 0.41 * distance).
            cam_d = np.maximum(CAM_DISTANCE_M, 1.25 * fit + 1.5)
        else:
            self.gpath_idx = np.zeros(0, dtype=np.int64)
            offset = np.zeros((n, 2))
            cam_d = np.full(n, CAM_DISTANCE_M)
        self.cam_offset = _lowpass(offset, dt, CAM_TAU_S)
        self.cam_distance = _lowpass(cam_d, dt, CAM_TAU_S)

        nwp = len(run.waypoints)
        self.maxgeom = (m.ngeom + 2 * nwp + len(self.path_idx) + len(self.gpath_idx) + 32)
        self.gl, self.mjr, self.backend = _open_gl(m, width, height)
        self.scene = mujoco.MjvScene(m, maxgeom=self.maxgeom)
        # Shadows double the cost of a frame in software GL and barely show under the MJCF's
        # overhead sun; off.
        self.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self.opt = mujoco.MjvOption()
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.cam.azimuth = CAM_AZIMUTH_DEG
        self.cam.elevation = CAM_ELEVATION_DEG
        self.rect = mujoco.MjrRect(0, 0, width, height)
        self.buf = np.empty((height, width, 3), dtype=np.uint8)
        self.marker: dict | None = None   # the edge marker of the last frame rendered

        self.fault_text = ", ".join(_fault_label(f) for f in run.faults)
        self.onsets = [_num(f.get("onset_s"), math.inf) for f in run.faults]
        self.nav = run.has(NAV_COLUMNS)      # an FDIR run: its navigation pose is drawn
        self.legend = ("yellow: rover   red: sensed pose   white: path"
                       + ("\ncyan: model (open loop)   green: its path" if ghost else "")
                       + ("\nmagenta: FDIR's estimated pose" if self.nav else ""))
        self._rgba = {k: np.array(v, dtype=np.float32) for k, v in {
            "ghost": GHOST_RGBA, "sensed": SENSED_RGBA, "path": PATH_RGBA,
            "estimate": ESTIMATE_RGBA,
            "gpath": GHOST_PATH_RGBA, **{f"wp_{s}": v for s, v in WP_RGBA.items()},
            "disc": (1.0, 1.0, 1.0, DISC_ALPHA)}.items()}

    def _lift(self, x: float, y: float) -> float:
        """Height at which to draw a decoration at (x, y): 0 on level ground, else the ground's
        height (mj_ray) and DECOR_LIFT_M, so rough ground and slopes do not bury it."""
        if self.level or not (math.isfinite(x) and math.isfinite(y)):
            return 0.0
        geomid = np.zeros(1, dtype=np.int32)
        dist = self.mj.mj_ray(self.model, self.data, np.array([x, y, 1000.0]),
                              np.array([0.0, 0.0, -1.0]), np.array([1, 0, 0, 0, 0, 0], np.uint8),
                              1, -1, geomid)
        return (1000.0 - dist if dist >= 0 else 0.0) + DECOR_LIFT_M

    def _lifts(self, p: np.ndarray):
        """:meth:`_lift` at the midpoints of consecutive points ``p`` (0 on level ground)."""
        if self.level:
            return 0.0
        mid = 0.5 * (p[1:] + p[:-1])
        return np.array([self._lift(float(a), float(b)) for a, b in mid])

    def close(self) -> None:
        if self.gl is not None:
            _close_gl(self.gl, self.mjr)
            self.gl = self.mjr = None

    # -- geoms --
    def _add(self, gtype, size, pos, mat, rgba, shadow: bool = False) -> None:
        sc = self.scene
        if sc.ngeom >= sc.maxgeom:
            return
        g = sc.geoms[sc.ngeom]
        self.mj.mjv_initGeom(g, gtype, size, pos, mat, rgba)
        g.objtype = self.mj.mjtObj.mjOBJ_UNKNOWN
        g.objid = -1
        g.category = self.mj.mjtCatBit.mjCAT_DECOR
        g.segid = sc.ngeom
        g.castshadow = shadow
        g.transparent = rgba[3] < 1.0
        sc.ngeom += 1

    def _path_geoms(self, path, idx: np.ndarray, xy: np.ndarray, k: int, rgba) -> None:
        """The decimated path up to tick ``k``, then a last piece to the point of tick ``k``."""
        G = self.mj.mjtGeom
        (pos, mat, size), width, z = path
        m = int(np.searchsorted(idx, k, side="right"))  # decimated points with tick <= k
        for j in range(m - 1):
            self._add(G.mjGEOM_BOX, size[j], pos[j], mat[j], rgba)
        last = np.vstack([xy[idx[m - 1]], xy[k]])
        if np.hypot(*(last[1] - last[0])) > 1e-6:
            pp, mm, ss = _ribbon(last, width, z + self._lifts(last))
            self._add(G.mjGEOM_BOX, ss[0], pp[0], mm[0], rgba)

    def _rover_shell(self, x: float, y: float, psi: float, rgba, scale: float) -> None:
        G = self.mj.mjtGeom
        R = _rotz(psi)
        base = np.array([x, y, self.z0 + self._lift(x, y)])
        self._add(G.mjGEOM_BOX, self.box_size * scale, base + R @ self.box_pos, R.ravel(), rgba)
        # Cylinder axis (local z) along the chassis y axis.
        Rw = (R @ np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])).ravel()
        wsize = np.array([self.wheel_size[0] * 1.04, self.wheel_size[1] * 1.3, 0.0])
        for _, off in self.wheels:
            self._add(G.mjGEOM_CYLINDER, wsize, base + R @ off, Rw, rgba)

    def _sensed(self, x: float, y: float, psi: float, which: str = "sensed") -> None:
        mj, G = self.mj, self.mj.mjtGeom
        rgba = self._rgba[which]
        h = self._lift(x, y)
        top = 0.34 + h
        eye = np.eye(3).ravel()
        self._add(G.mjGEOM_SPHERE, np.array([0.055, 0, 0]), np.array([x, y, top]), eye, rgba, True)
        self._add(G.mjGEOM_CYLINDER, np.array([0.012, 0.5 * (top - h), 0]),
                  np.array([x, y, h + 0.5 * (top - h)]), eye, rgba)
        self._add(G.mjGEOM_CYLINDER, np.array([0.11, 0.003, 0]), np.array([x, y, 0.004 + h]), eye, rgba)
        sc = self.scene
        if sc.ngeom < sc.maxgeom:
            g = sc.geoms[sc.ngeom]
            self._add(G.mjGEOM_ARROW, np.zeros(3), np.zeros(3), eye, rgba)
            mj.mjv_connector(g, G.mjGEOM_ARROW, 0.025, np.array([x, y, top]),
                             np.array([x + 0.45 * math.cos(psi), y + 0.45 * math.sin(psi), top]))

    def _waypoints(self, active: int) -> None:
        G = self.mj.mjtGeom
        eye = np.eye(3).ravel()
        acc = self.run.acceptance_m
        for i, (wx, wy) in enumerate(self.run.waypoints):
            state = "reached" if i < active else "active" if i == active else "ahead"
            h = self._lift(wx, wy)
            self._add(G.mjGEOM_CYLINDER, np.array([acc, 0.0015, 0]), np.array([wx, wy, 0.0015 + h]),
                      eye, self._rgba["disc"])
            self._add(G.mjGEOM_CYLINDER, np.array([0.035, 0.25, 0]), np.array([wx, wy, 0.25 + h]),
                      eye, self._rgba[f"wp_{state}"], True)

    # -- one frame --
    def render(self, k: int, t: float) -> np.ndarray:
        """The 3D view at tick ``k`` (labelled with time ``t``), rows top to bottom."""
        mj, m, d, c = self.mj, self.model, self.data, self.run.cols
        x, y, psi = c["x.x"][k], c["x.y"][k], c["x.psi"][k]
        q = self.qadr
        d.qpos[q:q + 3] = x, y, self.z0
        d.qpos[q + 3:q + 7] = math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)
        if not self.level:      # standing on the ground, as the plant placed it at the start
            from ..conditions import ground_pose
            pos, quat = ground_pose(m, d, x, y, psi, [off[:2] for _, off in self.wheels],
                                    self.wheel_radius)
            d.qpos[q:q + 3] = pos
            d.qpos[q + 3:q + 7] = quat
        for adr, off in self.wheels:
            d.qpos[adr] = self.spin_left[k] if off[1] > 0 else self.spin_right[k]
        mj.mj_forward(m, d)

        ox, oy = self.cam_offset[k]
        self.cam.lookat[:] = x + ox, y + oy, 0.15 + (d.qpos[q + 2] - self.z0)
        self.cam.distance = self.cam_distance[k]
        mj.mjv_updateScene(m, d, self.opt, None, self.cam, mj.mjtCatBit.mjCAT_ALL, self.scene)

        active = int(c["ref.waypoint"][k]) if "ref.waypoint" in c else -1
        self._waypoints(active)
        self._path_geoms(self.path, self.path_idx, self.xy, k, self._rgba["path"])
        if self.ghost:
            gx, gy, gpsi = c["yhat_ol.x"][k], c["yhat_ol.y"][k], c["yhat_ol.psi"][k]
            if math.isfinite(gx) and math.isfinite(gy) and math.isfinite(gpsi):
                self._path_geoms(self.gpath, self.gpath_idx, self.gxy, k, self._rgba["gpath"])
                self._rover_shell(gx, gy, gpsi, self._rgba["ghost"], 1.08)
        sx, sy, spsi = c["y.x"][k], c["y.y"][k], c["y.psi"][k]
        if math.isfinite(sx) and math.isfinite(sy) and math.isfinite(spsi):
            self._sensed(sx, sy, spsi)      # a stopped position or heading sensor shows none
        if self.nav:
            nx, ny, npsi = c["nav.x"][k], c["nav.y"][k], c["nav.psi"][k]
            if estimate_shown((sx, sy, spsi), (nx, ny, npsi)):
                self._sensed(nx, ny, npsi, "estimate")

        mj.mjr_render(self.rect, self.scene, self.mjr)
        left, right = ["time"], [f"{t:7.2f} s"]
        banner = mode_banner(self.run, k, t)      # None for a run without FDIR: no line
        if banner is not None:
            left.append("FDIR")
            right.append(banner)
        for i, f in enumerate(self.run.faults):      # one line per fault, with its state
            left.append("fault" if i == 0 else "")
            right.append(_fault_label(f) + (" (active)" if _fault_active(f, t) else ""))
        if self.ghost and math.isfinite(self.ghost_sep[k]):
            left.append("model")
            right.append(f"{self.ghost_sep[k]:.2f} m from the rover")
        if self.run.alarm_s is not None and t >= self.run.alarm_s:
            left.append("FDI")
            right.append(f"ALARM at {self.run.alarm_s:.2f} s")
            for line in finding_lines(self.run.findings, self.run.alarm_s, t):
                left.append("isolated")
                right.append(line)
        mj.mjr_overlay(mj.mjtFont.mjFONT_NORMAL, mj.mjtGridPos.mjGRID_TOPLEFT, self.rect,
                       "\n".join(left), "\n".join(right), self.mjr)
        mj.mjr_overlay(mj.mjtFont.mjFONT_NORMAL, mj.mjtGridPos.mjGRID_BOTTOMLEFT, self.rect,
                       self.legend, None, self.mjr)
        # The model out of the view: an arrow at the frame's edge towards it, with its distance.
        self.marker = None
        if self.ghost and math.isfinite(self.ghost_sep[k]):
            self.marker = self.edge_marker((gx, gy, self.z0), self.ghost_sep[k],
                                           avoid=[self._text_box(left, right, top=True),
                                                  self._text_box(self.legend.split("\n"), [],
                                                                 top=False)])
        if self.marker is not None:
            self._marker_text(self.marker)
        mj.mjr_readPixels(self.buf, None, self.rect, self.mjr)
        if self.marker is not None:
            _triangle(self.buf, self.marker, self.h)
        return self.buf[::-1]

    # -- where a point is on screen --
    def project(self, p) -> tuple[float, float, float]:
        """Pixel column and row (from the top) of the world point ``p`` in the frame just set up
        (:meth:`render` updates the camera), and its depth along the view (<= 0: behind)."""
        cam = self.mj.mjv_averageCamera(self.scene.camera[0], self.scene.camera[1])
        fwd, up = np.asarray(cam.forward, float), np.asarray(cam.up, float)
        right = np.cross(fwd, up)
        d = np.asarray(p, float) - np.asarray(cam.pos, float)
        z = float(d @ fwd)
        zz = z if abs(z) > 1e-9 else 1e-9
        xn, yn = float(d @ right) * cam.frustum_near / zz, float(d @ up) * cam.frustum_near / zz
        half_h = 0.5 * (cam.frustum_top - cam.frustum_bottom)
        half_w = cam.frustum_width if cam.frustum_width > 0 else half_h * self.w / self.h
        nx = (xn - cam.frustum_center) / half_w
        ny = (yn - 0.5 * (cam.frustum_top + cam.frustum_bottom)) / half_h
        return 0.5 * (nx + 1.0) * self.w, 0.5 * (1.0 - ny) * self.h, z

    def _text_box(self, left: list[str], right: list[str], top: bool) -> tuple:
        """The box (x0, y0, x1, y1 px, from the top-left) an overlay of these columns takes at
        the frame's left edge (estimated from the font's character widths)."""
        cw = np.asarray(self.mjr.charWidth, float)

        def width(lines):
            return max((sum(cw[min(ord(ch), len(cw) - 1)] for ch in ln) for ln in lines),
                       default=0.0)
        line = 1.45 * self.mjr.charHeight             # an overlay line, px (measured ~1.4)
        rows = max(len(left), len(right))
        w = width(left) + width(right) + 1.5 * self.mjr.charHeight
        h = rows * line + 8
        return (0.0, 0.0, w, h) if top else (0.0, self.h - h, w, float(self.h))

    def edge_marker(self, p, distance_m: float, avoid=()) -> dict | None:
        """Where the marker of a point ``p`` out of the view goes (None: ``p`` is in the view):
        ``x, y`` its centre (px, from the top-left), ``ux, uy`` the unit direction towards
        ``p`` (y down), ``size`` px, ``text`` the distance. It sits where the ray from the
        frame's centre towards ``p`` leaves the frame, inset, or before it enters a box of
        ``avoid`` (the text overlays) when that leaves it room."""
        col, row, z = self.project(p)
        size = max(8.0, MARKER_FRAC * self.h)
        inset = 1.6 * size
        cx, cy = 0.5 * self.w, 0.5 * self.h
        dx, dy = col - cx, row - cy
        if z <= 0:                      # behind the camera: the projection points away
            dx, dy = -dx, -dy
        elif 0 <= col < self.w and 0 <= row < self.h:
            return None
        n = math.hypot(dx, dy)
        if n < 1e-9:
            dx, dy, n = 0.0, 1.0, 1.0
        ux, uy = dx / n, dy / n
        # the ray from the centre to the point meets the inset rectangle here ...
        s = min((self.w - inset - cx) / ux if ux > 1e-9 else
                (inset - cx) / ux if ux < -1e-9 else math.inf,
                (self.h - inset - cy) / uy if uy > 1e-9 else
                (inset - cy) / uy if uy < -1e-9 else math.inf)
        # ... or stops short of an overlay it would enter first
        for x0, y0, x1, y1 in avoid:
            enter, leave = -math.inf, math.inf
            for c, u, lo, hi in ((cx, ux, x0, x1), (cy, uy, y0, y1)):
                if abs(u) < 1e-12:
                    if not lo <= c <= hi:
                        enter, leave = math.inf, -math.inf
                    continue
                a, b = (lo - c) / u, (hi - c) / u
                enter, leave = max(enter, min(a, b)), min(leave, max(a, b))
            if 0 < enter <= leave and enter < s and enter - inset > 3 * size:
                s = enter - inset
        return {"x": cx + s * ux, "y": cy + s * uy, "ux": ux, "uy": uy, "size": size,
                "text": f"model {distance_m:.1f} m"}

    def _marker_text(self, mk: dict) -> None:
        """The marker's distance, in a text box on its inner side (towards the centre)."""
        mj, G = self.mj, self.mj.mjtGridPos
        off = 1.1 * mk["size"]
        ax = mk["x"] - off * mk["ux"]
        ay = self.h - (mk["y"] - off * mk["uy"])          # GL rows count from the bottom
        ax, ay = int(np.clip(ax, 1, self.w - 1)), int(np.clip(ay, 1, self.h - 1))
        left, top = mk["ux"] < 0, mk["uy"] < 0             # the marker on the left, on the top
        pos = {(True, True): G.mjGRID_TOPLEFT, (False, True): G.mjGRID_TOPRIGHT,
               (True, False): G.mjGRID_BOTTOMLEFT, (False, False): G.mjGRID_BOTTOMRIGHT}
        if top:
            y0, hh = 0, ay
        else:
            y0, hh = ay, self.h - ay
        if left:
            x0, ww = ax, self.w - ax
        else:
            x0, ww = 0, ax
        rect = mj.MjrRect(int(x0), int(y0), max(int(ww), 1), max(int(hh), 1))
        mj.mjr_overlay(mj.mjtFont.mjFONT_NORMAL, pos[(left, top)], rect, mk["text"], None,
                       self.mjr)
