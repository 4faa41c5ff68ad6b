"""The onboard diagnosis's frame-end arithmetic as compiled loops: the motor currents' block
test (:class:`analytic_model.detect.motors.AlarmStream`), the alarm's recursions
(:class:`analytic_model.onboard.frames.Sums`, :class:`~analytic_model.onboard.frames.Page`)
and the alarm's whole frame (:func:`frame_advance`: the contexts, held flags, bounded pose,
heading-anchored position, trailing means, normalisation, CUSUMs, the later fault's watches and
the dropout scan of ``OnboardDiagnosis._advance`` in one call, its state in arrays updated in
place; the NumPy form's cosine and sine of the anchor are taken by the caller when the anchor
is written and read a pose horizon later, so no transcendental function is compiled here).

Their NumPy forms work on arrays of 25 rows (a 0.25 s frame at 100 Hz) or 16 x 80 (the
currents' hypotheses x windows), whose cost is NumPy's per-call overhead, not the arithmetic
(docs/performance.md, "The onboard diagnosis in the loop"). Each function here restates one of
them as plain loops on floats, the same IEEE operations in the same order, which numba compiles
without fast-math (no contracted multiply-add), so the floats are the NumPy form's bit for bit
(tests/test_onboard_speed.py, tests/test_onboard_frames.py,
tests/test_onboard_kernel_frames.py):

- NumPy's sums over a row axis (``x.reshape(1, n, 4).mean(axis=1)``, ``np.add.accumulate``)
  add the rows in order from the first; its sum over a short last axis (4 motors,
  ``.sum(axis=2)``; NumPy's pairwise sum is sequential under 8 elements) in order too: the
  loops add in that order (measured on 200,000 random rows with NumPy 2.4: every sum equal);
- ``np.maximum(a, 0.0)`` keeps ``a`` where ``a >= 0`` (``-0.0`` too) or NaN; ``np.clip`` is
  ``minimum(maximum(x, lo), hi)``; ``x ** 2`` on an array is ``x * x``; the loops write those.

They are used only where numba compiled them (:func:`load`; ``MUJOCO_ROVER_JIT=0`` as for
:mod:`analytic_model.onboard.kernel`, or numba missing: the NumPy forms run, which are the
reference the tests hold these to). numba compiles them at their first call in a process with
an empty cache (``cache=True``, beside this file), then loads them. Numbers only: this module
never imports mujoco.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["COMPILED", "load", "currents_block", "best_last", "detect", "sums_extend",
           "page_extend", "frame_contexts", "frame_signals", "group_rows", "frame_dropouts",
           "frame_advance", "IST"]

#: Whether the functions below are compiled (known after :func:`load`).
COMPILED = False
_LOADED = False
_KERNELS = ("currents_block", "_max0", "_glr_at", "best_last", "detect", "sums_extend",
            "_page_step", "page_extend", "frame_contexts", "_nan0", "_ring_diff",
            "frame_signals", "group_rows", "frame_dropouts", "frame_advance")


def load() -> bool:
    """Compile the kernels with numba where it is installed (once); returns :data:`COMPILED`.
    ``MUJOCO_ROVER_JIT=0``: leave them uncompiled (the callers then use the NumPy forms)."""
    global COMPILED, _LOADED
    if _LOADED:
        return COMPILED
    _LOADED = True
    from .kernel import compile_in
    COMPILED = compile_in(globals(), _KERNELS)
    return COMPILED


def currents_block(U, W, I, side, n, R, emf, i_max, w1, inv_r, eiv, reg, keep, nuis, gain_sigma,
                   offset_sigma, S, row):
    """One block of the currents' test: ``S[row + 1] = S[row] + x`` with ``x`` (hypotheses, 3)
    the block terms ``(a, c, d)`` of :func:`analytic_model.detect.motors._terms_all` on
    :func:`~analytic_model.detect.motors._blocks` of ``U`` (n + 1, 2), ``W``, ``I`` (n + 1, 4)
    from tick 1 (the tick before the block gives the voltage held over its first).

    ``side`` (4,) each motor's side (:data:`analytic_model.current.SIDE_INDEX`); ``R`` the
    motor resistance, ``emf`` ``K N``; ``i_max`` the sense's full scale less half an LSB;
    ``w1`` ``1 / block_sigma ** 2``; ``inv_r`` ``1 / R``; ``eiv`` (hypotheses,) each one's
    errors-in-variables term; ``reg`` (hypotheses,) its regressor (0 emf, 1 ihat, 2 one,
    3 volt); ``keep`` (hypotheses, 4) the motors it moves; ``nuis``, ``gain_sigma``,
    ``offset_sigma`` the bias bound's figures."""
    rb = [0.0, 0.0, 0.0, 0.0]
    okf = [0.0, 0.0, 0.0, 0.0]
    ib = [0.0, 0.0, 0.0, 0.0]
    eb = [0.0, 0.0, 0.0, 0.0]
    vb = [0.0, 0.0, 0.0, 0.0]
    yb = [0.0, 0.0, 0.0, 0.0]
    mv = [False, False, False, False]
    for m in range(4):
        s_r = s_ok = s_i = s_e = s_v = s_y = 0.0
        for j in range(1, n + 1):
            v = U[j - 1, side[m]]
            w = W[j, m]
            ih = (v - emf * w) / R
            r = I[j, m] - ih
            ok = (r - r == 0.0) and abs(I[j, m]) < i_max     # finite and under full scale
            x_r = r if ok else 0.0
            x_ok = 1.0 if ok else 0.0
            x_i = ih if ok else 0.0
            x_e = emf * w / R if ok else 0.0
            x_v = v / R if ok else 0.0
            x_y = I[j, m] if ok else 0.0
            if j == 1:
                s_r, s_ok, s_i, s_e, s_v, s_y = x_r, x_ok, x_i, x_e, x_v, x_y
            else:
                s_r += x_r
                s_ok += x_ok
                s_i += x_i
                s_e += x_e
                s_v += x_v
                s_y += x_y
            if w == w and w != 0.0:
                mv[m] = True
        rb[m], okf[m], ib[m] = s_r / n, s_ok / n, s_i / n
        eb[m], vb[m], yb[m] = s_e / n, s_v / n, s_y / n
    wgt = [0.0, 0.0, 0.0, 0.0]
    one = [0.0, 0.0, 0.0, 0.0]
    bound = [0.0, 0.0, 0.0, 0.0]
    for m in range(4):
        good = okf[m] > 1.0 - 1e-9
        wgt[m] = w1 if good else 0.0
        one[m] = inv_r if good else 0.0
        bound[m] = nuis * (gain_sigma * abs(yb[m]) + offset_sigma)
    for h in range(len(reg)):
        a = c = d = 0.0
        for m in range(4):
            g = reg[h]
            phi = eb[m] if g == 0 else (ib[m] if g == 1 else (one[m] if g == 2 else vb[m]))
            e = eiv[h] * (1.0 if mv[m] else 0.0)
            w = wgt[m]
            ta = w * (phi * rb[m] - e) if keep[h, m] else 0.0
            tc = w * (phi * phi + abs(e)) if keep[h, m] else 0.0
            td = w * abs(phi) * bound[m] if keep[h, m] else 0.0
            if m == 0:
                a, c, d = ta, tc, td
            else:
                a += ta
                c += tc
                d += td
        S[row + 1, h, 0] = S[row, h, 0] + a
        S[row + 1, h, 1] = S[row, h, 1] + c
        S[row + 1, h, 2] = S[row, h, 2] + d


