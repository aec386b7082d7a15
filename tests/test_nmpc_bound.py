"""The linear null-controllable set (acrobot_drake.nmpc.bound): the constant-input vertex in closed
form, linearity in the torque limit, and the count on the default sweep's grid."""

import numpy as np

from acrobot_drake.linearization import discretize, linearize_upright
from acrobot_drake.nmpc.bound import NullControllableSet, grid_bound, ray_bound
from acrobot_drake.sweep.spec import GridSlice


def test_the_constant_input_vertex_is_on_the_edge():
    # Holding u = u_max forever reaches z* = u_max (b_1 / (lambda_1,d - 1), b_2 / (lambda_2,d - 1)),
    # the sum of each mode's geometric series in closed form: an extreme point of C (the input
    # maximising c^T z for every c in a cone of directions). 0.1% inside it is in, 0.1% beyond
    # it (or its mirror) is out. A wrong modal basis, series or sign fails one of the three.
    limit, dt = 3.0, 0.01
    bound = NullControllableSet(torque_limit=limit, dt=dt)
    A, B = linearize_upright()
    _, Bd = discretize(A, B, dt)
    b = bound.W_u @ Bd[:, 0]
    lam_d = np.exp(bound.eigenvalues * dt)
    vertex = limit * b / (lam_d - 1.0)
    V = np.linalg.pinv(bound.W_u)  # x in the unstable eigenvectors' span with W_u x = z
    np.testing.assert_allclose(bound.W_u @ (V @ vertex), vertex, rtol=1e-12)
    assert bound.contains(V @ (0.999 * vertex))
    assert not bound.contains(V @ (1.001 * vertex))
    assert not bound.contains(V @ (-1.001 * vertex))


def test_the_set_scales_with_the_torque_limit_and_contains_upright():
    # C is u_max times the set for u_max = 1: x inside at 3 N*m iff (5/3) x inside at 5 N*m.
    rng = np.random.default_rng(0)
    x = rng.normal(scale=0.2, size=(2000, 4))
    three = NullControllableSet(torque_limit=3.0).contains(x)
    five = NullControllableSet(torque_limit=5.0).contains(x * 5.0 / 3.0)
    assert 100 < three.sum() < 1900  # both kinds of points occur
    np.testing.assert_array_equal(three, five)
    assert NullControllableSet(torque_limit=3.0).contains(np.zeros(4))


def test_on_the_default_grid_it_holds_the_cells_clipped_lqr_balances():
    # docs/nmpc.md: 107 of the default grid's 189 cells at 3 N*m (measured with
    # `python -m acrobot_drake.nmpc.bound`); the 69 cells clipped LQR balances in the default sweep
    # (rows 2-6 of the band, q1 from -0.2 to 0.2 rad) lie inside, and the rows at the grid's edge
    # (offset +-0.08 rad) are outside.
    cells = grid_bound(GridSlice(), torque_limit=3.0)
    assert cells.shape == (9, 21)
    assert cells.sum() == 107
    assert cells[2:7, 3:18].all()
    assert not cells[0].any() and not cells[8].any()


def test_a_rays_edge_scales_with_the_limit_and_lies_on_the_sets_edge():
    # Along +q1: the bisected radius r(5 N*m) = (5/3) r(3 N*m) (C scales with u_max), to the two
    # bisections' 1e-8 rad each (1e-9 of the default 10 rad bracket): 3e-8 rad. Just inside /
    # outside it the set says so.
    d = np.array([1.0, 0.0, 0.0, 0.0])
    r3, r5 = ray_bound(d, torque_limit=3.0), ray_bound(d, torque_limit=5.0)
    assert abs(r5 - 5.0 / 3.0 * r3) <= 3e-8
    bound = NullControllableSet(torque_limit=3.0)
    assert bound.contains(0.999 * r3 * d) and not bound.contains(1.001 * r3 * d)
