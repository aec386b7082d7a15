"""Regions of attraction: the SOS-certified set of the clipped LQR at the upright.

``certify(scenario)`` -> :class:`Certificate` (P, rho, limit; plain data), memoised in-process.
"""

from acrobot_drake.roa.certificate import (
    BoundaryValidation,
    Certificate,
    boundary_samples,
    certify,
    certify_design,
    check_vdot_true_dynamics,
    ellipsoid_volume,
    limit_level,
    polynomial_closed_loop,
    validate_boundary,
)

__all__ = [
    "BoundaryValidation",
    "Certificate",
    "boundary_samples",
    "certify",
    "certify_design",
    "check_vdot_true_dynamics",
    "ellipsoid_volume",
    "limit_level",
    "polynomial_closed_loop",
    "validate_boundary",
]