def _max0(a):
    """``np.maximum(a, 0.0)``: ``a`` where ``a >= 0`` or NaN."""
    return a if (a >= 0.0 or a != a) else 0.0


def _glr_at(A, C, D, lo, hi, fixed, is_fixed):
    """The GLR of one hypothesis on one window's sums (``C > 0``):
    :func:`analytic_model.detect.motors._stats` element-wise, the same operations."""
    th = A / C
    beta = D / C
    if is_fixed:
        dist = _max0(abs(th - fixed) - beta)
        at = abs(th)
        q = _max0(at - beta) / (at if at >= 1e-300 or at != at else 1e-300)
        return 0.5 * th * th * C * (q * q) - 0.5 * dist * dist * C
    # np.clip: minimum(maximum(th, lo), hi), each keeping a NaN first argument
    thc = th if (th != th or th > lo) else lo
    thc = thc if (thc != thc or thc < hi) else hi
    g_free = thc * A - 0.5 * thc * thc * C
    at = abs(thc)
    ex = _max0(at - beta)
    scale = ex / (at if at >= 1e-300 or at != at else 1e-300) if at > 0 else 0.0
    return g_free * scale * scale


def best_last(S, k, jmax, lo, hi, fixed, is_fixed):
    """:meth:`analytic_model.detect.motors.AlarmStream.best_last`: the largest GLR over the
    windows of 1 to ``jmax`` blocks ending at block ``k`` (running sums ``S``, row ``k + 1``
    after it) and the hypotheses (``lo``, ``hi``, ``fixed``, ``is_fixed`` per hypothesis)."""
    best = -math.inf
    for h in range(S.shape[1]):
        a1, c1, d1 = S[k + 1, h, 0], S[k + 1, h, 1], S[k + 1, h, 2]
        for b in range(jmax):
            jj = k - b
            if jj < 0:
                continue
            C = c1 - S[jj, h, 1]
            if not C > 0:
                continue
            g = _glr_at(a1 - S[jj, h, 0], C, d1 - S[jj, h, 2], lo[h], hi[h], fixed[h],
                        is_fixed[h])
            if g != g:
                return g
            if g > best:
                best = g
    return best


