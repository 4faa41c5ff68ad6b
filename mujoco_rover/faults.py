"""Additive faults at the two boundaries of the paper's Fig. 3.

A fault is data (:class:`FaultSpec`) plus a pure transform applied at one boundary:

- input faults where the voltage enters the plant: ``u_A = u + f_u``;
- sensor faults where the measurement leaves the sensors: ``y = x + f_y`` (plus noise, if any).

Faults are abrupt and persistent: ``f(t) = magnitude`` for ``t >= onset_s``, zero before.

Locations
---------
=============== ============================================ =====
location        signal                                       unit
=============== ============================================ =====
``input.left``  V_L, the voltage of both left-hand motors    V
``input.right`` V_R, the voltage of both right-hand motors   V
``sensor.u``    surge speed measurement                      m/s
``sensor.v``    sway speed measurement                       m/s
``sensor.r``    yaw rate measurement                         rad/s
``sensor.x``    inertial X position measurement              m
``sensor.y``    inertial Y position measurement              m
``sensor.psi``  heading measurement                          rad
=============== ============================================ =====

This module is part of "the system" and never imports ``analytic_model``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

#: Input channels, in the order of the input vector ``u = [V_L, V_R]``.
INPUT_NAMES: tuple[str, ...] = ("left", "right")
#: Output channels, in the order of the state vector ``x = [u, v, r, x, y, psi]``.
OUTPUT_NAMES: tuple[str, ...] = ("u", "v", "r", "x", "y", "psi")

INPUT_LOCATIONS: tuple[str, ...] = tuple(f"input.{n}" for n in INPUT_NAMES)
SENSOR_LOCATIONS: tuple[str, ...] = tuple(f"sensor.{n}" for n in OUTPUT_NAMES)
LOCATIONS: tuple[str, ...] = INPUT_LOCATIONS + SENSOR_LOCATIONS
SHAPES: tuple[str, ...] = ("step",)


class FaultSpecError(ValueError):
    """A fault specification that cannot be used (the message is one line for the user)."""


@dataclass(frozen=True)
class FaultSpec:
    """One additive, abrupt, persistent fault.

    Parameters
    ----------
    location : str
        One of :data:`LOCATIONS`, e.g. ``"input.left"`` or ``"sensor.x"``.
    magnitude : float
        Size of the additive offset, in the unit of the location (V for inputs; m, rad, m/s or
        rad/s for sensors).
    onset_s : float
        Simulation time at which the fault appears, s. The fault is active for ``t >= onset_s``.
    shape : str
        ``"step"`` (abrupt and persistent); the only shape for now.
    """

    location: str
    magnitude: float
    onset_s: float
    shape: str = "step"

    def __post_init__(self) -> None:
        if self.location not in LOCATIONS:
            raise FaultSpecError(
                f"unknown fault location {self.location!r}; expected one of {', '.join(LOCATIONS)}")
        if not isinstance(self.magnitude, (int, float)) or isinstance(self.magnitude, bool) \
                or not math.isfinite(self.magnitude):
            raise FaultSpecError(
                f"fault magnitude for {self.location} must be a finite number, got {self.magnitude!r}")
        if not isinstance(self.onset_s, (int, float)) or isinstance(self.onset_s, bool) \
                or not math.isfinite(self.onset_s):
            raise FaultSpecError(
                f"fault onset for {self.location} must be a finite time in s, got {self.onset_s!r}")
        if self.shape not in SHAPES:
            raise FaultSpecError(
                f"unknown fault shape {self.shape!r} for {self.location}; expected one of {', '.join(SHAPES)}")
        object.__setattr__(self, "magnitude", float(self.magnitude))
        object.__setattr__(self, "onset_s", float(self.onset_s))

    @property
    def kind(self) -> str:
        """``"input"`` or ``"sensor"``."""
        return self.location.split(".", 1)[0]

    @property
    def channel(self) -> str:
        """The channel name within its kind, e.g. ``"left"`` or ``"x"``."""
        return self.location.split(".", 1)[1]

    @property
    def index(self) -> int:
        """Index into the input vector (input faults) or the output vector (sensor faults)."""
        names = INPUT_NAMES if self.kind == "input" else OUTPUT_NAMES
        return names.index(self.channel)

    def value(self, t: float) -> float:
        """The fault signal ``f(t)`` in the location's unit."""
        return self.magnitude if t >= self.onset_s else 0.0

    def to_dict(self) -> dict:
        return {"location": self.location, "magnitude": self.magnitude, "onset_s": self.onset_s,
                "shape": self.shape}

    def __str__(self) -> str:
        return f"{self.location}={self.magnitude:g}@{self.onset_s:g}"


_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_SPEC_RE = re.compile(rf"^\s*([A-Za-z_.]+)\s*=\s*(\S+?)\s*@\s*(\S+)\s*$")


def parse_fault_spec(text: str) -> FaultSpec:
    """Parse ``LOCATION=MAGNITUDE@ONSET``, e.g. ``input.left=-1.0@30``.

    Raises
    ------
    FaultSpecError
        With a one-line message naming the problem.
    """
    m = _SPEC_RE.match(text)
    if not m:
        raise FaultSpecError(
            f"malformed fault {text!r}; expected LOCATION=MAGNITUDE@ONSET, e.g. input.left=-1.0@30")
    location, mag_s, onset_s = m.groups()
    if location not in LOCATIONS:
        raise FaultSpecError(
            f"unknown fault location {location!r} in {text!r}; expected one of {', '.join(LOCATIONS)}")
    if not re.fullmatch(_NUMBER, mag_s):
        raise FaultSpecError(f"fault magnitude {mag_s!r} in {text!r} is not a finite number")
    if not re.fullmatch(_NUMBER, onset_s):
        raise FaultSpecError(f"fault onset {onset_s!r} in {text!r} is not a finite time in s")
    return FaultSpec(location, float(mag_s), float(onset_s))


def check_onsets(faults: Iterable[FaultSpec], duration_s: float) -> None:
    """Reject faults whose onset lies outside ``[0, duration_s)``."""
    for f in faults:
        if not 0.0 <= f.onset_s < duration_s:
            raise FaultSpecError(
                f"fault {f} has its onset outside the run (0 <= onset < {duration_s:g} s)")


class FaultSchedule:
    """The faults of a run, split by boundary, evaluated per control tick.

    Parameters
    ----------
    faults : sequence of FaultSpec
    """

    def __init__(self, faults: Sequence[FaultSpec]):
        self.faults = tuple(faults)
        self._inputs = [(f.index, f.onset_s, f.magnitude) for f in self.faults if f.kind == "input"]
        self._sensors = [(f.index, f.onset_s, f.magnitude) for f in self.faults if f.kind == "sensor"]

    def input_offset(self, t: float) -> np.ndarray:
        """``f_u(t)``, shape (2,), V."""
        f_u = np.zeros(len(INPUT_NAMES))
        for i, onset, mag in self._inputs:
            if t >= onset:
                f_u[i] += mag
        return f_u

    def sensor_offset(self, t: float) -> np.ndarray:
        """``f_y(t)``, shape (6,), SI units."""
        f_y = np.zeros(len(OUTPUT_NAMES))
        for i, onset, mag in self._sensors:
            if t >= onset:
                f_y[i] += mag
        return f_y

    def apply_input(self, u: np.ndarray, t: float) -> np.ndarray:
        """``u_A = u + f_u(t)`` (a new array)."""
        return u + self.input_offset(t)

    def apply_sensor(self, y: np.ndarray, t: float) -> np.ndarray:
        """``y + f_y(t)`` (a new array)."""
        return y + self.sensor_offset(t)
