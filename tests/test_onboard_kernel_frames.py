"""The compiled frame-end loops (:mod:`analytic_model.onboard.kernel_frames`) give the floats of
the NumPy forms they replace, bit for bit: the currents' block test
(:class:`analytic_model.detect.motors.AlarmStream`'s ``block`` and ``best_last``) and the alarm's
recursions (:class:`analytic_model.onboard.frames.Sums`, :class:`~analytic_model.onboard.frames.
Page`), on random frames with NaN, saturated and zero readings (the edges their masks take).
Skipped where numba does not compile them (``MUJOCO_ROVER_JIT=0``: the NumPy forms run, and
the other tests hold those)."""

from __future__ import annotations

import numpy as np
import pytest

from analytic_model import calibration
from analytic_model.detect import motors
from analytic_model.onboard import frames, kernel_frames


@pytest.fixture(autouse=True)
def _compiled():
    if not kernel_frames.load():
        pytest.skip("numba does not compile here (or MUJOCO_ROVER_JIT=0): the NumPy forms run")


def _numpy_stream(p, dt, noise):
    st = motors.AlarmStream(p, dt, noise)
    st._kf = None                      # the NumPy form
    return st


def _same(a, b) -> bool:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and bool(np.all((a == b) | (np.isnan(a) & np.isnan(b))))


@pytest.mark.parametrize("noise", ["default", "field"])
def test_the_compiled_currents_block_is_the_numpy_one(noise):
    p = calibration.default_params()
    dt = 0.01
    fast, ref = motors.AlarmStream(p, dt, noise), _numpy_stream(p, dt, noise)
    assert fast._kf is not None
    rng = np.random.default_rng(3)
    n = fast.n
    full = fast.sense.full_scale_a
    for blk in range(200):                   # past jmax (80): the windows' shifted rows
        U = rng.uniform(-12, 12, (n + 1, 2))
        W = rng.normal(0, 20, (n + 1, 4))
        I = rng.normal(0, 3, (n + 1, 4))
        kind = blk % 5
        if kind == 1:                        # a missing reading, a saturated one
            W[rng.integers(n + 1), rng.integers(4)] = np.nan
            I[rng.integers(n + 1), rng.integers(4)] = full
        elif kind == 2:                      # a wheel at rest, a motor open
            W[:, 1] = 0.0
            I[:, 3] = 0.0
        elif kind == 3:                      # a fault-sized current residual on one motor
            I[:, 0] += 5.0
        t = 5.0 + blk * motors.BLOCK_S
        assert fast.block(t, U, W, I) == ref.block(t, U, W, I)
        assert _same(fast._sums[:fast.blocks + 1], ref._sums[:ref.blocks + 1]), blk
        if fast.blocks >= 2:
            assert _same(fast.best_last(), ref.best_last()), blk
    assert fast.blocks == 200


def test_the_compiled_recursions_are_the_numpy_ones():
    rng = np.random.default_rng(7)
    ns = (1, 25, 100)
    fast, ref = frames.Sums(ns, width=3), frames.Sums(ns, width=3)
    pf, pr = frames.Page(width=3), frames.Page(width=3)
    ps, pq = frames.Page(), frames.Page()
    orig = frames._KF
    try:
        for m in (1, 25, 25, 7, 25, 200, 25, 3):
            x = rng.normal(0, 1, (m, 3)) * rng.choice((1e-3, 1.0, 1e3), (m, 3))
            z = rng.normal(0.5, 2, (m, 3))
            d = np.abs(rng.normal(0.5, 0.2, (m, 3)))
            if m == 7:
                z[2, 1] = np.nan             # a NaN sample carries through, as in NumPy
            frames._KF = orig
            got = fast.extend(x), pf.extend(z, d), ps.extend(z[:, 0], d[:, 0])
            frames._KF = False               # the NumPy forms
            want = ref.extend(x), pr.extend(z, d), pq.extend(z[:, 0], d[:, 0])
            assert _same(got[0][0], want[0][0]) and (got[0][1] == want[0][1]).all(), m
            assert got[0][1].dtype == want[0][1].dtype
            assert _same(got[1], want[1]) and _same(got[2], want[2]), m
            assert _same(fast.tail, ref.tail) and fast.p == ref.p
    finally:
        frames._KF = orig


