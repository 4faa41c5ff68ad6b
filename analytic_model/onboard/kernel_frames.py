"""The onboard diagnosis's frame-end arithmetic as compiled loops: the motor currents' block
test (:class:`analytic_model.detect.motors.AlarmStream`) and the alarm's recursions
(:class:`analytic_model.onboard.frames.Sums`, :class:`~analytic_model.onboard.frames.Page`).

Their NumPy forms work on arrays of 25 rows (a 0.25 s frame at 100 Hz) or 16 x 80 (the
currents' hypotheses x windows), whose cost is NumPy's per-call overhead, not the arithmetic
(docs/performance.md, "The onboard diagnosis in the loop"). Each function here restates one of
them as plain loops on floats, the same IEEE operations in the same order, which numba compiles
without fast-math (no contracted multiply-add), so the floats are the NumPy form's bit for bit
(tests/test_onboard_speed.py, tests/test_onboard_frames.py):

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
           "page_extend", "frame_contexts", "normalise_cusum"]

#: Whether the functions below are compiled (known after :func:`load`).
COMPILED = False
_LOADED = False
_KERNELS = ("currents_block", "_max0", "_glr_at", "best_last", "detect", "sums_extend",
            "page_extend", "frame_contexts", "normalise_cusum")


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
            zi, di = z[i, j], dd[i, j]
            s[j] = s[j] + (zi - di)
            s[w + j] = s[w + j] + (-zi - di)
            if s[j] < mn[j] or s[j] != s[j]:
                mn[j] = s[j]
            if s[w + j] < mn[w + j] or s[w + j] != s[w + j]:
                mn[w + j] = s[w + j]
            g1 = s[j] - (mn[j] if mn[j] <= 0.0 or mn[j] != mn[j] else 0.0)
            g2 = s[w + j] - (mn[w + j] if mn[w + j] <= 0.0 or mn[w + j] != mn[w + j] else 0.0)
            out[i, j] = g1 if (g1 >= g2 or g1 != g1) else g2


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


def normalise_cusum(m, s0, c, hk, mean, spread, drift, held_cols, s, mn, threshold, z, d, g,
                    first):
    """One group's frame from row ``s0`` on (``_advance``): ``z = (m - mean[c]) / spread[c]``
    and ``d = drift[c]`` per row and residual, both 0 where the row is held (``hk``) for a
    held residual (``held_cols``); the CUSUM advanced over them (:func:`page_extend`, state
    ``s``, ``mn``) into ``g``; ``first`` per residual the first row whose statistic is above
    its threshold (-1: none)."""
    rows, w = z.shape
    for i in range(rows):
        ci = c[s0 + i]
        for j in range(w):
            if hk[s0 + i] and held_cols[j]:
                z[i, j] = 0.0
                d[i, j] = 0.0
            else:
                z[i, j] = (m[s0 + i, j] - mean[ci, j]) / spread[ci, j]
                d[i, j] = drift[ci, j]
    page_extend(s, mn, z, d, g)
    for j in range(w):
        first[j] = -1
        for i in range(rows):
            if g[i, j] > threshold[j]:
                first[j] = i
                break