def detect(cs, ks, jmax, lo, hi, fixed, is_fixed, best, onset):
    """:func:`analytic_model.detect.motors._detect`: for each block of ``ks`` the largest GLR
    over the windows of 1 to ``jmax`` blocks ending there and over the hypotheses (written to
    ``best``), and the first block of the window that gave it (``onset``). ``cs`` (hypotheses,
    3, blocks + 1) the running sums of ``(a, c, d)`` from 0. The same choices as NumPy's:
    per hypothesis the first window of the largest (``np.argmax``: a NaN first), kept over the
    hypotheses before it only where strictly larger."""
    for i in range(len(ks)):
        k = ks[i]
        bi = -math.inf
        oi = 0
        for h in range(cs.shape[0]):
            m = -math.inf
            li = 0
            for b in range(jmax):
                jj = k - b
                g = -math.inf
                if jj >= 0:
                    C = cs[h, 1, k + 1] - cs[h, 1, jj]
                    if C > 0:
                        g = _glr_at(cs[h, 0, k + 1] - cs[h, 0, jj], C,
                                    cs[h, 2, k + 1] - cs[h, 2, jj], lo[h], hi[h], fixed[h],
                                    is_fixed[h])
                if b == 0:
                    m = g
                elif m == m and (g != g or g > m):
                    m = g
                    li = b
            if m > bi:
                bi = m
                oi = k - li
        best[i] = bi
        onset[i] = oi


def sums_extend(tail, x, n, p, diff, cnt):
    """:meth:`analytic_model.onboard.frames.Sums.extend` for ``width`` columns: ``tail``
    (T, w) the last running sums (row ``T - 1`` the sum after ``p`` samples), ``x`` (m, w) the
    new samples, ``n`` (w,) each column's window; writes ``diff`` and ``cnt`` (m, w) and returns
    the new tail (the last ``max(n) + 1`` sums)."""
    T, w = tail.shape
    m = x.shape[0]
    nmax = 0
    for j in range(w):
        if n[j] > nmax:
            nmax = n[j]
    full = np.empty((T + m, w))
    full[:T] = tail
    for j in range(w):
        s = tail[T - 1, j]
        for i in range(m):
            s = s + x[i, j]
            full[T + i, j] = s
    base = p - T + 1
    for i in range(m):
        idx = p + 1 + i
        for j in range(w):
            lo = idx - n[j]
            if lo < 0:
                lo = 0
            diff[i, j] = full[idx - base, j] - full[lo - base, j]
            cnt[i, j] = idx - lo
    keep = nmax + 1
    if T + m < keep:
        keep = T + m
    return full[T + m - keep:].copy()


def page_extend(s, mn, z, dd, out):
    """:meth:`analytic_model.onboard.frames.Page.extend` for ``w`` columns: ``s``, ``mn``
    (2 w,) the running sums and minima of both sides (updated), ``z``, ``dd`` (m, w) the new
    normalised samples and drifts; writes the statistic (the larger side) into ``out``."""
    m, w = z.shape
    for i in range(m):
        for j in range(w):
            out[i, j] = _page_step(s, mn, j, w, z[i, j], dd[i, j])


