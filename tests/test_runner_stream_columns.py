"""A run that steps the onboard FDI in its loop (closed-loop FDIR, ``--onboard-stream``) hands
the one pass after the loop its open-loop model's rows
(:meth:`analytic_model.onboard.OnboardFDI.open_loop`, ``batch.fdi_columns(open_loop=...)``)
instead of running the recurrence again: the runs' columns must stay the ones the one pass
computes by itself, to the bit.

Each case is an FDIR run (a response in it: the commands the model is fed are FDIR's), 12 s,
fault at 5 s, on each sensor preset and with a dropout (the model's held values): the
``yhat_ol.*`` rows of the tick form equal the recurrence's, and every residual column and the
GENISA statistics the runner wrote equal those of ``batch.fdi_columns`` over the run's
``y``/``u`` without the rows. The tick form's GENISA columns (``uhat.*``, ``r_u.*``) are not
the one pass's to the bit (tests/test_batch.py: within GENISA's tolerance), so they are not
taken from it; this test fails if the rows taken ever differ.
"""

from __future__ import annotations

import numpy as np
import pytest

from analytic_model import batch, calibration
from mujoco_rover import runner, scenario
from mujoco_rover.faults import parse_fault_spec
from mujoco_rover.onboard_inputs import target_filter

CASES = [("none", "sensor.x=1@5"), ("default", "sensor.x:dropout@5,until=8"),
         ("field", "sensor.psi:stuck@5")]


def _run(noise: str, spec: str, **kw) -> runner.RunResult:
    s = scenario.bundled("paper-nominal").replace(duration_s=12.0, noise=noise, seed=11,
                                                  faults=(parse_fault_spec(spec),), fdir=True)
    return runner.run(s, **kw)


def _one_pass(r: runner.RunResult, **kw):
    dt = r.scenario.control_period_s
    return batch.fdi_columns(calibration.default_params(), dt, r.y, r.u,
                             u_limits=tuple(r.ctrl_range), accel=r.y_aux[:, :2],
                             target_filter=target_filter(r.scenario.noise, dt),
                             wheel_speed=r.y_aux[:, 2:], current=r.y_current, **kw)


@pytest.mark.parametrize("noise, spec", CASES)
def test_fdir_run_columns_equal_the_one_pass(noise, spec):
    r = _run(noise, spec, onboard_stream=True)
    assert r.fdir.responses, "the case must make FDIR act (its commands feed the model)"
    cols, stats = _one_pass(r)
    ol = r.onboard_stream.fdi.open_loop()
    assert ol.shape == (len(r.t), 6)
    names = ("u", "v", "r", "x", "y", "psi")
    for i, n in enumerate(names):      # the rows taken: the recurrence's, bit for bit
        np.testing.assert_array_equal(ol[:, i], cols[f"yhat_ol.{n}"], err_msg=n)
    assert r.genisa == stats
    for k, v in cols.items():          # what the run wrote: the one pass's own columns
        np.testing.assert_array_equal(r.extra[k], v, err_msg=k)
    # and the one pass given the rows is the one pass without them
    again, stats2 = _one_pass(r, open_loop=ol)
    assert stats2 == stats and again.keys() == cols.keys()
    for k, v in cols.items():
        np.testing.assert_array_equal(again[k], v, err_msg=k)


def test_fdir_run_without_the_stream_kept_writes_the_same_columns():
    """The FDIR run that does not keep its stream (``mujoco-rover run --fdir``) writes what the
    run that keeps it writes."""
    a = _run("default", "sensor.y=-1@5")
    b = _run("default", "sensor.y=-1@5", onboard_stream=True)
    assert a.fdir.responses
    assert a.extra.keys() == b.extra.keys()
    for k in a.extra:
        np.testing.assert_array_equal(a.extra[k], b.extra[k], err_msg=k)


def test_open_loop_rows_of_another_length_are_refused():
    p = calibration.default_params()
    Y, U = np.zeros((5, 6)), np.zeros((5, 2))
    with pytest.raises(ValueError, match="open_loop must be"):
        batch.fdi_columns(p, 0.01, Y, U, open_loop=np.zeros((4, 6)))
