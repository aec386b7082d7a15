"""The NMPC's analytic acrobot model against the URDF MultibodyPlant (values, AutoDiff, RK4)."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff

from acrobot_drake.nmpc.model import AcrobotModel
from acrobot_drake.plant import make_plant, model_file, set_public_state
from acrobot_drake.state import to_drake, to_public


@pytest.fixture(scope="module")
def plant():
    return make_plant()


@pytest.fixture(scope="module")
def model(plant):
    return AcrobotModel.from_plant(plant)


def _random_states(n: int, seed: int):
    """Wide states: angles anywhere, velocities up to 8 rad/s, inputs up to 10 N*m."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1.0, 1.0, (n, 4)) * np.array([np.pi, 8.0, np.pi, 8.0])
    U = rng.uniform(-10.0, 10.0, n)
    return X, U


def _plant_xdot(plant, context, x, u):
    set_public_state(plant, context, x)
    plant.get_actuation_input_port().FixValue(context, [u])
    return to_public(plant.EvalTimeDerivatives(context).CopyToVector())


def test_f_equals_the_plants_time_derivatives(plant, model):
    # Both are exact evaluations of the same equations: only rounding separates them, so 1e-10
    # relative (to the largest component) is generous; measured ~3e-15.
    context = plant.CreateDefaultContext()
    X, U = _random_states(100, seed=1)
    batched = model.f(X, U)
    for x, u, xdot in zip(X, U, batched, strict=True):
        expected = _plant_xdot(plant, context, x, u)
        assert np.abs(xdot - expected).max() <= 1e-10 * np.abs(expected).max()
        # The single-state call is the batched one's row.
        np.testing.assert_array_equal(model.f(x, u), xdot)


def test_damping_rotor_inertia_and_actuation_are_read_from_the_urdf(tmp_path):
    # A URDF with joint damping and a geared rotor inertia (not in the shipped one) must change
    # the model exactly as it changes the plant: nothing is re-typed.
    text = model_file().read_text()
    text = text.replace(
        '<axis xyz="0 1 0"/>\n  </joint>\n\n  <joint name="elbow"',
        '<axis xyz="0 1 0"/>\n    <dynamics damping="0.3"/>\n  </joint>\n\n  <joint name="elbow"',
    )
    text = text.replace(
        '<origin xyz="0 0 1" rpy="0 0 0"/>\n    <axis xyz="0 1 0"/>\n  </joint>',
        '<origin xyz="0 0 1" rpy="0 0 0"/>\n    <axis xyz="0 1 0"/>\n    <dynamics damping="0.1"/>\n  </joint>',
    )
    text = text.replace(
        '<actuator name="elbow_motor"/>',
        '<actuator name="elbow_motor">\n      <drake:rotor_inertia value="0.02"/>\n'
        '      <drake:gear_ratio value="2.0"/>\n    </actuator>',
    )
    text = text.replace('<robot name="acrobot">', '<robot name="acrobot" xmlns:drake="http://drake.mit.edu">')
    path = tmp_path / "damped.urdf"
    path.write_text(text)
    damped_plant = make_plant(model=path)
    damped = AcrobotModel.from_plant(damped_plant)
    assert (damped.b1, damped.b2) == (0.3, 0.1)
    assert (damped.r1, damped.r2) == (0.0, 0.02 * 2.0**2)  # reflected inertia: rotor * gear ratio^2
    assert (damped.act1, damped.act2) == (0.0, 1.0)
    context = damped_plant.CreateDefaultContext()
    X, U = _random_states(20, seed=2)
    for x, u in zip(X, U, strict=True):
        expected = _plant_xdot(damped_plant, context, x, u)
        assert np.abs(damped.f(x, u) - expected).max() <= 1e-10 * np.abs(expected).max()