def frame_contexts(yr, ol, ctx_m, U, a, consts, ids, lut, state, ctx, held):
    """The manoeuvre context and the held flag of a frame's ticks ``a ..``
    (:meth:`analytic_model.onboard.diagnosis.OnboardDiagnosis._advance` and ``_held``, the
    NumPy expressions element by element): ``yr``, ``ol`` the measured and the open-loop
    model's yaw rate (NaN as 0), ``ctx_m`` (m, 3) the 1 s trailing means of the measured yaw
    rate, speed and the model's yaw rate, ``U`` (m, 2) the commands. ``consts`` = (TURN_RATE, TIGHT_TURN_RATE, SPIN_SPEED,
    STILL_V, STOP_SPEED), ``ids`` = (turning, straight, tight turn, spin, stopping, still);
    ``lut`` which contexts are held; ``state`` = (sharp before the frame, the start of its
    sharp stretch, the last tick held by its own context, the most it holds, the tail), its
    first three updated. Writes ``ctx`` and ``held``."""
    turn, tight, spin, still_v, stop = consts[0], consts[1], consts[2], consts[3], consts[4]
    sharp_prev, start, last = state[0] != 0, state[1], state[2]
    n_held, n_tail = state[3], state[4]
    for i in range(len(yr)):
        m0, m1, m2 = abs(ctx_m[i, 0]), abs(ctx_m[i, 1]), abs(ctx_m[i, 2])
        c = ids[0] if m0 > turn else ids[1]
        if (m0 >= tight or abs(yr[i]) >= tight) and (m2 >= tight or abs(ol[i]) >= tight):
            c = ids[2] if m1 >= spin else ids[3]
        if abs(U[i, 0]) <= still_v and abs(U[i, 1]) <= still_v:
            c = ids[4] if m1 > stop else ids[5]
        ctx[i] = c
        k = a + i
        sharp = lut[c]
        if sharp and not sharp_prev and k > start:        # a rise: np.maximum.accumulate
            start = k
        sharp_prev = sharp
        if sharp and k - start < n_held and k > last:
            last = k
        held[i] = last >= 0 and k - last <= n_tail
    state[0] = 1 if sharp_prev else 0
    state[1] = start
    state[2] = last


def _nan0(x):
    """:func:`analytic_model.onboard.frames.nan0` of one value."""
    return 0.0 if x != x else x


def _ring_diff(ring, j, p, n, x):
    """Sample ``p + 1`` of column ``j`` of a running sum kept in ``ring`` (its last
    ``len(ring)`` sums, sum ``q`` at row ``q % len(ring)``, sum 0 = 0), differenced over the
    last ``n`` samples: ``(C_p+1 - C_lo, p + 1 - lo)``, ``lo = max(p + 1 - n, 0)``, the floats of
    :meth:`analytic_model.onboard.frames.Sums.extend` (the running sum adds in sequence from
    0, as ``np.add.accumulate`` does; ``len(ring) > n``, so sum ``lo`` is still held)."""
    R = ring.shape[0]
    c = ring[p % R, j] + x
    ring[(p + 1) % R, j] = c
    lo = p + 1 - n
    if lo < 0:
        lo = 0
    return c - ring[lo % R, j], p + 1 - lo


