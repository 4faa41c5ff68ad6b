"""Online adaptation of the onboard model to its operating conditions (issue 30, "adapts to
conditions"): an opt-in stage between the residual generator and the detector
(``[adapt] enabled = true``, ``mujoco-rover run --adapt``; docs/conditions.md, "Adapting to the
conditions").

The onboard model (:mod:`analytic_model.params`) is fitted to one rover on flat ground of one
friction. Conditions change a few slowly varying quantities; this module estimates them online,
from what the rover knows (the measurements ``y_k``, the accelerometer, the commanded voltages
``u_k`` and the residuals the onboard FDI formed from them) and the model's nominal parameters,
never from the truth, and returns the residuals the *adapted* model leaves. Pure Python floats;
it never imports mujoco.

Three causal, tick-recursive estimators, run in this order by :class:`Adaptation` (one
:meth:`Adaptation.step` per tick):

1. **Grade** (:class:`GradeEstimator`). The accelerometer's specific force differs from the
   differenced surge speed by gravity's component along the heading, ``g sin(pitch)`` (uphill
   positive), plus the sensor's bias::

       f_x,k + v r_mid - (u_k - u_k-1) / dt = b + G_e cos(psi) + G_n sin(psi) + noise

   with ``(G_e, G_n)`` the ground's gradient times ``g`` in the world frame (a uniform slope:
   constant, its along-heading part turns with the heading). Recursive least squares with
   forgetting estimates ``[b, G_e, G_n]``; ``est.grade_mps2`` is the along-heading part, and it
   is the grade regressor of stage 2. With the adaptation the target filter
   (:mod:`analytic_model.targets`) carries the same two gradient states itself
   (``TargetFilter.grade_sigma0``), so GENISA's surge target is the kinematic acceleration on a
   slope too: with a bias state alone the filter's speed runs away on a slope and GENISA pins
   at its voltage bound (docs/conditions.md).
2. **Drive disturbances** (:class:`DisturbanceEstimator`). What the nominal inverse model
   cannot explain shows in the input residuals ``r_u = u_hat - u`` (voltages). Their common
   part ``(r_L + r_R) / 2`` is regressed on the grade estimate (the voltage the grade needs),
   the surge acceleration (a payload scales the voltage per acceleration) and the sign of the
   speed (rolling resistance); their differential part ``(r_R - r_L) / 2`` on the yaw
   acceleration (yaw inertia), ``tanh(r / eps)`` (Coulomb turning resistance, which scales
   with the ground friction and the load) and ``r`` (the skid's viscous part). Each part is a
   three-parameter RLS with forgetting, every parameter kept within physical bounds
   (:class:`AdaptSettings`); the grade's coefficient is the motors' data-sheet value, held.
   All regressors and the residuals are 1 s trailing means, the detector's own smoothing
   (per-tick accelerations carry the velocity noise amplified by ``sqrt(2) / dt``, which would
   bias the regression towards zero). They learn after the detector's warm-up, on rows GENISA
   converged on outside its saturation set, and not from a 1 s mean predicted worse than
   :data:`GATE` innovation spreads; the adapted residual is divided by the innovation's spread over the
   noise's, ``sqrt(q + n phi' P phi)`` (``n`` ticks to the 1 s mean, ``q`` the noise level's
   excess over what the detector's design covers, 1 on such ground: :class:`NoiseLevel`,
   :class:`DisturbanceEstimator`).
3. **The adapted parallel model** (:class:`AdaptedParallel`): the paper's open-loop parallel
   model driven by the commanded voltages plus the disturbances' voltage equivalent, evaluated
   on the *model's own* velocities (so a sensor fault is not fed back into its own
   prediction), with the parameters estimated up to the previous tick, each drawn towards
   its prior by the share of its prior variance the data have not yet removed
   (:meth:`RLS.shrunk`). It replaces the velocity predictions, so ``r_y.u, r_y.v, r_y.r``.

The detector then reads ``r_u`` less the predicted disturbance voltages (innovation form:
row ``k`` is corrected with the parameters estimated from rows before it) and ``r_y.u, r_y.v,
r_y.r`` from the adapted parallel model. The pose residuals are unchanged (they follow the
velocity sensors, not the model); so are the motor currents' (their model needs no
adaptation: a motor's current follows its voltage and its encoder, whatever the load).

Trade-off: a fault the regressors can express and that grows more slowly than the memory
(:attr:`AdaptSettings.memory_s`) is learned as a condition. A step on one side's input is half
common, half differential; the innovation gate keeps a step out of the estimates until the
innovations' spread has grown to it, which takes ``memory_s ln((shift / GATE spreads)^2)``
(:data:`VAR_CLIP`): 55 s for a design-size input step, beyond the isolation's and the sizing's
windows. What the adaptation does take of a step within them is the division by its
prediction spread where the estimates are still uncertain.

:func:`adapt_columns` runs :class:`Adaptation` over a whole log in one pass (the same object
and arithmetic, so it equals the tick form to the bit; tests/test_adapt.py, with its causality:
a log cut at any tick gives the same rows up to it).
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .dynamics import body_acceleration
from .evaluation import HELD_TAIL_S, TIGHT_TURN_RATE
from .params import RoverParams
from .stiction import HOLD_S

__all__ = ["AdaptSettings", "RLS", "TrailingMean", "GradeEstimator", "DisturbanceEstimator",
           "AdaptedParallel", "NoiseLevel", "Adaptation", "adapt_columns", "summary", "grade_filter",
           "ESTIMATE_COLUMNS", "JUDGED_CONTEXTS", "G", "GATE"]

G = 9.80665     #: standard gravity, m/s^2
#: The innovation gate of the drive-disturbance RLS, in innovation spreads: 4 (a Gaussian
#: innovation passes it but for 6e-5 of the samples; a design-size input fault, 1 V against a
#: spread of 0.05 to 0.2 V, is 5 to 20 spreads and is not learned).
GATE = 4.0
#: The innovations' spread follows each innovation clipped at this many spreads: sqrt(2), so
#: it grows by at most one e-fold per memory (:class:`DisturbanceEstimator`).
VAR_CLIP = math.sqrt(2.0)

#: The manoeuvre contexts the detector judges (analytic_model.evaluation.CONTEXTS less the held
#: sharp turns, evaluation.HELD_CONTEXTS): a noise floor (AdaptSettings.noise_floor) is a
#: residual's largest design spread over these, so a level the design already covers in some
#: judged context is never scaled.
JUDGED_CONTEXTS: tuple[str, ...] = ("still", "stopping", "straight", "turning")

#: The estimate columns :class:`Adaptation` adds (``timeseries.csv``; docs/output.md).
ESTIMATE_COLUMNS: tuple[str, ...] = (
    "est.grade_mps2", "est.accel_bias_mps2", "est.mass_ratio", "est.rolling_n",
    "est.yaw_inertia_ratio", "est.turn_nm", "est.yaw_damping_nms", "est.supply_v",
    "est.dv_left", "est.dv_right", "est.noise_r_u", "est.noise_r_y_u", "est.noise_r_y_v",
    "est.noise_r_y_r")


@dataclass(frozen=True)
class AdaptSettings:
    """The adaptation's settings, each derived where it is set.

    Attributes
    ----------
    memory_s : float
        Memory of the drive-disturbance RLS, ``dt / (1 - lambda)``, and of its innovations'
        spread: 30 s. Long against the detector's decision (isolation and sizing read at most
        8 s after the alarm; a step beyond the gate is kept out for longer,
        :class:`DisturbanceEstimator`), short against a mission (a payload is learned while
        the estimates are still uncertain, in the first turns).
    grade_memory_s : float
        Memory of the grade RLS: 10 s. The mean of ``N`` differenced speeds carries the
        velocity noise as ``sqrt(2) sigma_u / (N dt)`` (the differences telescope): with the
        ``field`` 0.05 m/s, 0.007 m/s^2 over 10 s, a hundredth of a 4 degree grade; and 10 s
        holds a turn or two of the routes, which separates the bias from the gradient.
    smooth_s : float
        Trailing mean of the regressors and residuals: 1 s, the detector's own smoothing of
        ``r_u`` and the velocity residuals (docs/detection.md, step 1).
    mass_ratio : (float, float)
        Bounds of the vehicle's mass over the nominal: 0.8 to 2.0 (the issue's payload range is
        0 to +50 % of the chassis, 45 % of the whole rover; 2.0 leaves room, 0.8 a lighter one).
    yaw_inertia_ratio : (float, float)
        Bounds of the yaw inertia over the nominal: 0.8 to 3.0 (a payload 0.3 m from the centre
        of mass adds ``m d^2``: 8 kg there is 0.72 kg m^2 on the nominal 0.56).
    friction_scale : (float, float)
        Bounds of the ground's turning resistance over the nominal (Coulomb: it scales with
        ``mu`` times the load): ``mu`` from 0.1 (ice) to 1.0 (dry rubber on concrete) against
        the nominal 0.6, times the mass ratio's bounds: 0.13 to 3.3.
    rolling_coefficient : float
        Bound of the extra rolling resistance over the weight: 0.1 (soft ground; hard ground is
        under 0.02), on the heaviest rover the mass bound allows (``0.1 * 2.0 * m g``).
    grade_max : float
        Bound of the gradient estimate, m/s^2: ``g sin 25 deg`` (the conditions' steepest slope).
    bias_sigma : float
        The accelerometer bias's prior sigma, m/s^2: the BMI088's zero-g offset, 20 mg (as the
        target filter's prior, ``mujoco_rover.runner.filter_for``); bounded at 3 sigma.
    residual_sigma : float
        The noise of a 1 s mean input residual, V, which scales the RLS's prior: 0.05 V, about
        the fault-free straight-stretch spread of ``r_u`` the detector design measures
        (docs/detection.md: 0.058 V with ``default`` sensors). The RLS reads one 1 s mean per
        tick, so consecutive samples share all but one of their ``n = smooth_s / dt`` ticks:
        each carries ``1 / n`` of an independent sample's information, and the prior is
        scaled as if the noise variance were ``n residual_sigma^2``.
    accel_sigma : float
        The noise of one grade sample, m/s^2 (scales the grade RLS's prior): the differenced
        ``default`` velocity noise, ``sqrt(2) 0.02 / 0.01`` = 2.8.
    speed_eps : float
        The speed below which the rolling-resistance regressor ``tanh(u / eps)`` fades, m/s:
        0.05, the detector's "still" speed.
    noise_floor : (float, float, float, float)
        The noise levels of the 1 s mean ``r_u`` (a side, V), ``r_y.u`` (m/s), ``r_y.v`` (m/s)
        and ``r_y.r`` (rad/s) the detector's design already covers: each its largest fault-free
        spread over the contexts the detector judges (``mujoco_rover.onboard_inputs.
        adapt_settings``; still, stopping, straight and turning: the sharp turns are held).
        Where a residual's own running level (:class:`NoiseLevel`) exceeds its floor, as on
        rough ground, the residual is divided by the square root of the excess, a variance
        ratio (:class:`DisturbanceEstimator`, :class:`Adaptation`); 0 (the default): not
        followed. ``r_u``'s levels are its two parts', ``(r_L +- r_R) / 2``, each against a
        side's floor: where the sides' noise is independent a part's spread is a side's over
        ``sqrt(2)``, so the scaling starts late and stays short of a side's by at most that
        (conservative: it never scales what the design covers).
    noise_window_s : float
        The window of :class:`NoiseLevel`'s running median: 10 s. A step fault moves a 1 s
        mean's 1 s change for ``2 n - 1`` ticks, 2 s, a fifth of the window: the median of a
        half-normal sample with a fifth of it displaced moves from its 0.50 to at most its
        0.625 quantile, 0.674 to 0.887 spreads (+32 %), for as long as the moved changes are
        in the window (up to 12 s after the onset), and only where the level is above its
        floor; and 10 s holds 5 to 10 m of the routes at their 0.5 to 1 m/s, several
        wavelengths of the rough ground the conditions build (2 m), so the level follows the
        ground, not one bump. The levels take changes from :attr:`learn_after_s` on (the
        start from rest is no condition) and scale nothing until half the window is filled,
        5 s later.
    output_spread : (float, float)
        The fault-free spread of the 1 s mean ``r_y.u`` (m/s) and ``r_y.r`` (rad/s) the
        detector is designed for (its normalisation's ``straight`` context:
        ``mujoco_rover.onboard_inputs.adapt_settings``), against which the adapted model's own
        uncertainty is weighed (:class:`Adaptation`); 0 (the default): the output residuals
        are not weighed.
    learn_after_s : float
        The drive-disturbance RLS learns from this time on, s: the detector's warm-up
        (:data:`analytic_model.evaluation.WARMUP_S`, 5 s; tested equal). The start from rest
        (the wheels slip, GENISA pins at its bounds) is no operating condition: learned, it
        drove the yaw-inertia estimate to its bound in the first 3 s of a nominal run
        (measured). Rows GENISA did not converge on or took to its saturation set are not
        learned from either: the model cannot explain them whatever its parameters.
    """

    memory_s: float = 30.0
    grade_memory_s: float = 10.0
    smooth_s: float = 1.0
    mass_ratio: tuple[float, float] = (0.8, 2.0)
    yaw_inertia_ratio: tuple[float, float] = (0.8, 3.0)
    friction_scale: tuple[float, float] = (0.13, 3.3)
    rolling_coefficient: float = 0.1
    grade_max: float = G * math.sin(math.radians(25.0))
    bias_sigma: float = 0.020 * G
    residual_sigma: float = 0.05
    accel_sigma: float = 2.8
    speed_eps: float = 0.05
    learn_after_s: float = 5.0
    output_spread: tuple[float, float] = (0.0, 0.0)
    noise_floor: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    noise_window_s: float = 10.0

    def __post_init__(self) -> None:
        for name in ("memory_s", "grade_memory_s", "smooth_s", "rolling_coefficient", "grade_max",
                     "bias_sigma", "residual_sigma", "accel_sigma", "speed_eps", "noise_window_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"AdaptSettings.{name} must be a finite number > 0, got {v!r}")
        su, sr = self.output_spread
        if not all(isinstance(v, (int, float)) and math.isfinite(v) and v >= 0 for v in (su, sr)):
            raise ValueError(f"AdaptSettings.output_spread must be two finite numbers >= 0, got "
                             f"{self.output_spread!r}")
        nf = self.noise_floor
        if not (len(nf) == 4 and all(isinstance(v, (int, float)) and math.isfinite(v) and v >= 0
                                     for v in nf)):
            raise ValueError(f"AdaptSettings.noise_floor must be four finite numbers >= 0, got "
                             f"{nf!r}")
        for name in ("mass_ratio", "yaw_inertia_ratio", "friction_scale"):
            lo, hi = getattr(self, name)
            if not (0 < lo <= 1.0 <= hi and math.isfinite(hi)):
                raise ValueError(f"AdaptSettings.{name} must be (low, high) with "
                                 f"0 < low <= 1 <= high, got {(lo, hi)!r}")


class RLS:
    """Recursive least squares with exponential forgetting and box bounds, on Python floats,
    three parameters (every estimator here has three; the update is written out).

    ``theta += K e``, ``K = P phi / (lambda r + phi' P phi)`` (``r`` the sample's noise over the
    one ``P`` is scaled by, 1 by default), ``P = (P - K phi' P) / lambda`` kept symmetric;
    then ``theta`` is clipped to its bounds (a projection), and each diagonal element of ``P``
    is held at or below its prior (forgetting without excitation would otherwise inflate ``P``
    without bound: "covariance wind-up"), the row and column scaled to keep ``P`` positive
    semidefinite.
    """

    def __init__(self, prior_var: Sequence[float], lo: Sequence[float], hi: Sequence[float],
                 forgetting: float, prior_mean: Sequence[float] | None = None):
        n = len(prior_var)
        if n != 3:
            raise ValueError(f"RLS: three parameters (the update is written out), got {n}")
        self.n, self.lam = n, float(forgetting)
        self.theta = [0.0] * n if prior_mean is None else [float(v) for v in prior_mean]
        self.prior = list(self.theta)
        self.P = [[float(prior_var[i]) if i == j else 0.0 for j in range(n)] for i in range(n)]
        self.P0 = [float(v) for v in prior_var]
        self.lo, self.hi = [float(v) for v in lo], [float(v) for v in hi]

    def predict(self, phi: Sequence[float]) -> float:
        t = self.theta
        return t[0] * phi[0] + t[1] * phi[1] + t[2] * phi[2]

    def shrunk(self) -> list[float]:
        """The estimates drawn towards the prior by what the data have not yet told: each
        ``prior + (theta - prior) (1 - P_jj / P0_jj)`` (the share of its prior variance the
        data have removed; 0 before any data, 1 once it is known)."""
        P, P0, th, m = self.P, self.P0, self.theta, self.prior
        return [m[j] + (th[j] - m[j]) * (1.0 - min(1.0, P[j][j] / P0[j]) if P0[j] > 0 else 0.0)
                for j in range(3)]

    def spread(self, phi: Sequence[float]) -> float:
        """``phi' P phi``: the prediction's variance in units of the measurement noise's."""
        (a, b, c), (d, e, f), (g, h, i) = self.P
        x, y, z = phi
        return x * (a * x + b * y + c * z) + y * (d * x + e * y + f * z) + z * (g * x + h * y + i * z)

    def update(self, phi: Sequence[float], y: float, noise: float = 1.0) -> None:
        """Take the sample ``y`` at ``phi``, its noise variance ``noise`` times the one ``P``
        is scaled by (weighted least squares: ``K = P phi / (lambda noise + phi' P phi)``)."""
        P, lam = self.P, self.lam
        x0, x1, x2 = phi
        (a, b, c), (d, e, f), (g, h, i) = P
        q0 = a * x0 + b * x1 + c * x2
        q1 = d * x0 + e * x1 + f * x2
        q2 = g * x0 + h * x1 + i * x2
        den = lam * noise + (x0 * q0 + x1 * q1 + x2 * q2)
        err = y - self.predict(phi)
        k0, k1, k2 = q0 / den, q1 / den, q2 / den
        th, lo, hi = self.theta, self.lo, self.hi
        for j, kj in ((0, k0), (1, k1), (2, k2)):
            v = th[j] + kj * err
            th[j] = lo[j] if v < lo[j] else (hi[j] if v > hi[j] else v)
        # P - K phi' P is symmetric in exact arithmetic, but its rounding is not, and the
        # forgetting multiplies any antisymmetric part by 1 / lambda each update with nothing
        # to contract it (the update's correction is symmetric): on the grade RLS (lambda
        # 0.999) an asymmetry of 2e-13 grew to 0.03 by 356 s of a run, P lost its positive
        # definiteness and the gain's denominator crossed zero (benchmarks/studies/
        # grade_rls_long_run.py). So P is kept symmetric by construction: each off-diagonal
        # pair is their mean.
        inv = 1.0 / lam
        p01 = 0.5 * ((b - k0 * q1) + (d - k1 * q0)) * inv
        p02 = 0.5 * ((c - k0 * q2) + (g - k2 * q0)) * inv
        p12 = 0.5 * ((f - k1 * q2) + (h - k2 * q1)) * inv
        P[0] = [(a - k0 * q0) * inv, p01, p02]
        P[1] = [p01, (e - k1 * q1) * inv, p12]
        P[2] = [p02, p12, (i - k2 * q2) * inv]
        P0 = self.P0
        for j in range(3):
            pj = P[j][j]
            if pj > P0[j]:
                sc = math.sqrt(P0[j] / pj)
                for m in range(3):
                    P[j][m] *= sc
                    P[m][j] *= sc


class TrailingMean:
    """Causal mean of the last ``n`` samples (fewer at the start), a running sum re-formed from
    its window every ``n`` samples so that its rounding does not accumulate."""

    def __init__(self, n: int):
        self.n = int(n)
        self.buf: deque = deque()
        self.sum = 0.0
        self._count = 0

    def step(self, x: float) -> float:
        buf = self.buf
        buf.append(x)
        self.sum += x
        if len(buf) > self.n:
            self.sum -= buf.popleft()
        self._count += 1
        if self._count % self.n == 0 or not math.isfinite(self.sum):
            self.sum = math.fsum(buf)       # (a NaN leaves the sum once it leaves the window)
        return self.sum / len(buf)


class NoiseLevel:
    """A residual's running noise level, robust to a fault's step (the detector's noise level
    follows the ground: a constant false-alarm rate, CFAR, scaling).

    :meth:`step` takes the residual's 1 s trailing mean at each tick; every ``stride`` ticks
    it keeps the mean's change over its own length, ``|m_k - m_k-n|``, in a window of the
    last ``window`` such changes, and the level is their median over ``0.6745 sqrt(2)``: for
    Gaussian noise whose 1 s means are independent a window apart, the change is Gaussian
    with spread ``sqrt(2)`` times the mean's, and the median of its magnitude 0.6745 of that.
    A residual correlated over longer than a window (the model's slow mismatch) changes less,
    so the level reads low there, never high. A step fault moves the change for ``2 n - 1``
    ticks only (the mean ramps over ``n`` ticks, then its lagged copy does), so the median
    moves by a bounded share (:attr:`AdaptSettings.noise_window_s`); a ramp moves every change
    by its slope times the lag and is followed. The level is NaN (and :meth:`excess` 1) until
    the window holds ``min_count`` changes (default half of it: a median of fewer is no level
    to scale a detector by); a NaN mean gives no change."""

    _SCALE = 0.6744897501960817 * math.sqrt(2.0)   # the half-normal median, times sqrt(2)
    #: how often a change is kept, s: ten a second, so a step's 2 s of moved changes are 20
    #: samples of the 10 s window's 100
    STRIDE_S = 0.1

    @classmethod
    def for_settings(cls, dt: float, s: "AdaptSettings") -> "NoiseLevel":
        """The level the adaptation runs at control period ``dt``: changes over the 1 s
        smoothing (:attr:`AdaptSettings.smooth_s`), kept every :data:`STRIDE_S` over
        :attr:`AdaptSettings.noise_window_s`."""
        stride = max(1, int(round(cls.STRIDE_S / dt)))
        return cls(max(1, int(round(s.smooth_s / dt))),
                   max(1, int(round(s.noise_window_s / (stride * dt)))), stride)

    def __init__(self, n: int, window: int, stride: int, min_count: int | None = None):
        if n < 1 or window < 1 or stride < 1:
            raise ValueError(f"NoiseLevel: n, window and stride must be >= 1, got "
                             f"{(n, window, stride)!r}")
        self.n, self.window, self.stride = int(n), int(window), int(stride)
        self.min_count = max(1, self.window // 2) if min_count is None else int(min_count)
        if not 1 <= self.min_count <= self.window:
            raise ValueError(f"NoiseLevel: min_count must be within 1 and the window "
                             f"({self.window}), got {min_count!r}")
        # the means a change reads, every ``stride`` ticks where ``n`` is a multiple of it
        # (the same changes, a tenth of the appends), else every tick
        self._every = self.stride if self.n % self.stride == 0 else 1
        self._lag: deque = deque(maxlen=self.n // self._every + 1)
        self._fifo: deque = deque()
        self._sorted: list[float] = []
        self._k = 0
        self.level = math.nan

    def step(self, m: float) -> float:
        self._k += 1
        k = self._k
        if k % self._every:
            return self.level
        lag = self._lag
        lag.append(m)
        if k % self.stride == 0 and len(lag) == lag.maxlen:
            d = abs(lag[-1] - lag[0])
            if d == d:
                srt, fifo = self._sorted, self._fifo
                bisect.insort(srt, d)
                fifo.append(d)
                if len(fifo) > self.window:
                    del srt[bisect.bisect_left(srt, fifo.popleft())]
                h = len(srt)
                if h >= self.min_count:
                    med = srt[h // 2] if h % 2 else 0.5 * (srt[h // 2 - 1] + srt[h // 2])
                    self.level = med / self._SCALE
        return self.level

    def gap(self) -> None:
        """A tick the level does not take: the next change is read only once the lag spans
        ticks taken again (a change across the gap would be no change over the lag)."""
        self._lag.clear()

    def excess(self, floor: float) -> float:
        """The level's variance over ``floor``'s, at least 1 (1 with no level or no floor)."""
        lv = self.level
        if not (floor > 0.0) or lv != lv or lv <= floor:
            return 1.0
        return (lv / floor) ** 2


class GradeEstimator:
    """Gravity along the heading, from the accelerometer against the differenced surge speed
    (module docstring, 1). :meth:`step` takes tick ``k``'s measurement and accelerometer sample
    (the mean over step ``k - 1``) and returns ``(grade, bias)`` estimated from the ticks
    before (the prior: what corrects this tick's accelerometer sample)."""

    def __init__(self, dt: float, s: AdaptSettings):
        lam = 1.0 - dt / s.grade_memory_s
        var = (s.bias_sigma ** 2 / s.accel_sigma ** 2, s.grade_max ** 2 / s.accel_sigma ** 2,
               s.grade_max ** 2 / s.accel_sigma ** 2)
        b3 = 3.0 * s.bias_sigma
        self.rls = RLS(var, (-b3, -s.grade_max, -s.grade_max), (b3, s.grade_max, s.grade_max),
                       lam)
        self.dt = dt
        self.prev: tuple[float, float, float, float] | None = None   # u, v, r, psi at k - 1

    def step(self, y: Sequence[float], fx: float) -> tuple[float, float]:
        u, v, r, psi = float(y[0]), float(y[1]), float(y[2]), float(y[5])
        prev = self.prev
        self.prev = (u, v, r, psi)
        if prev is None:
            return 0.0, 0.0
        u0, v0, r0, p0 = prev
        th = self.rls.theta
        c, s_ = math.cos(p0), math.sin(p0)
        grade, bias = th[1] * c + th[2] * s_, th[0]
        if math.isfinite(fx) and all(map(math.isfinite, (u, v, r, u0, v0, r0, p0))):
            sample = fx + v0 * (0.5 * (r0 + r)) - (u - u0) / self.dt
            self.rls.update((1.0, c, s_), sample)
        return grade, bias


class DisturbanceEstimator:
    """The drive disturbances in the input residuals (module docstring, 2): two bounded RLS, the
    common and the differential part, on 1 s trailing means."""

    def __init__(self, p: RoverParams, dt: float, s: AdaptSettings):
        k = p.coefficients
        self.k, self.s, self.dt = k, s, dt
        lam = 1.0 - dt / s.memory_s
        n = max(1, int(round(s.smooth_s / dt)))
        self.n = n
        self.means = [TrailingMean(n) for _ in range(7)]
        # the share of the 1 s mean's rows that may not be learned from (GENISA not converged
        # or saturated), and that were yaw-stuck: a mean is learned from only when none of
        # its rows is (the common part) and, for the differential part, none was stuck
        self._bad, self._stuck_share = TrailingMean(n), TrailingMean(n)
        vs, vy = k.volt_surge, k.volt_yaw
        side_volt, hb = k.side_volt, k.half_track
        m_lo, m_hi = s.mass_ratio
        i_lo, i_hi = s.yaw_inertia_ratio
        f_lo, f_hi = s.friction_scale
        # Common part, in V: [grade (V per m/s^2), acceleration (V per m/s^2), rolling (V)].
        # Uphill, the flat model needs less than was applied: r_c = -rho m g sin / (2 F_v),
        # F_v the model's force per volt and side; a payload rho: r_c = -(rho - 1) a / (2 vs);
        # an extra rolling force R: r_c = -R / (2 F_v).
        m = p.mass_kg
        roll = s.rolling_coefficient * m_hi * m * G
        # The grade's coefficient is not estimated: at a steady speed the motors pass the
        # grade's force m g sin to the ground through their stall force per volt k_v (data sheet:
        # n N Kt / (R r_w)), not the model's transient gamma k_v, so the flat model's inverse
        # misses m a_g / (2 k_v) a side (0.19 V on 8 degrees; docs/conditions.md measured
        # 0.238 V, the rest the back-EMF of the longer path along the slope). Estimated, it
        # traded off against the rolling term (both nearly constant on a straight): the pair
        # ran to the bounds on a 3 degree slope (measured).
        c_grade = -m / (2.0 * p.k_v)
        self.c_lo = (c_grade, -(m_hi - 1.0) / (2.0 * vs), -roll / (2.0 * side_volt))
        self.c_hi = (c_grade, (1.0 - m_lo) / (2.0 * vs), roll / (2.0 * side_volt))
        # Differential part, in V: [yaw acceleration (V per rad/s^2), tanh(r / eps_r) (V),
        # r (V per rad/s)]: r_d = -(iota - 1) rdot / (2 vy), -dM / (2 F_v hb), -dD r / (2 F_v hb).
        m_r = p.yaw_friction_nm
        d_r = p.yaw_damping_nms_per_rad
        self.d_lo = (-(i_hi - 1.0) / (2.0 * vy), -(f_hi - 1.0) * m_r / (2.0 * side_volt * hb),
                     -(f_hi - 1.0) * d_r / (2.0 * side_volt * hb))
        self.d_hi = ((1.0 - i_lo) / (2.0 * vy), (1.0 - f_lo) * m_r / (2.0 * side_volt * hb),
                     (1.0 - f_lo) * d_r / (2.0 * side_volt * hb))
        sig2 = n * s.residual_sigma ** 2      # correlated samples (AdaptSettings.residual_sigma)
        # Every parameter starts at the nominal model (0): residuals of exactly 0 (the model as
        # the plant) then leave the estimates and the residuals exactly as they are.
        self.common = RLS([((h - l) / 2.0) ** 2 / sig2 for l, h in zip(self.c_lo, self.c_hi)],
                          self.c_lo, self.c_hi, lam, prior_mean=(c_grade, 0.0, 0.0))
        self.diff = RLS([((h - l) / 2.0) ** 2 / sig2 for l, h in zip(self.d_lo, self.d_hi)],
                        self.d_lo, self.d_hi, lam)
        self.eps_r = p.friction_smoothing_radps
        self.lam = lam
        # The innovations' variance (common, differential), V^2: it starts at the 1 s mean
        # residual's noise (AdaptSettings.residual_sigma).
        self.var = [s.residual_sigma ** 2, s.residual_sigma ** 2]
        # the prediction's variance (V^2) at the last row taken; none before any row
        self.var_v = (0.0, 0.0)
        # the differential corrections of the last HOLD_S of steps that turned (stiction's
        # hold window, analytic_model.stiction)
        self._d_hist: deque = deque(maxlen=max(1, int(round(HOLD_S / dt))))
        # the running noise levels of the two parts' 1 s mean innovations (NoiseLevel), against
        # the floor the detector's design covers (AdaptSettings.noise_floor); their excesses
        # (variance ratios, at least 1) as of the rows before
        self.levels = (NoiseLevel.for_settings(dt, s), NoiseLevel.for_settings(dt, s))
        self.q = (1.0, 1.0)

    def regressors(self, u: float, r: float, a: float, rdot: float, grade: float):
        """Common and differential regressors at a state (measured means, or the model's)."""
        return ((grade, a, math.tanh(u / self.s.speed_eps)),
                (rdot, math.tanh(r / self.eps_r), r))

    def step(self, y0: Sequence[float], y1: Sequence[float], grade: float,
             r_left: float, r_right: float, learn: bool = True, stuck: bool = False,
             ok: bool = True, judged: bool = True):
        """Take the input residuals of step ``j`` (``y0 = y_j``, ``y1 = y_j+1``; known at
        ``t_j+1``), the grade over it, whether GENISA found its yaw stuck
        (:mod:`analytic_model.stiction`) and whether it converged outside its saturation set
        (``ok``); ``learn``: whether the estimates may learn at all yet. Returns the voltage
        correction of that row from the estimates before it and the weights, then updates."""
        dt = self.dt
        mu, mr, ma, mrd, mg, mc, md = self.means
        ubar = mu.step(float(y1[0]))
        rbar = mr.step(float(y1[2]))
        abar = ma.step((float(y1[0]) - float(y0[0])) / dt)
        rdbar = mrd.step((float(y1[2]) - float(y0[2])) / dt)
        gbar = mg.step(grade)
        phi_c, phi_d = self.regressors(ubar, rbar, abar, rdbar, gbar)
        c, d = self.common.predict(phi_c), self.diff.predict(phi_d)
        # On a step whose yaw is stuck the turning moment is set-valued (whatever holds the
        # rover, up to the Coulomb bound), and the residual there is not the model's at that
        # step: analytic_model.stiction reports the mean differential residual of the last
        # HOLD_S of steps that turned. So the differential correction of a stuck step is the
        # mean of those steps' corrections (what that held residual was made of), and a
        # stuck step teaches the differential estimates nothing.
        if stuck:
            hist = self._d_hist
            d = sum(hist) / len(hist) if hist else 0.0
        else:
            self._d_hist.append(d)
        corr = (c - d, c + d)
        # The innovation's standard deviation over the 1 s mean noise's: where the estimates
        # are still uncertain in the direction the regressors now point (the first turn of a
        # run: nothing has told the turning resistance yet) the prediction error is larger,
        # and the adapted residual is divided by that factor. The RLS's P is the parameters'
        # covariance over its sample noise variance, n residual_sigma^2 (AdaptSettings.
        # residual_sigma: the correlated 1 s means), so the prediction's variance is
        # n residual_sigma^2 phi' P phi and, over the 1 s mean noise residual_sigma^2, the
        # factor is sqrt(1 + n phi' P phi): before any data, the prior's own range (e.g. the
        # turning resistance's, 0.13 to 3.3 of nominal) against 0.05 V.
        n = self.n
        vc, vd = n * self.common.spread(phi_c), n * self.diff.spread(phi_d)
        w = (1.0 / math.sqrt(1.0 + vc), 1.0 / math.sqrt(1.0 + vd))
        # The noise level: where the innovations' own running level exceeds what the
        # detector's design covers (rough ground), the sample noise is that much larger, so
        # the row is divided by sqrt(q + n phi' P phi) for the detector (the innovation's
        # spread over the design noise's) and the RLS weighs it by 1 / q; the gate keeps its
        # own spread (the innovations', which carry the ground already) over the model's part.
        qc, qd = self.q
        wd = (1.0 / math.sqrt(qc + vc), 1.0 / math.sqrt(qd + vd))
        # the prediction's variance, V^2 (common, differential), for the adapted model's
        # output residuals (Adaptation)
        s2 = self.s.residual_sigma ** 2
        if math.isfinite(vc) and math.isfinite(vd):
            self.var_v = (vc * s2, vd * s2)
        if math.isfinite(r_left) and math.isfinite(r_right) and all(
                map(math.isfinite, phi_c + phi_d)):
            yc = mc.step(0.5 * (r_left + r_right))
            yd = md.step(0.5 * (r_right - r_left))
            floor = self.s.noise_floor[0]
            # changes from the warm-up's end on, as the estimates learn (the start from rest
            # is no operating condition: its changes read 43 floors at 1 s on flat ground),
            # and not in or just after a sharp turn, whose mismatch the detector holds
            # (``judged``, Adaptation), which no floor covers
            if floor > 0.0:
                lc, ld = self.levels
                if learn and judged:
                    lc.step(yc - c)
                    if stuck:       # a stuck step's residual is a held value, no fresh sample
                        ld.gap()
                    else:
                        ld.step(yd - d)
                else:
                    lc.gap()
                    ld.gap()
                self.q = (lc.excess(floor), ld.excess(floor))
            clean = self._bad.step(0.0 if ok else 1.0) == 0.0
            moving = self._stuck_share.step(1.0 if stuck else 0.0) == 0.0
            if learn and clean:
                parts = ((self.common, phi_c, yc, 0, w[0], qc),) + (
                    ((self.diff, phi_d, yd, 1, w[1], qd),) if moving else ())
                for rls, phi, yv, j, wj, qj in parts:
                    # Innovation gate (robust RLS): a 1 s mean the estimates predict worse than
                    # GATE innovation spreads (the spread of the innovations learned from, over
                    # the weight w: wider where the estimates are uncertain) is not learned
                    # from, so a fault that steps is not absorbed. The spread follows every
                    # innovation clipped at sqrt(2) spreads (VAR_CLIP), so a lasting shift
                    # beyond it raises the variance by at most lam + 2 (1 - lam) per tick at
                    # w = 1: one e-fold per memory. A design-size input fault's common half,
                    # 0.5 V against 0.05 V (10 spreads), then reaches the gate after
                    # memory_s ln((10 / 4)^2) = 55 s, beyond the isolation's and the sizing's
                    # windows (at most 8 s after the alarm, analytic_model.evaluation); a
                    # lasting change of the conditions is learned after as long (clipped at
                    # GATE spreads instead, the spread e-folds every 2 s and a 1 V step passed
                    # the gate 6.5 s after its onset).
                    e = yv - rls.predict(phi)
                    sd = math.sqrt(self.var[j]) / wj
                    lim, clip = GATE * sd, VAR_CLIP * sd
                    self.var[j] = self.lam * self.var[j] + (1.0 - self.lam) * min(e * e, clip * clip)
                    if abs(e) <= lim:
                        rls.update(phi, yv, qj)
        else:                   # no residual this row (a dropout): no change spans it
            for lv in self.levels:
                lv.gap()
        return corr, wd

class AdaptedParallel:
    """The open-loop parallel model with the estimated disturbances (module docstring, 3).

    The input residual's acceleration terms say how the accelerations scale: with
    ``r_c = c_a a + ...`` GENISA's nominal inverse needs ``V + r_c`` for the measured ``a``, so
    ``a = a_nom(V + c_g g + c_r s) + 2 vs c_a a``, i.e. ``a = a_nom(...) / rho`` with the mass
    ratio ``rho = 1 - 2 vs c_a`` (the same for yaw with the inertia ratio). So the model's surge
    and yaw accelerations at the commanded voltages plus the grade, rolling and turning
    voltages are divided by the two ratios: the model's own acceleration is never fed back,
    which would close a loop of gain up to ``rho - 1`` one tick late. RK4 of
    :func:`analytic_model.dynamics.body_acceleration`; the disturbance voltages and ratios are
    held over the step like the voltage, the turning terms evaluated at each stage's yaw rate,
    the rolling term at each stage's speed."""

    def __init__(self, p: RoverParams, dt: float, nu0: Sequence[float]):
        self.k, self.dt = p.coefficients, dt
        self.nu = [float(v) for v in nu0[:3]]

    def step(self, v_l: float, v_r: float, dist: "DisturbanceEstimator", grade: float) -> list[float]:
        k, dt = self.k, self.dt
        h2, h6 = 0.5 * dt, dt / 6.0
        cg, ca, cr = dist.common.shrunk()
        di, dm, dd = dist.diff.shrunk()
        inv_m = 1.0 / (1.0 - 2.0 * k.volt_surge * ca)
        inv_i = 1.0 / (1.0 - 2.0 * k.volt_yaw * di)
        eps_u, eps_r = dist.s.speed_eps, dist.eps_r
        base = cg * grade
        tanh = math.tanh

        def acc(su, sv, sr):
            c = base + cr * tanh(su / eps_u)
            d = dm * tanh(sr / eps_r) + dd * sr
            a0, a1, a2 = body_acceleration(su, sv, sr, v_l + c - d, v_r + c + d, k)
            return a0 * inv_m, a1, a2 * inv_i

        su, sv, sr = self.nu
        a0, a1, a2 = acc(su, sv, sr)
        b0, b1, b2 = acc(su + h2 * a0, sv + h2 * a1, sr + h2 * a2)
        c0, c1, c2 = acc(su + h2 * b0, sv + h2 * b1, sr + h2 * b2)
        d0, d1, d2 = acc(su + dt * c0, sv + dt * c1, sr + dt * c2)
        self.nu = [su + h6 * (a0 + 2.0 * (b0 + c0) + d0), sv + h6 * (a1 + 2.0 * (b1 + c1) + d1),
                   sr + h6 * (a2 + 2.0 * (b2 + c2) + d2)]
        return self.nu


def grade_filter(tf, settings: "AdaptSettings | None" = None):
    """The target filter ``tf`` (:class:`analytic_model.targets.TargetFilter`, or None) with the
    grade states the adaptation needs (module docstring, 1): the prior is the steepest slope
    the conditions allow (:attr:`AdaptSettings.grade_max`, ``g sin 25 deg``); the random walk
    lets the slope under the rover change by 1 degree (``g sin 1 deg`` = 0.17 m/s^2) in 10 s
    at one sigma, ``0.17 / sqrt(10)``. None stays None (ideal sensors: GENISA's targets are
    the differenced velocities, which carry the grade already)."""
    if tf is None:
        return None
    import dataclasses
    s = settings or AdaptSettings()
    return dataclasses.replace(tf, grade_sigma0=s.grade_max,
                               grade_rw=G * math.sin(math.radians(1.0)) / math.sqrt(10.0))


class Adaptation:
    """The three stages tick by tick (module docstring): what the rover runs between its
    residual generator and its detector.

    :meth:`step` takes tick ``k``: the measurement ``y_k`` (6, NaN where a channel reported
    nothing), the accelerometer's ``f_x`` (its mean over step ``k - 1``; NaN without one), the
    commanded voltages ``u_k-1`` of the step just ended, the output residuals ``r_y_k`` and the
    input-residual row ``k - 1`` the residual generator made known at ``k`` (``(r_u.left,
    r_u.right, learnable, stuck)``: ``learnable`` is whether GENISA converged outside its
    saturation set, ``stuck`` whether it found the yaw stuck; None at the first tick). It returns the adapted ``r_y_k`` (a new list) and the adapted
    row ``(r_u.left, r_u.right)`` (None at the first tick), and keeps the estimates' row
    (:meth:`columns`).
    """

    def __init__(self, params: RoverParams, dt: float, settings: "AdaptSettings | None" = None,
                 u_limit: float = 12.0):
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"Adaptation: the control period must be positive, got {dt!r}")
        self.params, self.dt = params, float(dt)
        self.settings = s = settings or AdaptSettings()
        self.u_limit = float(u_limit)
        self.grade = GradeEstimator(self.dt, s)
        self.dist = DisturbanceEstimator(params, self.dt, s)
        self.model: AdaptedParallel | None = None
        self.k = -1
        # the estimators read the last valid value of a channel that reported nothing (as
        # the residual generator's models do, analytic_model.missing); the residuals are NaN
        # there all the same
        self._y_prev: list[float] | None = None
        #: the adapted model's velocities at the last tick (u, v, r)
        self.yhat: list[float] | None = None
        self._k_learn = int(math.ceil(s.learn_after_s / self.dt - 1e-9))
        # The adapted model's output residuals weighed by its own uncertainty: a parameter the
        # data have not told yet (the turning resistance before the first turn) leaves the
        # model's velocity off by up to its steady-state response to that voltage error,
        # 2 volt_surge / surge_drag (m/s per V of the common part) and 2 volt_yaw / yaw_drag
        # (rad/s per V of the differential part; the linear drags alone, the least damping,
        # so the largest response: analytic_model.params.ModelCoefficients). Over the spread
        # the detector is designed for, each residual is divided by
        # sqrt(1 + gain^2 var / spread^2), as the input residuals are by theirs.
        kc = params.coefficients
        su, sr = s.output_spread
        self._out_gain = ((2.0 * kc.volt_surge / kc.surge_drag) ** 2 / su ** 2 if su > 0 else 0.0,
                          (2.0 * kc.volt_yaw / kc.yaw_drag) ** 2 / sr ** 2 if sr > 0 else 0.0)
        # the estimates' rows: one per input-residual row (row k - 1 written at tick k)
        self._rows: list[tuple] = []
        # the output residuals' running noise levels (NoiseLevel) on their 1 s means, against
        # the floors of r_y.u, r_y.v and r_y.r (AdaptSettings.noise_floor)
        n = self.dist.n
        self._out_floor = tuple(s.noise_floor[1:])
        self._out_means = [TrailingMean(n) for _ in range(3)]
        self._out_levels = [NoiseLevel.for_settings(self.dt, s) for _ in range(3)]
        self._qo = [1.0, 1.0, 1.0]
        # the detector's held sharp turns (analytic_model.evaluation: the measured yaw rate or
        # its 1 s mean past TIGHT_TURN_RATE, and HELD_TAIL_S after), plus the level's lag (a
        # change reads the mean a lag before): their mismatch is no ground noise and no floor
        # covers it, so the levels take no change there
        self._r_mean = TrailingMean(n)
        self._held_ticks = int(round((HELD_TAIL_S + s.smooth_s) / self.dt))
        self._since_sharp = self._held_ticks + 1

    def step(self, y: Sequence[float], fx: float, u_prev: Sequence[float] | None,
             r_y: Sequence[float], row) -> tuple[list[float], tuple[float, float] | None]:
        k = self.k = self.k + 1
        prev = self._y_prev
        if prev is None:
            yk = [float(v) for v in y]
            if not all(map(math.isfinite, yk)):
                raise ValueError("Adaptation: the first measurement must be finite in every "
                                 "channel: the estimators start from it")
        else:
            yk = [p if v != v else float(v) for v, p in zip(y, prev)]
        # the grade over step k - 1 (at its start's heading, from the ticks before k)
        g, b = self.grade.step(yk, fx)
        if k == 0:
            self.model = AdaptedParallel(self.params, self.dt, yk[:3])
            self.yhat = yk[:3]
            self._y_prev = yk
            return list(r_y), None
        de = self.dist
        yh = self.yhat = self.model.step(float(u_prev[0]), float(u_prev[1]), de, g)
        out = list(r_y)
        for i in range(3):
            out[i] = float(y[i]) - yh[i]
        gu, gr = self._out_gain
        # each output residual's noise excess as of the ticks before (1 with no floor), then
        # this tick's 1 s mean taken into its level
        qo = [1.0, 1.0, 1.0]
        rk = yk[2]
        if abs(rk) >= TIGHT_TURN_RATE or abs(self._r_mean.step(rk)) >= TIGHT_TURN_RATE:
            self._since_sharp = 0
        else:
            self._since_sharp += 1
        judged = self._since_sharp > self._held_ticks
        # the levels take changes from the warm-up's end on, outside the held turns
        warm = k >= self._k_learn and judged
        for i, floor in enumerate(self._out_floor):
            if floor > 0.0:
                lv = self._out_levels[i]
                qo[i] = lv.excess(floor)
                mean = self._out_means[i].step(out[i])
                if warm:
                    lv.step(mean)
                else:
                    lv.gap()
        qo_prev, self._qo = self._qo, qo   # row k - 1 (written below) holds tick k - 1's
        if gu or gr or qo != [1.0, 1.0, 1.0]:   # the variances of the last row taken (causal)
            vc, vd = de.var_v
            out[0] /= math.sqrt(qo[0] + gu * vc)
            out[1] /= math.sqrt(qo[1])
            out[2] /= math.sqrt(qo[2] + gr * vd)
        rl, rr, learnable, stuck = row
        learn = (k - 1) >= self._k_learn
        qi = de.q            # the noise excesses the row is divided by (before it)
        (cl, cr), (wc, wd) = de.step(prev, yk, g, rl, rr, learn, bool(stuck), bool(learnable),
                                     judged)
        ec = 0.5 * ((rl - cl) + (rr - cr))
        ed = 0.5 * ((rr - cr) - (rl - cl))
        self._rows.append((g, b, cl, cr, *de.common.theta, *de.diff.theta,
                           math.sqrt(max(qi)), math.sqrt(qo_prev[0]), math.sqrt(qo_prev[1]),
                           math.sqrt(qo_prev[2])))
        self._y_prev = yk
        return out, (wc * ec - wd * ed, wc * ec + wd * ed)

    def columns(self, n: int | None = None) -> dict[str, np.ndarray]:
        """The :data:`ESTIMATE_COLUMNS` over the ticks taken (``n`` rows, default all): row
        ``j`` is input-residual row ``j``'s (known at tick ``j + 1``; the last row NaN), each
        estimate as it stood after that row."""
        n = self.k + 1 if n is None else int(n)
        a = np.full((n, 14), np.nan)
        m = min(len(self._rows), n)
        if m:
            a[:m] = np.array(self._rows[:m], dtype=float)
        p, kc = self.params, self.params.coefficients
        arm = 2.0 * kc.side_volt * kc.half_track
        return {
            "est.grade_mps2": a[:, 0], "est.accel_bias_mps2": a[:, 1],
            "est.mass_ratio": 1.0 - 2.0 * kc.volt_surge * a[:, 5],
            "est.rolling_n": -2.0 * kc.side_volt * a[:, 6],
            "est.yaw_inertia_ratio": 1.0 - 2.0 * kc.volt_yaw * a[:, 7],
            "est.turn_nm": p.yaw_friction_nm - arm * a[:, 8],
            "est.yaw_damping_nms": p.yaw_damping_nms_per_rad - arm * a[:, 9],
            # not estimated: the rover's own voltage limit (docs/conditions.md)
            "est.supply_v": np.where(np.isnan(a[:, 0]), np.nan, self.u_limit),
            "est.dv_left": a[:, 2], "est.dv_right": a[:, 3],
            # the noise level's excess the detector's inputs were divided by (1: none)
            "est.noise_r_u": a[:, 10], "est.noise_r_y_u": a[:, 11], "est.noise_r_y_v": a[:, 12],
            "est.noise_r_y_r": a[:, 13]}


def adapt_columns(p: RoverParams, dt: float, Y: np.ndarray, U: np.ndarray,
                  accel: np.ndarray | None, columns: dict,
                  settings: "AdaptSettings | None" = None, u_limit: float = 12.0) -> dict:
    """:class:`Adaptation` over a log: the residual columns of
    :func:`analytic_model.batch.fdi_columns` adapted, then the ``est.*`` columns.

    ``columns`` is not modified; the returned dict has its keys (``r_u.*`` and ``r_y.u/v/r``
    replaced, ``yhat.u/v/r`` with the adapted model's) and then :data:`ESTIMATE_COLUMNS`. Row
    ``k`` uses data up to ``t_k+1`` for the input residuals (as ``u_hat_k`` does) and up to
    ``t_k`` for the output residuals.
    """
    Y = np.asarray(Y, dtype=float)
    n = len(Y)
    ad = Adaptation(p, dt, settings, u_limit)
    Yl = Y.tolist()
    Ul = np.asarray(U, dtype=float).tolist()
    FX = ([math.nan] * n if accel is None else np.asarray(accel, dtype=float)[:, 0].tolist())
    RY = np.column_stack([np.asarray(columns[f"r_y.{c}"], dtype=float)
                          for c in ("u", "v", "r", "x", "y", "psi")]).tolist()
    rl = np.asarray(columns["r_u.left"], dtype=float).tolist()
    rr = np.asarray(columns["r_u.right"], dtype=float).tolist()
    conv = np.asarray(columns.get("genisa.converged", np.ones(n)), dtype=float)
    sat = np.asarray(columns.get("genisa.saturated", np.zeros(n)), dtype=float)
    ok = ((conv == 1.0) & (sat == 0.0)).tolist()
    stuck = (np.asarray(columns.get("genisa.yaw_stuck", np.zeros(n)), dtype=float) == 1.0).tolist()
    ry_a = np.empty((n, 3))
    yh_a = np.empty((n, 3))
    ru_a = np.full((n, 2), np.nan)
    for k in range(n):
        row = None if k == 0 else (rl[k - 1], rr[k - 1], ok[k - 1], stuck[k - 1])
        out, r = ad.step(Yl[k], FX[k], None if k == 0 else Ul[k - 1], RY[k], row)
        ry_a[k] = out[:3]
        yh_a[k] = ad.yhat
        if r is not None:
            ru_a[k - 1] = r
    res = dict(columns)
    res["r_u.left"], res["r_u.right"] = ru_a[:, 0], ru_a[:, 1]
    for i, c in enumerate(("u", "v", "r")):
        res[f"r_y.{c}"] = ry_a[:, i]
        if f"yhat.{c}" in res:
            res[f"yhat.{c}"] = yh_a[:, i]
    res.update(ad.columns(n))
    return res


def summary(columns, settings: "AdaptSettings | None" = None) -> dict | None:
    """The ``adaptation`` block of ``diagnosis.json``: each estimate at the run's last row
    with one (the last row with a finite value; the input residual's row lags one tick), and
    the settings they were made with. None for columns without the estimates."""
    if "est.mass_ratio" not in columns:
        return None
    s = settings or AdaptSettings()
    last = {}
    for c in ESTIMATE_COLUMNS:
        v = np.asarray(columns[c], dtype=float)
        ok = np.flatnonzero(np.isfinite(v))
        last[c.removeprefix("est.")] = float(v[ok[-1]]) if ok.size else None
    # the noise scaling's largest factor over the run (est.noise_*: 1 where it never scaled)
    peak = {}
    for c in ESTIMATE_COLUMNS:
        if c.startswith("est.noise_"):
            v = np.asarray(columns[c], dtype=float)
            v = v[np.isfinite(v)]
            peak[c.removeprefix("est.")] = float(v.max()) if v.size else None
    return {"final": last, "noise_max": peak,
            "settings": {"memory_s": s.memory_s, "grade_memory_s": s.grade_memory_s,
                         "smooth_s": s.smooth_s, "learn_after_s": s.learn_after_s,
                         "gate": GATE, "output_spread": list(s.output_spread),
                         "noise_floor": list(s.noise_floor),
                         "noise_window_s": s.noise_window_s,
                         "mass_ratio": list(s.mass_ratio),
                         "yaw_inertia_ratio": list(s.yaw_inertia_ratio),
                         "friction_scale": list(s.friction_scale),
                         "rolling_coefficient": s.rolling_coefficient,
                         "grade_max_mps2": s.grade_max}}
