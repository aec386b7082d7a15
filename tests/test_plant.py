"""The URDF plant against the paper's equations, the state order, the zero
configuration."""

import numpy as np
import pytest

from acrobot_drake.plant import make_plant, physical_parameters, set_public_state
from acrobot_drake.state import DRAKE_STATE_SUFFIXES, PUBLIC_FROM_DRAKE, to_drake, to_public, wrap_angles


@pytest.fixture(scope="module")
def plant():
    return make_plant()


def test_plant_reads_back_the_urdf_parameters(plant, urdf_parameters):
    # The plant's parameters come from the URDF alone; g from Drake's default.
    params = physical_parameters(plant)
    for name, value in urdf_parameters.items():
        assert getattr(params, name) == pytest.approx(value, rel=1e-12), name


def test_dynamics_equal_the_papers_equations(plant, paper_model):
    # At 200 random states and torques, Drake's forward dynamics on the URDF
    # equal M^-1 ([0, tau] - C qdot - G) from the paper's a1..a5. Both are
    # double-precision evaluations of the same closed form: 1e-9 relative (plus
    # 1e-9 absolute) leaves room only for rounding.
    rng = np.random.default_rng(20231)
    context = plant.CreateDefaultContext()
    worst = 0.0
    for _ in range(200):
        x = rng.uniform([-np.pi, -8, -np.pi, -8], [np.pi, 8, np.pi, 8])
        tau = rng.uniform(-20, 20)
        set_public_state(plant, context, x)
        plant.get_actuation_input_port().FixValue(context, [tau])
        xdot_drake = plant.EvalTimeDerivatives(context).CopyToVector()
        qdd_drake = xdot_drake[2:]
        qdd_paper = paper_model.qdd(x, tau)
        err = np.abs(qdd_drake - qdd_paper) / (1.0 + np.abs(qdd_paper))
        worst = max(worst, err.max())
        # and qdot passes through unchanged
        np.testing.assert_allclose(xdot_drake[:2], [x[1], x[3]], rtol=0, atol=1e-12)
    assert worst < 1e-9, f"largest relative difference in qddot: {worst:.3g}"


def test_mass_matrix_bias_and_gravity_terms_match_the_paper(plant, paper_model):
    # Term by term: M(q), C(q, qdot) qdot and -G(q) against Drake's mass matrix,
    # bias term and gravity generalised forces; rounding-level tolerance.
    rng = np.random.default_rng(7)
    context = plant.CreateDefaultContext()
    for _ in range(50):
        x = rng.uniform([-np.pi, -5, -np.pi, -5], [np.pi, 5, np.pi, 5])
        set_public_state(plant, context, x)
        q, qd = np.array([x[0], x[2]]), np.array([x[1], x[3]])
        np.testing.assert_allclose(plant.CalcMassMatrix(context), paper_model.M(q[1]), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(plant.CalcBiasTerm(context), paper_model.C(q, qd) @ qd, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(
            plant.CalcGravityGeneralizedForces(context), -paper_model.G(q), rtol=1e-12, atol=1e-12
        )


def test_centres_of_mass_follow_the_papers_kinematics(plant, urdf_parameters):
    # X1 = [Lc1 sin q1, Lc1 cos q1], X2 = [L1 sin q1 + Lc2 sin(q1+q2), ...] with
    # the paper's x horizontal = Drake's x and its y up = Drake's z: q = 0 is
    # upright, positive angles tilt toward +x.
    p = urdf_parameters
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(3)
    for _ in range(20):
        q1, q2 = rng.uniform(-np.pi, np.pi, size=2)
        set_public_state(plant, context, [q1, 0.0, q2, 0.0])
        for body, expected in (
            ("link1", [p["Lc1"] * np.sin(q1), 0.0, p["Lc1"] * np.cos(q1)]),
            (
                "link2",
                [
                    p["L1"] * np.sin(q1) + p["Lc2"] * np.sin(q1 + q2),
                    0.0,
                    p["L1"] * np.cos(q1) + p["Lc2"] * np.cos(q1 + q2),
                ],
            ),
        ):
            b = plant.GetBodyByName(body)
            com = plant.EvalBodyPoseInWorld(context, b).multiply(b.default_com())
            np.testing.assert_allclose(com, expected, atol=1e-12, err_msg=body)


def test_state_order_matches_plant_state_names(plant):
    names = plant.GetStateNames()
    assert len(names) == 4
    for name, suffix in zip(names, DRAKE_STATE_SUFFIXES, strict=True):
        assert name.endswith(suffix), (names, DRAKE_STATE_SUFFIXES)
    # Set positions and velocities through Drake's own accessors (not the
    # package's conversion) and read the public state back.
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, [0.1, 0.2])  # shoulder, elbow
    plant.SetVelocities(context, [0.3, 0.4])
    x_drake = plant.get_state_output_port().Eval(context)
    np.testing.assert_array_equal(to_public(x_drake), [0.1, 0.3, 0.2, 0.4])
    np.testing.assert_array_equal(PUBLIC_FROM_DRAKE @ x_drake, [0.1, 0.3, 0.2, 0.4])
    np.testing.assert_array_equal(to_drake(to_public(x_drake)), x_drake)


def test_upright_is_the_zero_configuration(plant, urdf_parameters):
    # At q = 0 the potential energy is at its maximum (m1 Lc1 + m2 (L1 + Lc2)) g
    # and gravity exerts no generalised force: the unstable equilibrium.
    p = urdf_parameters
    context = plant.CreateDefaultContext()
    top = (p["m1"] * p["Lc1"] + p["m2"] * (p["L1"] + p["Lc2"])) * p["g"]
    assert plant.CalcPotentialEnergy(context) == pytest.approx(top, rel=1e-12)
    np.testing.assert_allclose(plant.CalcGravityGeneralizedForces(context), 0.0, atol=1e-12)


def test_wrap_angles_keeps_in_range_values_exactly_and_wraps_turns():
    x = np.array([0.02, 5.0, 0.001, -7.0])
    np.testing.assert_array_equal(wrap_angles(x), x)
    wrapped = wrap_angles([0.02 + 4 * np.pi, 5.0, -3 * np.pi + 0.5, -7.0])
    np.testing.assert_allclose(wrapped, [0.02, 5.0, -np.pi + 0.5, -7.0], atol=1e-12)