@pytest.mark.parametrize("noise", ["default", "field"])
def test_the_compiled_detection_is_the_numpy_one(noise):
    """:func:`analytic_model.detect.motors._detect` (every block's largest GLR and its window's
    first block: the one-pass currents' test) compiled and in NumPy, on the running sums of
    random blocks (faulty stretches among them, so windows of every length win somewhere)."""
    p = calibration.default_params()
    st = _numpy_stream(p, 0.01, noise)
    rng = np.random.default_rng(11)
    n = st.n
    for blk in range(150):
        U = rng.uniform(-12, 12, (n + 1, 2))
        W = rng.normal(0, 20, (n + 1, 4))
        I = rng.normal(0, 0.5, (n + 1, 4))
        if 60 <= blk < 100:
            I[:, blk % 4] += 2.0 * (blk - 59) / 40
        st.block(5.0 + blk * motors.BLOCK_S, U, W, I)
    S = st._sums[:st.blocks + 1]
    sums = [tuple(S[:, h, i].copy() for i in range(3)) for h in range(len(motors.HYPOTHESES))]
    ks = np.arange(st.blocks)
    orig = motors._KF
    try:
        motors._KF = None
        got = motors._detect(sums, ks, st.jmax)
        motors._KF = False
        want = motors._detect(sums, ks, st.jmax)
    finally:
        motors._KF = orig
    assert _same(got[0], want[0])
    assert got[1].tolist() == want[1].tolist()
    assert len(set(got[1].tolist())) > 10 and np.isfinite(got[0]).all()


