"""FDIR's usual tick only notes what it was given; the dead reckoning's sums, its history rows and
the manoeuvre context's trailing sums are made from the notes when read (``FDIR._fold``,
``FDIR._fold_context``). They must be the floats the per-tick recurrence makes, to the bit:
each is checked against that recurrence written out here, over ticks that cross several folds
(``_FOLD_TICKS``), a held heading (the gyro carries it), NaN readings, and an exclusion that
starts mid-fold and then runs the excluded tick's own (unfolded) arithmetic.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from analytic_model import fdir

DT = 0.01


def _readings(n: int, seed: int = 3):
    rng = np.random.default_rng(seed)
    ys = []
    for k in range(n):
        y = np.array([1.0 + 0.1 * rng.standard_normal(), 0.05 * rng.standard_normal(),
                      0.3 * math.sin(0.01 * k) + 0.01 * rng.standard_normal(),
                      0.01 * k, 0.002 * k, 0.003 * k + 0.01 * rng.standard_normal()])
        if k % 10:                      # a 10 Hz heading, held between its samples
            y[5] = ys[-1][5]
        ys.append(y)
    return ys


class _Reference:
    """The dead reckoning's recurrence, one tick at a time (docs/fdir.md; the operations of
    ``FDIR.measurement`` on a tick): increments from the values used the tick before."""

    def __init__(self):
        self.good = [0.0] * 6
        self.psi = 0.0
        self.cum = [0.0] * 5
        self.rows = []

    def tick(self, t, used):
        u, v, r = self.good[0], self.good[1], self.good[2]
        c, s = math.cos(self.psi), math.sin(self.psi)
        d = (DT * (u * c - v * s), DT * (u * s + v * c), DT * r)
        self.cum[0] += d[0]
        self.cum[1] += d[1]
        self.cum[2] += d[2]
        U2 = u * u + v * v
        self.cum[3] += U2 * DT
        self.cum[4] += 0.5 * math.sqrt(U2) * abs(r) * DT * DT
        self.psi = used[5] if used[5] != self.good[5] else self.psi + DT * self.good[2]
        self.good = list(used)
        self.rows.append((float(t), *self.cum, used[3], used[4], used[5], used[2]))


def test_folded_dead_reckoning_is_the_per_tick_recurrence():
    n, k_ex = 3 * fdir._FOLD_TICKS + 77, 2 * fdir._FOLD_TICKS + 40    # mid-fold exclusion
    f, ref = fdir.FDIR(DT, (-12.0, 12.0)), _Reference()
    for k, y in enumerate(_readings(n)):
        t = k * DT
        used = f.measurement(y, t, [1.0, 0.0, 0.0], y)
        ref.tick(t, used)
        if k == k_ex:
            f.observe([{"event": "finding", "t_s": t, "location": "sensor.x", "kind": "stuck",
                        "onset_s": t - 1.0, "magnitude": None, "decided_s": t}], t)
            assert f.mode == "exclude"
        if k in (fdir._FOLD_TICKS - 1, k_ex - 5, k_ex + 30, n - 1):
            f._fold()
            assert f._cum == ref.cum, k
            assert list(f._hist) == ref.rows[-len(f._hist):], k
            assert f._psi_dr == ref.psi and f._good == ref.good, k


@pytest.mark.parametrize("active", [False, True])
def test_folded_context_sums_are_the_per_tick_trailing_sums(active):
    """Folded in blocks (the usual tick), or one tick at a time (a response active: every
    check reads the context)."""
    n_win = int(round(1.0 / DT))
    f = fdir.FDIR(DT, (-12.0, 12.0))
    if active:
        f.observe([{"event": "finding", "t_s": 0.0, "location": "input.left", "kind": "offset",
                    "onset_s": 0.0, "magnitude": -1.0, "decided_s": 0.0}], 0.0)
        assert f.mode == "compensate"
    ys = _readings(3 * fdir._FOLD_TICKS + 11)
    for k in range(0, len(ys), 97):
        ys[k][0] = math.nan             # a reading lost: 0 in the context's means
    h, s0, s1 = [], 0.0, 0.0
    for k, y in enumerate(ys):
        f.check(k * DT, y, [0.0] * 6, None)
        u0 = float(y[0]) if y[0] == y[0] else 0.0
        r0 = float(y[2])
        h.append((u0, r0))
        s0 += u0
        s1 += r0
        if len(h) > n_win:
            a, b = h.pop(0)
            s0 -= a
            s1 -= b
        if k in (5, fdir._FOLD_TICKS, 2 * fdir._FOLD_TICKS + 3, len(ys) - 1):
            f._fold_context()
            assert f._ctx_sum == [s0, s1] and list(f._ctx_hist) == h, k
