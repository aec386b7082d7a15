"""The SOS certificate of the clipped LQR at the upright (acrobot_drake.roa).

One SOS solve (SCS, ~8 s here) is shared by every test through the in-process memo.
"""

import dataclasses
import json
import math

import numpy as np
import pytest

from acrobot_drake.design import design_for
from acrobot_drake.plant import make_plant, set_public_state
from acrobot_drake.roa import (
    Certificate,
    boundary_samples,
    certify,
    check_vdot_true_dynamics,
    limit_level,
    polynomial_closed_loop,
    validate_boundary,
)
from acrobot_drake.scenario import Scenario

# Every test here needs the SOS solve (SCS, ~3-7 s once per module).
pytestmark = pytest.mark.slow

LIMIT = 5.0  # N*m, the swing-up scenario's motor


@pytest.fixture(scope="module")
def scenario():
    return Scenario(torque_limit=LIMIT)


@pytest.fixture(scope="module")
def certificate(scenario):
    return certify(scenario)


def test_polynomial_model_is_the_degree_3_taylor_polynomial_of_the_plant():
    # The closed loop f(x, -Kx) is odd in x, so the degree-3 Taylor model's error is O(|x|^5): halving the
    # state must divide it by about 2^5 = 32 (accept 24..40: the next-order terms are not negligible at 0.2 rad).
    # Checked against Drake's numeric plant (EvalTimeDerivatives), not the symbolic one the model came from.
    design = design_for(Scenario())
    x_vars, f = polynomial_closed_loop(design.K)
    plant = make_plant()
    context = plant.CreateDefaultContext()
    direction = np.random.default_rng(3).normal(size=4)
    direction /= np.linalg.norm(direction)
    errors = []
    for radius in (0.2, 0.1, 0.05):
        x = radius * direction
        set_public_state(plant, context, x)
        plant.get_actuation_input_port().FixValue(context, [-float(design.K[0] @ x)])
        xdot_drake = plant.EvalTimeDerivatives(context).CopyToVector()
        xdot_true = xdot_drake[[0, 2, 1, 3]]  # Drake order [q1, q2, v1, v2] -> public
        env = dict(zip(x_vars, x, strict=True))
        xdot_poly = np.array([fi.Evaluate(env) for fi in f])
        errors.append(np.abs(xdot_true - xdot_poly).max())
    for big, small in zip(errors, errors[1:], strict=False):
        assert 24.0 < big / small < 40.0, errors
    # And the linear part is the continuous closed loop A - B K exactly (to rounding).
    origin = {v: 0.0 for v in x_vars}
    J = np.array([[fi.Differentiate(v).Evaluate(origin) for v in x_vars] for fi in f])
    A_cl = design.model.A - design.model.B @ design.K
    assert np.allclose(J, A_cl, rtol=0, atol=1e-9 * np.abs(A_cl).max())


def test_level_and_limit(certificate, scenario):
    design = design_for(scenario)
    assert certificate.P_array == pytest.approx(design.S, rel=0, abs=0)  # the DARE candidate is S itself
    assert certificate.rho == min(certificate.rho_sos, certificate.rho_limit)
    assert certificate.rho > 0
    # rho_limit is where max |K x| on the ellipsoid equals the limit: the maximiser is P^-1 K^T scaled to the level.
    P, K = certificate.P_array, certificate.K_array
    x_star = np.linalg.solve(P, K)
    x_star *= math.sqrt(certificate.rho_limit / float(x_star @ P @ x_star))
    assert abs(float(K @ x_star)) == pytest.approx(LIMIT, rel=1e-9)
    # Inside the certified set the clipped LQR never reaches the limit: sampled on its boundary.
    samples = boundary_samples(certificate, 2000, seed=5)
    assert np.einsum("ki,ij,kj->k", samples, P, samples) == pytest.approx(certificate.rho, rel=1e-9)
    assert np.abs(samples @ K).max() <= LIMIT


def test_the_limit_binds_at_a_small_torque():
    # At 0.5 N*m the non-saturation level limit^2 / (K S^-1 K^T) is below the SOS level: rho is the limit's.
    weak = certify(Scenario(torque_limit=0.5))
    strong = certify(Scenario(torque_limit=LIMIT))
    assert weak.rho_sos == strong.rho_sos  # one SOS, shared (the SOS level does not depend on the limit)
    assert weak.limit_binds and weak.rho == weak.rho_limit
    assert weak.rho_limit == pytest.approx(limit_level(weak.P_array, weak.K_array, 0.5), rel=1e-12)
    assert weak.rho_limit == pytest.approx(strong.rho_limit * (0.5 / LIMIT) ** 2, rel=1e-12)


def test_memoised_and_plain_data(certificate, scenario):
    assert certify(dataclasses.replace(scenario, x0=[0.1, 0, 0, 0])) is certificate  # x0 is not part of the key
    data = json.loads(json.dumps(certificate.to_dict()))
    assert Certificate.from_dict(data) == certificate


def test_vdot_negative_for_the_true_dynamics_on_the_set(certificate):
    # The certificate is for the degree-3 model; sampled on four levels of the set, the trigonometric
    # dynamics' Vdot / V must be negative too (an independent check of the Taylor approximation).
    assert check_vdot_true_dynamics(certificate, count=500) < 0.0


def test_boundary_samples_balance_in_the_project_loop(certificate, scenario):
    # The held-input (sampled-data) loop is not what was certified: simulate it from the boundary.
    # Every run must balance, stay within the set up to a 1% margin for the sampled-data effect
    # (the first sample is on the boundary) and never reach the motor's limit.
    result = validate_boundary(certificate, scenario, count=8, seed=0, duration=3.0)
    assert result.balanced == result.count
    assert result.max_level_ratio <= 1.01
    assert result.max_abs_u < LIMIT