def test_jacobians_equal_drake_autodiff_of_the_plant(plant, model):
    # AutoDiff is exact to rounding, as is the analytic Jacobian: 1e-9 relative to the
    # Jacobian's largest entry.
    plant_ad = plant.ToAutoDiffXd()
    context = plant_ad.CreateDefaultContext()
    T = np.eye(4)[[0, 2, 1, 3]]  # Drake [q1, q2, v1, v2] -> public [q1, q1dot, q2, q2dot] (T x_drake)
    X, U = _random_states(20, seed=3)
    _, J = model.f_and_jacobians(X, U)
    for x, u, jac in zip(X, U, J, strict=True):
        z = InitializeAutoDiff(np.concatenate([to_drake(x), [u]]))[:, 0]  # d/d[x_drake, u]
        plant_ad.SetPositionsAndVelocities(context, z[:4])
        plant_ad.get_actuation_input_port().FixValue(context, z[4:])
        xdot_drake = plant_ad.EvalTimeDerivatives(context).CopyToVector()
        grad = ExtractGradient(xdot_drake)  # d xdot_drake / d [x_drake, u], 4 x 5
        expected = np.hstack([T @ grad[:, :4] @ T.T, T @ grad[:, 4:]])
        assert np.abs(jac - expected).max() <= 1e-9 * np.abs(expected).max()


def _central_differences(func, X, U, H=None, eps=1e-6):
    """d func / d [x, u] by central differences, batched: (n, 4, 5)."""
    n = X.shape[0]
    out = np.empty((n, 4, 5))
    for j in range(5):
        dz = np.zeros(5)
        dz[j] = eps
        args_plus = (X + dz[:4], U + dz[4]) + (() if H is None else (H,))
        args_minus = (X - dz[:4], U - dz[4]) + (() if H is None else (H,))
        out[:, :, j] = (func(*args_plus) - func(*args_minus)) / (2 * eps)
    return out


def test_jacobians_equal_finite_differences(model):
    # Central differences with step 1e-6: truncation ~1e-12 * |f'''|, rounding ~1e-10 * |f|;
    # 1e-6 relative to the largest entry leaves a wide margin and still catches a wrong term.
    X, U = _random_states(50, seed=4)
    _, J = model.f_and_jacobians(X, U)
    fd = _central_differences(model.f, X, U)
    assert np.abs(J - fd).max() <= 1e-6 * np.abs(fd).max()


def test_rk4_step_equals_rk4_on_the_plants_derivatives(plant, model):
    # pydrake binds no RK4 integrator (GetIntegrationSchemes has none), so the classical RK4
    # tableau is composed here on the plant's EvalTimeDerivatives: the same stages on exact
    # derivatives, so rounding only, 1e-10 relative.
    context = plant.CreateDefaultContext()
    X, U = _random_states(10, seed=5)
    for h in (0.01, 0.02):
        batched = model.rk4_step(X, U, h)
        for x, u, x_next in zip(X, U, batched, strict=True):
            k1 = _plant_xdot(plant, context, x, u)
            k2 = _plant_xdot(plant, context, x + h / 2 * k1, u)
            k3 = _plant_xdot(plant, context, x + h / 2 * k2, u)
            k4 = _plant_xdot(plant, context, x + h * k3, u)
            expected = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            assert np.abs(x_next - expected).max() <= 1e-10 * max(1.0, np.abs(expected).max())


def test_rk4_jacobians_equal_finite_differences_per_node_step(model):
    # The chain rule through the four stages, batched with a different h per node (the RTI's
    # grid: a first interval dt, then h). Same tolerance argument as for f.
    X, U = _random_states(50, seed=6)
    H = np.where(np.arange(50) == 0, 0.01, 0.02)
    X_next, G = model.rk4_step_and_jacobians(X, U, H)
    np.testing.assert_array_equal(X_next, model.rk4_step(X, U, H))
    fd = _central_differences(model.rk4_step, X, U, H)
    assert np.abs(G - fd).max() <= 1e-6 * np.abs(fd).max()
    # The batched Jacobian's rows are the single-node ones.
    _, G0 = model.rk4_step_and_jacobians(X[7], U[7], H[7])
    np.testing.assert_allclose(G[7], G0, rtol=0, atol=1e-15 * np.abs(G0).max())
