"""Missing measurements on the onboard side: a sensor that reports NaN (a dropout).

The onboard FDI (:class:`analytic_model.onboard.OnboardFDI`, :func:`analytic_model.batch.fdi_columns`)
sees only ``y`` and ``u``. Where a channel of ``y`` is NaN it

- holds that channel's last valid measurement for the model's use (GENISA's start velocities and
  targets, the generators' poses), so the chain keeps running (:func:`hold_last_valid`);
- reports the residuals that would compare against the missing channel as NaN, not as a number
  made up from a held value: ``r_y.<c>`` and ``r_y_ol.<c>`` of that channel on every tick it is
  missing, and ``r_u.*`` (and ``uhat.*``) on every step whose start or end misses one of the
  velocities ``u, v, r`` that GENISA inverts (:func:`input_steps_missing`).

The detector (:mod:`analytic_model.evaluation`) counts NaN as 0, so a stopped channel cannot
fire, and the others go on as before. :func:`stopped_sensors` says which channels stopped and
when (``diagnosis.json``'s ``sensors_stopped``).

The first measurement must be complete: both generators start from it.
"""

from __future__ import annotations

import numpy as np

from .residuals import OUTPUT_NAMES

__all__ = ["hold_last_valid", "input_steps_missing", "stopped_sensors"]


def hold_last_valid(Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``Y`` (N, 6) with each NaN replaced by its channel's last valid value, and the (N, 6)
    mask of valid entries.

    Raises
    ------
    ValueError
        If the first row has a NaN (nothing to hold) or ``Y`` holds an infinity.
    """
    Y = np.asarray(Y, dtype=float)
    valid = ~np.isnan(Y)
    if np.isinf(Y).any():
        raise ValueError("measurements must be finite or NaN (missing), not infinite")
    if len(Y) and not valid[0].all():
        raise ValueError("the first measurement must be finite in every channel: the onboard "
                         "models start from it")
    if valid.all():
        return Y, valid
    # Index of the last valid row at or before each row, per channel.
    idx = np.where(valid, np.arange(len(Y))[:, None], 0)
    np.maximum.accumulate(idx, axis=0, out=idx)
    return np.take_along_axis(Y, idx, axis=0), valid


def input_steps_missing(valid: np.ndarray) -> np.ndarray:
    """(N,) bool: step ``k`` (from ``y_k`` to ``y_k+1``, the row of ``u_hat_k``) misses a
    measured velocity ``u, v`` or ``r`` at either end; the last row (no step) is False."""
    vel = np.asarray(valid)[:, :3].all(axis=1)
    out = np.zeros(len(vel), dtype=bool)
    out[:-1] = ~(vel[:-1] & vel[1:])
    return out


def stopped_sensors(Y: np.ndarray, t: np.ndarray) -> list[dict]:
    """The channels of ``Y`` (N, 6) that reported NaN: one entry per channel, in the order
    ``u v r x y psi``: ``channel``, ``since_s`` (first missing tick, s), ``resumed_s`` (the tick
    the last missing stretch ended, s; None if missing to the end), ``missing_ticks``."""
    Y = np.asarray(Y, dtype=float)
    t = np.asarray(t, dtype=float)
    out = []
    for i, name in enumerate(OUTPUT_NAMES):
        miss = np.isnan(Y[:, i])
        if not miss.any():
            continue
        k0 = int(np.argmax(miss))
        resumed = None
        if not miss[-1]:
            last = len(miss) - 1 - int(np.argmax(miss[::-1]))   # last missing tick
            resumed = round(float(t[last + 1]), 9)
        out.append({"channel": name, "since_s": round(float(t[k0]), 9), "resumed_s": resumed,
                    "missing_ticks": int(miss.sum())})
    return out