def frame_signals(Y, U, RY, OL, a, b, ctx_ring, fresh_ring, fconst, lut, ist, fst, held_log,
                  anchor, cos_log, sin_log, sig, ctx, held):
    """The signals of a frame (ticks ``a .. b``, ``b - a`` less than the pose horizon ``h``) of
    :meth:`analytic_model.onboard.diagnosis.OnboardDiagnosis._advance`, the NumPy form's
    expressions element by element: the context's 1 s trailing means (``ctx_ring``), the
    contexts and held flags (:func:`frame_contexts`, written to ``ctx``, ``held`` and
    ``held_log``), the bounded pose, the fresh-heading mean (``fresh_ring``) and the heading
    anchor (written to ``anchor``), and the heading-anchored position, rotated by the anchor
    ``h`` ticks ago: its cosine and sine NumPy's, taken after it was written (``cos_log``,
    ``sin_log``; before ``h``, those of 0). ``Y``, ``U``, ``RY``, ``OL`` the logs so far (rows
    ``0 .. b`` at least). ``fconst`` the contexts' bounds (:func:`frame_contexts`' ``consts``),
    then the cosine and sine of 0.

    ``sig`` (m, 6) per tick: the channel signals ``u v r x y psi``. ``ist`` the integer state
    and settings (:data:`IST`), updated; ``fst`` (the heading before the frame, the last
    anchor), updated."""
    h, w_ctx, w_fresh = ist[9], ist[11], ist[12]
    cos0, sin0 = fconst[5], fconst[6]
    m = b + 1 - a
    yr = np.empty(m)
    ol = np.empty(m)
    ctx_m = np.empty((m, 3))
    p = ist[5]
    for i in range(m):
        k = a + i
        y2, y0, o = _nan0(Y[k, 2]), _nan0(Y[k, 0]), _nan0(OL[k, 0])
        yr[i] = y2
        ol[i] = o
        d0, n0 = _ring_diff(ctx_ring, 0, p, w_ctx, y2)
        d1, n1 = _ring_diff(ctx_ring, 1, p, w_ctx, y0)
        d2, n2 = _ring_diff(ctx_ring, 2, p, w_ctx, o)
        ctx_m[i, 0], ctx_m[i, 1], ctx_m[i, 2] = d0 / n0, d1 / n1, d2 / n2
        p += 1
    ist[5] = p
    frame_contexts(yr, ol, ctx_m, U[a:b + 1], a, fconst[0:5], ist[13:19], lut, ist[0:5], ctx,
                   held)
    psi_prev, cur = fst[0], fst[1]
    p = ist[6]
    for i in range(m):
        k = a + i
        held_log[k, 0] = 1.0 if held[i] else 0.0
        r0, r1, r2 = _nan0(RY[k, 0]), _nan0(RY[k, 1]), _nan0(RY[k, 2])
        b0, b1, b2 = _nan0(RY[k, 3]), _nan0(RY[k, 4]), _nan0(RY[k, 5])
        b3, b4 = _nan0(Y[k, 3]), _nan0(Y[k, 4])
        psi5 = b2                  # the heading residual (NaN as 0), before the pose's bound
        co, si = cos0, sin0
        if k >= h:                 # the bounded pose: x_k - x_k-H; the anchor H ago
            b0 = b0 - _nan0(RY[k - h, 3])
            b1 = b1 - _nan0(RY[k - h, 4])
            b2 = b2 - _nan0(RY[k - h, 5])
            b3 = b3 - _nan0(Y[k - h, 3])
            b4 = b4 - _nan0(Y[k - h, 4])
            co, si = cos_log[k - h, 0], sin_log[k - h, 0]
        dx, dy = b3 - b0, b4 - b1
        sig[i, 0], sig[i, 1], sig[i, 2], sig[i, 5] = r0, r1, r2, b2
        sig[i, 3] = b3 - (co * dx - si * dy)
        sig[i, 4] = b4 - (si * dx + co * dy)
        # the fresh headings' mean of the heading residual, held where none is fresh
        psi = Y[k, 5]
        fresh = psi != psi_prev or k == 0
        psi_prev = psi
        cm0, _ = _ring_diff(fresh_ring, 0, p, w_fresh, psi5 if fresh else 0.0)
        cm1, _ = _ring_diff(fresh_ring, 1, p, w_fresh, 1.0 if fresh else 0.0)
        p += 1
        if cm1 > 0:                         # np.where(cm1 > 0, cm0 / np.maximum(cm1, 1), nan)
            mean = cm0 / (cm1 if cm1 >= 1.0 else 1.0)
            if mean - mean == 0.0:          # finite: the anchor moves
                cur = mean
        anchor[k, 0] = cur
    ist[6] = p
    fst[0], fst[1] = psi_prev, cur


def _page_step(s, mn, j, w, z, d):
    """One sample of column ``j`` of :func:`page_extend` (``w`` columns): the statistic."""
    s[j] = s[j] + (z - d)
    s[w + j] = s[w + j] + (-z - d)
    if s[j] < mn[j] or s[j] != s[j]:
        mn[j] = s[j]
    if s[w + j] < mn[w + j] or s[w + j] != s[w + j]:
        mn[w + j] = s[w + j]
    g1 = s[j] - (mn[j] if mn[j] <= 0.0 or mn[j] != mn[j] else 0.0)
    g2 = s[w + j] - (mn[w + j] if mn[w + j] <= 0.0 or mn[w + j] != mn[w + j] else 0.0)
    return g1 if (g1 >= g2 or g1 != g1) else g2


