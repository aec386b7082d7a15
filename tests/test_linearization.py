"""Drake's Linearize and DiscreteTimeApproximation against independent
computations."""

import numpy as np
import pytest
import scipy.linalg

from acrobot_drake.linearization import discretize, linearize_upright
from acrobot_drake.plant import make_plant, set_public_state


def _f(plant, context, x, u):
    """Public-order xdot = f(x, u) of the URDF plant."""
    set_public_state(plant, context, x)
    plant.get_actuation_input_port().FixValue(context, [u])
    xdot_drake = plant.EvalTimeDerivatives(context).CopyToVector()
    # d/dt [q1, q2, v1, v2] -> d/dt [q1, q1dot, q2, q2dot]
    return xdot_drake[[0, 2, 1, 3]]


def test_linearize_matches_central_finite_differences():
    # Central differences with h = 1e-5 have truncation error ~h^2 |f'''| ~ 1e-9
    # and rounding ~1e-16 |f| / h ~ 1e-11 here; 1e-6 absolute leaves margin.
    plant = make_plant()
    context = plant.CreateDefaultContext()
    A, B = linearize_upright(plant)
    h = 1e-5
    A_fd = np.zeros((4, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = h
        A_fd[:, j] = (_f(plant, context, e, 0.0) - _f(plant, context, -e, 0.0)) / (2 * h)
    B_fd = ((_f(plant, context, np.zeros(4), h) - _f(plant, context, np.zeros(4), -h)) / (2 * h))[:, None]
    np.testing.assert_allclose(A, A_fd, rtol=0, atol=1e-6)
    np.testing.assert_allclose(B, B_fd, rtol=0, atol=1e-6)


def test_linearization_equals_the_papers_model_at_the_upright(paper_model):
    # At q = qdot = 0 the paper's equations give qddot = M0^-1 ([0, u] - dG/dq q),
    # with dG/dq = -[[a4 + a5, a5], [a5, a5]]; C qdot is second order.
    m = paper_model
    M0 = m.M(0.0)
    dG = -np.array([[m.a4 + m.a5, m.a5], [m.a5, m.a5]])
    acc_q = -np.linalg.solve(M0, dG)  # columns: q1, q2
    acc_u = np.linalg.solve(M0, [0.0, 1.0])
    A_expected = np.array(
        [
            [0, 1, 0, 0],
            [acc_q[0, 0], 0, acc_q[0, 1], 0],
            [0, 0, 0, 1],
            [acc_q[1, 0], 0, acc_q[1, 1], 0],
        ]
    )
    B_expected = np.array([[0.0], [acc_u[0]], [0.0], [acc_u[1]]])
    A, B = linearize_upright()
    np.testing.assert_allclose(A, A_expected, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(B, B_expected, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("dt", [0.001, 0.01, 0.05])
def test_zero_order_hold_matches_expm(dt):
    # expm([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]] (Van Loan); both are
    # double-precision matrix exponentials of a small, mildly scaled matrix.
    A, B = linearize_upright()
    Ad, Bd = discretize(A, B, dt)
    M = np.zeros((5, 5))
    M[:4, :4] = A
    M[:4, 4:] = B
    E = scipy.linalg.expm(M * dt)
    np.testing.assert_allclose(Ad, E[:4, :4], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Bd, E[:4, 4:], rtol=1e-12, atol=1e-14)


def test_zero_order_hold_matches_the_papers_closed_form():
    # A is invertible here (eigenvalues +-6.1, +-2.24 1/s): Bd = A^-1 (Ad - I) B.
    A, B = linearize_upright()
    Ad, Bd = discretize(A, B, 0.01)
    np.testing.assert_allclose(Bd, np.linalg.solve(A, (Ad - np.eye(4)) @ B), rtol=1e-9, atol=1e-13)


@pytest.mark.parametrize("dt", [0.0, -0.01, float("nan"), float("inf")])
def test_discretize_rejects_a_bad_period(dt):
    A, B = linearize_upright()
    with pytest.raises(ValueError, match="dt"):
        discretize(A, B, dt)
