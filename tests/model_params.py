"""Model parameters shared by the analytic-model and GENISA tests."""

import dataclasses

from analytic_model import RoverParams

# Every skid-steer term nonzero, so that each one is exercised by the identities in the tests.
SKID = RoverParams(
    track_multiplier=1.5,
    surge_damping_ns_per_m=5.0,
    sway_damping_ns_per_m=20.0,
    yaw_damping_nms_per_rad=0.5,
    lateral_friction_n=40.0,
    yaw_friction_nm=2.0,
    surge_friction_n=3.0,
    wheel_spin_inertia_kgm2=0.002,
    friction_smoothing_mps=0.03,  # distinct smoothing scales, so that swapping them is caught
    friction_smoothing_radps=0.05,
)

# SKID with a traction limit that random states and voltages cross often.
SKID_LIMITED = dataclasses.replace(SKID, traction_factor=0.25, traction_limit_n=60.0)