def group_rows(X, xr0, cols, nan_zero, r0, rows, ctx, held, a, ctx_last, held_last, k0,
               ring, ist, gi, ia, ba, fa, sm, wsm, threshold, Z, D):
    """One group's rows ``r0 .. r0 + rows - 1`` of a frame (``_advance``): the samples
    ``X[xr0 + i, cols[j]]`` (NaN as 0 with ``nan_zero``), their trailing means (the running
    sums in ``ring``, windows ``ia[0]``, ``ist[gi]`` the samples taken), and from row ``k0`` on
    the normalisation ``z = (mean - centre[c]) / spread[c]``, drift ``drift[c]`` (``fa``: the
    centres, spreads and drifts per context and residual; both 0 in a held row for a held
    residual, ``ba[0]``) in the row's tick's context (``ctx``, ``held`` of ticks ``a ..``; the
    tick before, ``ctx_last``, ``held_last``), written to ``Z``, ``D`` at row ``r - k0``, the
    CUSUM (``sm``: its running sums and minima, both sides), the first firing (``ia[1]``, -1:
    none; a new one also in ``ia[2]``) and the later fault's watch where one is on (``ba[1]``;
    from row ``ia[3]``; ``wsm`` (w, 4) its sums and minima; fired: ``ba[2]``). Returns 1 if a
    residual fired, + 2 if a watch did."""
    n, fired, newf, wk0 = ia[0], ia[1], ia[2], ia[3]
    held_cols, won, wfired = ba[0], ba[1], ba[2]
    mean, spread, drift = fa[0], fa[1], fa[2]
    s, mn = sm[0], sm[1]
    w = len(cols)
    p = ist[gi]
    out = 0
    for j in range(w):
        newf[j] = -1
    for i in range(rows):
        r = r0 + i
        t = r - a
        c = ctx[t] if t >= 0 else ctx_last
        hk = held[t] if t >= 0 else held_last
        for j in range(w):
            x = X[xr0 + i, cols[j]]
            if nan_zero and x != x:
                x = 0.0
            dif, cnt = _ring_diff(ring, j, p, n[j], x)
            if r < k0:
                continue
            if hk and held_cols[j]:
                z = 0.0
                d = 0.0
            else:
                z = (dif / cnt - mean[c, j]) / spread[c, j]
                d = drift[c, j]
            Z[r - k0, j] = z
            D[r - k0, j] = d
            g = _page_step(s, mn, j, w, z, d)
            if fired[j] < 0 and g > threshold[j]:
                fired[j] = r
                newf[j] = r
                out |= 1
            if won[j] and r >= wk0[j]:
                gw = _page_step(wsm[j, 0:2], wsm[j, 2:4], 0, 1, z, d)
                if not wfired[j] and gw > threshold[j]:
                    wfired[j] = True
                    out |= 2
        p += 1
    ist[gi] = p
    return out


def frame_dropouts(RY, RU, a, b, drop, inputs, n_drop, k0):
    """:meth:`analytic_model.onboard.diagnosis.OnboardDiagnosis._frame_dropouts`: each channel
    (``RY``'s columns ``drop[0]``; with ``inputs``, one: both of ``RU``'s columns, row ``j``
    read at tick ``j + 1``) whose NaN stretch reached ``n_drop`` rows at a row of the frame,
    from row ``k0`` on, the first time: ``drop[2]`` that row (-1: not yet), ``drop[3]`` its
    stretch's first; ``drop[1]`` each one's last reporting row (-1: none). Returns 4 if one
    did."""
    cols, last_ok, row, start = drop[0], drop[1], drop[2], drop[3]
    out = 0
    if inputs:
        if b < 1:
            return 0
        lo = a if a > 1 else 1
        for j in range(lo - 1, b):
            if not (RU[j, 0] != RU[j, 0] and RU[j, 1] != RU[j, 1]):
                last_ok[0] = j
            elif row[0] < 0 and j - last_ok[0] >= n_drop and j >= k0:
                row[0] = j
                start[0] = last_ok[0] + 1
                out = 4
        return out
    for i in range(len(cols)):
        for j in range(a, b + 1):
            v = RY[j, cols[i]]
            if v == v:
                last_ok[i] = j
            elif row[i] < 0 and j - last_ok[i] >= n_drop and j >= k0:
                row[i] = j
                start[i] = last_ok[i] + 1
                out = 4
    return out


