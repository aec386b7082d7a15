"""An upper estimate of any controller's region on a sweep's grid: the null-controllable set of the
upright linearisation under the torque limit.

    python -m acrobot_drake.nmpc.bound [--spec FILE] [--torque-limit NM ...] [--dt S] [--show]

prints, for each grid of the spec, the cells inside the bound, and for each ray set the radius at
which each ray leaves it.

The upright linearisation (public order, x in rad and rad/s) sampled with a zero-order hold at
the control period dt, x_{k+1} = Ad x_k + Bd u_k with |u_k| <= u_max, has two unstable modes
(eigenvalues of A +-6.10 and +-2.24 1/s). In their modal coordinates z = W_u x (W_u the rows of
the inverse eigenvector matrix for the unstable eigenvalues, Lambda = diag of the discrete ones,
b = W_u Bd) a state can be brought to rest only if

    z = -sum_{k>=0} Lambda^-(k+1) b u_k   for some |u_k| <= u_max,

a convex, symmetric set C with support function h(c) = u_max sum_k |c^T Lambda^-(k+1) b|. A grid
cell counts as inside when |c^T z| <= h(c) for all of ``DIRECTIONS`` directions c (an outer
polygon of C: it can only add cells). The stable modes do not restrict anything.

This is a statement about the *linear* model: a bound on what any controller can balance only
as far as the linearisation describes the acrobot over the band (the NMPC's measured region,
docs/nmpc.md, lies inside it and fills 93% of it at 3 N*m). It is not the free-final-time
trajectory-optimisation oracle (nmpc/oracle.py), which answers the nonlinear question per state.
"""

from __future__ import annotations

import argparse

import numpy as np

from acrobot_drake.linearization import discretize, linearize_upright

#: Directions c at which the support function is checked (half circle; C is symmetric).
DIRECTIONS = 720
#: Terms of the series sum_k |c^T Lambda^-(k+1) b|: the slower unstable mode's discrete
#: eigenvalue is e^(2.24 dt) ~ 1.0227 at dt = 0.01 s, so 4000 terms leave a tail below 1e-38.
TERMS = 4000


class NullControllableSet:
    """The null-controllable set C of the upright linearisation's unstable modes (see the module).

    Use::

        bound = NullControllableSet(torque_limit=3.0, dt=0.01)
        bound.contains(x)     # x (4,) or (M, 4), public order -> bool or (M,) bools
    """

    def __init__(self, *, torque_limit: float, dt: float = 0.01):
        """
        Args:
            torque_limit: u_max, N*m (finite, > 0).
            dt: the control period, s, of the zero-order hold.
        """
        if not (np.isfinite(torque_limit) and torque_limit > 0):
            raise ValueError(f"torque_limit must be finite and > 0 N*m, got {torque_limit!r}")
        A, B = linearize_upright()
        eigenvalues, vectors = np.linalg.eig(A)
        unstable = np.flatnonzero(eigenvalues.real > 1e-9)
        if np.any(np.abs(eigenvalues[unstable].imag) > 1e-9):
            raise ValueError("expected real unstable eigenvalues of the upright linearisation")
        self.eigenvalues = eigenvalues[unstable].real  # 1/s
        self.W_u = np.linalg.inv(vectors)[unstable].real  # (2, 4)
        Ad, Bd = discretize(A, B, dt)
        lam_d = np.exp(self.eigenvalues * dt)
        b = self.W_u @ Bd[:, 0]
        k = np.arange(TERMS)[:, None]
        series = b[None, :] * lam_d[None, :] ** -(k + 1.0)  # (TERMS, 2): Lambda^-(k+1) b
        angles = np.pi * np.arange(DIRECTIONS) / DIRECTIONS
        self.c = np.stack([np.cos(angles), np.sin(angles)], axis=1)  # (D, 2)
        self.h = float(torque_limit) * np.abs(series @ self.c.T).sum(axis=0)  # (D,)

    def contains(self, x):
        """Whether the public state(s) x ((4,) or (M, 4)) lie inside C (its outer polygon)."""
        x = np.asarray(x, dtype=float)
        z = x.reshape(-1, 4) @ self.W_u.T  # (M, 2)
        inside = np.all(np.abs(z @ self.c.T) <= self.h[None, :], axis=1)
        return bool(inside[0]) if x.ndim == 1 else inside


def grid_bound(grid, *, torque_limit: float, dt: float = 0.01) -> np.ndarray:
    """(num[1], num[0]) booleans: the cells of a :class:`~acrobot_drake.sweep.spec.GridSlice` inside C."""
    bound = NullControllableSet(torque_limit=torque_limit, dt=dt)
    xs, ys = grid.values()
    states = np.array([grid.point(x, y) for y in ys for x in xs])
    return bound.contains(states).reshape(len(ys), len(xs))


def ray_bound(direction, *, torque_limit: float, dt: float = 0.01, max_radius: float = 10.0) -> float:
    """The radius s at which s * d / |d| leaves C along the ray d (4,), to 1e-9 of max_radius (C is
    convex and contains upright, so the ray meets its edge once)."""
    bound = NullControllableSet(torque_limit=torque_limit, dt=dt)
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    lo, hi = 0.0, float(max_radius)
    while hi - lo > 1e-9 * max_radius:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if bound.contains(mid * d) else (lo, mid)
    return lo


def main(argv=None) -> int:
    from acrobot_drake.sweep.spec import load_spec

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--spec", default=None, help="a sweep spec; default: the default sweep's spec")
    parser.add_argument("--torque-limit", type=float, nargs="+", default=None, help="N*m; default: the spec's")
    parser.add_argument("--dt", type=float, default=0.01, help="control period, s")
    parser.add_argument("--show", action="store_true", help="print each grid's cells (# inside), q1 across")
    args = parser.parse_args(argv)
    spec = load_spec(args.spec)
    limits = args.torque_limit or [v for v in spec.torque_limits if np.isfinite(v)]
    for grid in spec.grids:
        for limit in limits:
            cells = grid_bound(grid, torque_limit=limit, dt=args.dt)
            n = int(cells.sum())
            print(
                f"grid {grid.label} ({grid.num[0]} x {grid.num[1]}, q1 in [{grid.min[0]:g}, {grid.max[0]:g}], "
                f"offset in [{grid.min[1]:g}, {grid.max[1]:g}], shear {grid.shear:g}), {limit:g} N*m: "
                f"{n} / {cells.size} cells inside the linear null-controllable set, area {n * grid.cell_area:.4g}"
            )
            if args.show:
                print("\n".join("".join("#" if v else "." for v in row) for row in cells[::-1]))
    for rays in spec.rays:
        for limit in limits:
            radii = [ray_bound(d, torque_limit=limit, dt=args.dt) for d in rays.unit_directions()]
            print(
                f"rays {rays.name or 'rays'}, {limit:g} N*m: the linear bound's radius per direction "
                f"{[round(r, 4) for r in radii]}, median {np.median(radii):.4f}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