def test_the_compiled_contexts_are_the_numpy_ones():
    """The frame's manoeuvre contexts and held flags
    (:func:`analytic_model.onboard.kernel_frames.frame_contexts`) against the NumPy form
    (``OnboardDiagnosis._contexts``, its held stretches carried), over frames of random yaw
    rates, speeds and commands that cross every context's bound (sharp turns, spins, stops)."""
    from analytic_model.onboard import OnboardDiagnosis, diagnosis
    from analytic_model.onboard.diagnosis import DetectorSettings
    p = calibration.default_params()
    od = OnboardDiagnosis(p, 0.01, DetectorSettings.shipped("none"))
    fast = OnboardDiagnosis(p, 0.01, DetectorSettings.shipped("none"))
    rng = np.random.default_rng(5)
    a, seen_ctx, seen_held = 0, set(), set()
    for m in (25,) * 60 + (7, 25, 1, 25):
        ny = np.zeros((m, 6))
        rates = (0.0, 0.3, 1.5, -2.0) if (a // 25) % 8 < 2 else (0.0, 0.05, 0.3)
        ny[:, 2] = rng.choice(rates, m) * rng.uniform(0.5, 1.5, m)
        ny[:, 0] = rng.choice((0.0, 0.02, 0.5, 1.0), m)
        ol = ny[:, 2] * rng.choice((0.0, 1.0), m)
        ctx_m = np.column_stack((ny[:, 2], ny[:, 0], ol)) * rng.uniform(0.5, 1.0, (m, 3))
        U = rng.choice((0.0, 0.1, 4.0, -6.0), (m, 2))
        Ufull = np.zeros((a + m, 2))
        Ufull[a:] = U
        want = od._contexts(a, a + m - 1, ny, ol, ctx_m, Ufull)
        ctx = np.empty(m, dtype=np.int64)
        held = np.empty(m, dtype=bool)
        st = np.array((int(fast._sharp_prev), fast._sharp_start, fast._last_held, fast._n_held,
                       fast._n_tail), dtype=np.int64)
        kernel_frames.frame_contexts(ny[:, 2].copy(), ol, ctx_m, U, a, diagnosis._CTX_CONSTS,
                                     diagnosis._CTX_IDS, fast._held_lut, st, ctx, held)
        fast._sharp_prev, fast._sharp_start, fast._last_held = bool(st[0]), int(st[1]), int(st[2])
        assert ctx.tolist() == want[0].tolist() and held.tolist() == want[1].tolist(), a
        assert (fast._sharp_prev, fast._sharp_start, fast._last_held) == \
            (od._sharp_prev, od._sharp_start, od._last_held)
        seen_ctx.update(ctx.tolist())
        seen_held.update(held.tolist())
        a += m
    assert len(seen_ctx) == 6 and seen_held == {True, False}


def _same_or_nan(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and bool(
        np.all((a == b) | (np.isnan(a) & np.isnan(b)) if a.dtype.kind == "f" else a == b))


# (route, preset, faults, detector, seconds): a channel's dropout, a later fault found by the
# watch after the first finding, the held sharp turns of a spin route, GENISA's residuals alone
# (a velocity stop seen as both input residuals NaN), the output residuals alone (no input
# group)
FRAME_CASES = [("paper-nominal", "default", "sensor.psi:dropout@6", "combined", 12.0),
               ("paper-nominal", "none", "input.left=-1@6,sensor.x=1@27", "combined", 32.0),
               ("design-spin-2001", "field", "input.right=1@8", "combined", 20.0),
               ("paper-nominal", "default", "sensor.u:dropout@6", "inverse", 12.0),
               ("paper-nominal", "none", "sensor.x=1@6", "forward", 14.0)]


@pytest.mark.parametrize("route,noise,spec,detector,duration", FRAME_CASES)
def test_the_compiled_frame_is_the_numpy_one(route, noise, spec, detector, duration):
    """The whole frame compiled (``OnboardDiagnosis._frame_compiled``: the contexts, held
    flags, bounded pose, anchored position, trailing means, normalisation, CUSUMs, watches
    and dropout scan in one call) against its NumPy form (``_frame_numpy``), two objects fed
    the same ticks: the same events at every tick and the same state at the end, bit for bit
    (every residual's normalised rows, drifts and first firing, the watches' CUSUMs, the held
    flags, the anchors, the dropouts)."""
    from pathlib import Path

    import mujoco_rover
    from analytic_model.detect import detectors
    from analytic_model.onboard import OnboardDiagnosis
    from mujoco_rover import onboard_inputs, runner, scenario
    from mujoco_rover.faults import parse_fault_spec
    from mujoco_rover.rovers import calibration_context
    base = (scenario.bundled(route) if route.startswith("paper") else scenario.load(
        Path(mujoco_rover.__file__).parent / "campaigns" / "routes" / f"{route}.toml"))
    s = base.replace(duration_s=duration, noise=noise, seed=7,
                     faults=tuple(parse_fault_spec(f) for f in spec.split(",")))
    r = runner.run(s)
    det = getattr(detectors, detector)
    ref = onboard_inputs.onboard_diagnosis_for(s, r.ctrl_range)
    with calibration_context(s.rover):
        objs = [OnboardDiagnosis(ref.params, ref.dt, ref.settings,
                                 tuple(float(v) for v in r.ctrl_range),
                                 onboard_inputs.target_filter(s.noise, ref.dt), detector=det)
                for _ in range(2)]
        fast, slow = objs
        assert fast._kf is not None
        slow._kf = None                              # the NumPy form
        aux, cur = r.y_aux, r.y_current
        watched = False
        for k in range(len(r.t)):
            kw = dict(accel=aux[k, :2], wheel_speed=aux[k, 2:], current=cur[k])
            got = fast.step(r.y[k], r.u[k], float(r.t[k]), **kw)
            want = slow.step(r.y[k], r.u[k], float(r.t[k]), **kw)
            assert got == want, k
            watched |= any(ch.watch is not None for ch in fast._chan.values())
        assert fast.close() == slow.close()
    assert fast.alarm_k is not None and fast.diagnosis() == slow.diagnosis()
    for n in fast._chan:
        a, b = fast._chan[n], slow._chan[n]
        assert _same_or_nan(a.rows()[0], b.rows()[0]) and _same_or_nan(a.rows()[1], b.rows()[1])
        assert len(a.rows()[0]) > 0 and a.fired_k == b.fired_k, n
        assert (a.watch is None) == (b.watch is None) and a.watch_fired == b.watch_fired, n
        if a.watch is not None:
            assert _same_or_nan(a.watch.s, b.watch.s) and _same_or_nan(a.watch.m, b.watch.m)
    assert _same_or_nan(fast._held_log.view(), slow._held_log.view())
    assert fast._held_flags == slow._held_flags
    assert _same_or_nan(fast._anchor.view(), slow._anchor.view())
    assert fast._dropped == slow._dropped
    if "dropout" in spec:
        assert fast._dropped, "the dropout was not seen"
    if route != "paper-nominal":
        assert any(fast._held_flags), "the route held no tick"
    if "," in spec:            # the later fault: found on the watch the first finding set
        assert watched and len(fast.diagnosis()["diagnosis"]) == 2, fast.diagnosis()