#: The integer state and settings of :func:`frame_advance` (``ist``), by index: the held
#: stretches' (:func:`frame_contexts`' ``state``: sharp before the frame, the start of its
#: sharp stretch, the last tick held by its own context, the most it holds, the tail), the
#: samples the context's and the fresh-heading sums took, the context and the held flag of
#: the tick before the frame, the pose horizon ``h``, the warm-up ``k0``, the context's and
#: the fresh-heading sums' windows, the six context ids (:func:`frame_contexts`' ``ids``),
#: the samples each group's sums took (output residuals, GENISA's), the dropout persistence,
#: whether the dropouts are the input residuals'.
IST = ("sharp_prev", "sharp_start", "last_held", "n_held", "n_tail", "ctx_p", "fresh_p",
       "ctx_last", "held_last", "h", "k0", "w_ctx", "w_fresh", "id_turning", "id_straight",
       "id_tight", "id_spin", "id_stopping", "id_still", "out_p", "in_p", "n_drop",
       "drop_inputs")


def frame_advance(Y, U, RY, RU, OL, a, b, ja, held, held_log, anchor, cos_log, sin_log,
                  o_Z, o_D, i_Z, i_D, ctx_ring, fresh_ring, fconst, lut, ist, fst,
                  o_cols, o_ring, o_ia, o_ba, o_fa, o_sm, o_wsm, o_thr,
                  i_cols, i_ring, i_ia, i_ba, i_fa, i_sm, i_wsm, i_thr, drop):
    """A frame (ticks ``a .. b``, fewer than the pose horizon) of
    :meth:`analytic_model.onboard.diagnosis.OnboardDiagnosis._advance` in one call: its
    signals (:func:`frame_signals`; ``held`` (m,) the held flags written), the output
    residuals' group on its ticks (``o_*``, :func:`group_rows` on the signals' columns
    ``o_cols``) and GENISA's input residuals' group on its rows ``ja .. b - 1`` (``i_*``,
    ``RU``'s columns ``i_cols``, NaN as 0; none without columns), each row in its own tick's
    context, then the dropouts (:func:`frame_dropouts`, ``drop``). ``ist`` as :data:`IST`.
    Returns the flags of :func:`group_rows` and :func:`frame_dropouts`, or-ed. The caller
    takes NumPy's cosine and sine of the anchors written (``anchor``'s rows) into ``cos_log``,
    ``sin_log`` before a frame reads them, a horizon later. The arguments after ``i_D`` change
    in place only (the caller keeps them in one tuple); the logs before it may be reallocated
    as they grow. (Each argument costs numba's dispatch a type check, about 0.07 us with warm
    caches and several times that in the control loop: the arrays are packed.)"""
    m = b + 1 - a
    k0 = ist[10]
    sig = np.empty((m, 6))
    ctx = np.empty(m, dtype=np.int64)
    frame_signals(Y, U, RY, OL, a, b, ctx_ring, fresh_ring, fconst, lut, ist, fst, held_log,
                  anchor, cos_log, sin_log, sig, ctx, held)
    ctx_last, held_last = ist[7], ist[8] != 0
    out = 0
    if len(o_cols):
        out |= group_rows(sig, 0, o_cols, False, a, m, ctx, held, a, ctx_last, held_last, k0,
                          o_ring, ist, 19, o_ia, o_ba, o_fa, o_sm, o_wsm, o_thr, o_Z, o_D)
    if len(i_cols) and b > ja:
        out |= group_rows(RU, ja, i_cols, True, ja, b - ja, ctx, held, a, ctx_last, held_last,
                          k0, i_ring, ist, 20, i_ia, i_ba, i_fa, i_sm, i_wsm, i_thr, i_Z, i_D)
    ist[7] = ctx[m - 1]
    ist[8] = 1 if held[m - 1] else 0
    out |= frame_dropouts(RY, RU, a, b, drop, ist[22] != 0, ist[21], k0)
    return out
