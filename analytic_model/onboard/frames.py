"""The onboard detection's recursions over a frame of ticks, with their state carried across
frames: what :class:`analytic_model.onboard.OnboardDiagnosis` advances at each frame end.

Each is the one-pass form's array expression (:mod:`analytic_model.evaluation`,
:func:`analytic_model.signals.trailing_mean`) on the frame's new samples, started from the state
the last frame left, so the floats are the one-pass form's on the log so far, bit for bit
(tests/test_onboard_frames.py):

- :class:`Sums`: a running sum differenced over the last ``n`` samples (the trailing means,
  the fresh-heading mean): ``np.add.accumulate`` from the last sum adds in sequence, as
  ``np.cumsum`` over the whole log does;
- :class:`Page`: the two-sided CUSUM in Lindley's closed form, ``g = S - min(min_j S_j, 0)``,
  the running sums and minima carried.

Each keeps only the last samples it needs (``n + 1`` sums, the last sums and minima). The
bounded pose (``x_k - x_k-H``) and the heading anchor ``H`` ago are read from the object's log.
Numbers only: this module never imports mujoco.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["Sums", "Page", "nan0"]

_KF = None


def _kernels():
    """:mod:`analytic_model.onboard.kernel_frames` where numba compiles it, else None (the
    NumPy forms below run: ``MUJOCO_ROVER_JIT=0``, or numba missing)."""
    global _KF
    if _KF is None:
        from . import kernel_frames
        _KF = kernel_frames if kernel_frames.load() else False
    return _KF or None


def nan0(x: np.ndarray) -> np.ndarray:
    """NaN as 0 (:func:`numpy.nan_to_num` as the one-pass form calls it on finite data)."""
    return np.where(np.isnan(x), 0.0, x)


class Sums:
    """The running sum of a signal, differenced over its last ``n`` samples.

    :meth:`extend` takes the frame's new samples and returns, per sample ``k`` (counted from
    the first sample ever), ``(C_k+1 - C_lo, k + 1 - lo)`` with ``lo = max(k + 1 - n, 0)`` and
    ``C`` the running sum from 0: the numerator and denominator of
    :func:`analytic_model.signals.trailing_mean`. With ``width``, ``width`` signals side by side
    (samples ``(m, width)``), each with its own ``n`` (a sequence): the columns add in sequence
    each on its own (``np.add.accumulate`` along the samples)."""

    __slots__ = ("n", "nmax", "tail", "p", "dtype", "cols", "_steady")

    def __init__(self, n, dtype=float, width: int | None = None):
        self.n = int(n) if width is None else np.asarray(n, dtype=np.int64).reshape(width)
        self.nmax = int(np.max(self.n))
        self.dtype = dtype
        self.tail = np.zeros(1 if width is None else (1, width), dtype=dtype)
        self.cols = None if width is None else np.arange(width)
        self.p = 0                                 # samples taken
        self._steady: dict = {}                    # frame length -> its index arrays

    def _index(self, m: int):
        """Rows of ``[tail, new sums]`` to difference for ``m`` new samples, and the counts."""
        if self.p >= self.nmax and m in self._steady:
            return self._steady[m]      # a full tail: the same rows every frame of this length
        base = self.p - len(self.tail) + 1         # the sample count row 0 is the sum after
        idx = np.arange(self.p + 1, self.p + m + 1)
        if self.cols is not None:
            idx = idx[:, None]
        lo = np.maximum(idx - self.n, 0)
        out = (idx - base, lo - base, idx - lo)
        if self.p >= self.nmax:
            self._steady[m] = out
        return out

    def extend(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m = len(x)
        if self.cols is not None and self.dtype is float and _kernels() is not None and \
                np.ndim(x) == 2 and np.shape(x)[1] == len(self.cols):
            # compiled (analytic_model.onboard.kernel_frames.sums_extend): the same floats
            x = np.asarray(x, dtype=float)
            diff = np.empty((m, len(self.cols)))
            cnt = np.empty((m, len(self.cols)), dtype=np.int64)
            self.tail = _KF.sums_extend(self.tail, x, self.n, self.p, diff, cnt)
            self.p += m
            return diff, cnt
        c = np.add.accumulate(np.concatenate((self.tail[-1:], np.asarray(x, dtype=self.dtype))),
                              axis=0)
        full = np.concatenate((self.tail, c[1:]))
        now, lo, cnt = self._index(m)
        if self.cols is None:
            diff = full[now] - full[lo]
        else:
            diff = full[now, self.cols] - full[lo, self.cols]
        self.p += m
        self.tail = full[-(self.nmax + 1):]
        return diff, cnt

    def means(self, x: np.ndarray) -> np.ndarray:
        """The trailing means of the new samples (:func:`analytic_model.signals.trailing_mean`)."""
        diff, cnt = self.extend(x)
        return diff / cnt


class Page:
    """The two-sided CUSUM (:func:`analytic_model.evaluation.cusum`) carried across frames:
    :meth:`extend` takes the new normalised samples and drifts and returns the statistic (the
    larger side) at each. With ``width``, that many side by side (samples ``(m, width)``).
    Its state, ``s`` and ``m``, is updated in place (a holder may make them views of its own
    arrays: :meth:`analytic_model.onboard.diagnosis._Group.set_watch`)."""

    __slots__ = ("s", "m", "w")

    def __init__(self, width: int | None = None):
        self.w = 1 if width is None else int(width)
        # the running sums and minima of both sides, side by side: (1, 2 width)
        self.s = np.zeros((1, 2 * self.w))
        self.m = np.full((1, 2 * self.w), math.inf)

    def extend(self, z: np.ndarray, d: np.ndarray) -> np.ndarray:
        flat = z.ndim == 1
        if not len(z):
            return np.zeros(z.shape)
        if _kernels() is not None and z.shape == d.shape and \
                (1 if flat else z.shape[1]) == self.w:
            # compiled (analytic_model.onboard.kernel_frames.page_extend): the same floats
            z2 = np.ascontiguousarray(z[:, None] if flat else z, dtype=float)
            d2 = np.ascontiguousarray(d[:, None] if flat else d, dtype=float)
            out = np.empty(z2.shape)
            _KF.page_extend(self.s[0], self.m[0], z2, d2, out)
            return out[:, 0] if flat else out
        if flat:
            z, d = z[:, None], d[:, None]
        inc = np.concatenate((z - d, -z - d), axis=1)
        s = np.add.accumulate(np.concatenate((self.s, inc)), axis=0)[1:]
        m = np.minimum.accumulate(np.concatenate((self.m, s)), axis=0)[1:]
        self.s[...], self.m[...] = s[-1:], m[-1:]     # in place: they may be views
        g = s - np.minimum(m, 0.0)
        out = np.maximum(g[:, :self.w], g[:, self.w:])
        return out[:, 0] if flat else out
