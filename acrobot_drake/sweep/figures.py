"""The sweep's figures, from its rows and spec (matplotlib, Agg backend).

- ``roa-<slice>-<limit>Nm.png``: one panel per controller on a 2-D slice; the
  success region coloured by the run's cost (log scale), cells that fell in
  light grey, cells that ran away in dark grey; with a certificate (P, rho),
  the slice of the ellipsoid x^T P x <= rho drawn over it.
- ``diff-<slice>-<limit>Nm-<controller>-vs-lqr.png``: where only one of the two
  balances.
- ``radius-vs-limit-<rays>.png``: the balanced radius along rays against the
  torque limit, per controller (median over rays, and the range).
- ``robustness-<axis>-<limit>Nm.png``: success probability against the axis's
  values with 95% Wilson intervals, per controller.

With ``oracle`` (the columns of a ``python -m acrobot_drake.nmpc.oracle`` file,
:func:`acrobot_drake.nmpc.oracle.oracle_columns`), the ROA panels mark the cells
the oracle reached (black dots) and its radius along rays in the slice's plane
(a black line), and the radius figure adds the oracle's radii (black, dashed);
rows are matched to cells and rays by their x0 and direction, not by index.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap, LogNorm  # noqa: E402

from acrobot_drake.state import PUBLIC_STATE_UNITS  # noqa: E402
from acrobot_drake.sweep.spec import STATE_AXES, GridSlice, SweepSpec  # noqa: E402
from acrobot_drake.sweep.summary import REFERENCE, columns, grid_masks, grid_values, ray_radii, wilson  # noqa: E402


def _safe(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in text)


def _limit_name(limit: float) -> str:
    return "nolimit" if math.isinf(limit) else f"{limit:g}Nm"


def _limit_label(limit: float) -> str:
    return "none" if math.isinf(limit) else f"{limit:g} N·m"


def _axis_label(name: str) -> str:
    return f"{name} ({PUBLIC_STATE_UNITS[STATE_AXES.index(name)]})"


def cell_corners(grid: GridSlice) -> tuple[np.ndarray, np.ndarray]:
    """(num[0]+1, num[1]+1) corner coordinates of the grid's cells in the (a, b) plane."""
    edges = []
    for k in range(2):
        v = np.linspace(grid.min[k], grid.max[k], grid.num[k])
        h = v[1] - v[0]
        edges.append(np.concatenate([v - h / 2, [v[-1] + h / 2]]))
    X, Y = np.meshgrid(edges[0], edges[1], indexing="ij")
    return X, Y + grid.shear * X


def ellipse_slice(P: np.ndarray, rho: float, grid: GridSlice, num: int = 200) -> np.ndarray | None:
    """The boundary of {x : x^T P x <= rho} on the grid's plane, (num, 2) in (a, b), or None.

    The plane is x = at + s e_a + t e_b; on it V is a quadratic in (s, t),
    an ellipse (P positive definite) with centre -P2^-1 c and level
    rho - at^T P at + c^T P2^-1 c, where P2 is P's (a, b) block and c = P[(a, b), :] at.
    """
    P = np.asarray(P, dtype=float)
    a, b = (STATE_AXES.index(name) for name in grid.axes)
    at = np.asarray(grid.at, dtype=float).copy()
    at[[a, b]] = 0.0
    idx = [a, b]
    P2 = P[np.ix_(idx, idx)]
    c = P[idx, :] @ at
    centre = -np.linalg.solve(P2, c)
    level = float(rho) - float(at @ P @ at) + float(c @ np.linalg.solve(P2, c))
    if not level > 0:
        return None
    w, V = np.linalg.eigh(P2)
    angle = np.linspace(0.0, 2.0 * np.pi, num)
    circle = np.stack([np.cos(angle), np.sin(angle)])
    return (centre[:, None] + V @ (np.sqrt(level / w)[:, None] * circle)).T


def _draw_certificate(ax, certificate, grid) -> None:
    if certificate is None:
        return
    boundary = ellipse_slice(certificate[0], certificate[1], grid)
    if boundary is not None:
        ax.plot(boundary[:, 0], boundary[:, 1], color="tab:red", lw=1.2, label="certified set (SOS)")
        ax.legend(loc="upper right", fontsize=7)


def oracle_grid(oracle, grid: GridSlice, limit: float) -> np.ndarray | None:
    """(num[0], num[1]) codes of the oracle's verdict per cell: 1 reached, 0 not found, -1 no row; None if none."""
    if not oracle:
        return None
    sel = (oracle["section"] == "grid") & (oracle["torque_limit"] == limit)
    if not sel.any():
        return None
    x0 = np.stack([oracle[f"x0_{n}"][sel] for n in STATE_AXES], axis=1)
    reached = oracle["reached"][sel].astype(bool)
    codes = np.full(tuple(grid.num), -1)
    va, vb = grid.values()
    for i, x in enumerate(va):
        for j, y in enumerate(vb):
            hit = np.all(np.abs(x0 - np.asarray(grid.point(x, y))) <= 1e-9, axis=1)
            if hit.any():
                codes[i, j] = int(reached[hit][-1])
    return codes if (codes >= 0).any() else None


def oracle_ray_radii(oracle, directions: np.ndarray, limit: float) -> np.ndarray | None:
    """Per unit direction (M, 4): the oracle's largest reached radius (0 if none reached, nan if no row)."""
    if not oracle:
        return None
    sel = (oracle["section"] == "ray") & (oracle["torque_limit"] == limit)
    if not sel.any():
        return None
    d = np.stack([oracle[f"dir_{n}"][sel] for n in STATE_AXES], axis=1)
    rs, ok = oracle["radius"][sel], oracle["reached"][sel].astype(bool)
    out = np.full(len(directions), np.nan)
    for k, direction in enumerate(directions):
        mine = np.all(np.abs(d - direction) <= 1e-9, axis=1)
        if mine.any():
            out[k] = float(rs[mine & ok].max()) if (mine & ok).any() else 0.0
    return None if np.all(np.isnan(out)) else out


def _draw_oracle(ax, oracle, spec: SweepSpec, grid: GridSlice, limit: float) -> None:
    if not oracle:
        return
    codes = oracle_grid(oracle, grid, limit)
    if codes is not None:
        va, vb = grid.values()
        A, B = np.meshgrid(va, vb, indexing="ij")
        B = B + grid.shear * A
        ax.plot(A[codes == 1], B[codes == 1], "k.", ms=3, label=f"oracle reached ({int((codes == 1).sum())})")
    a, b = (STATE_AXES.index(name) for name in grid.axes)
    others = [k for k in range(4) if k not in (a, b)]
    for rays in spec.rays:
        dirs = rays.unit_directions()
        radii = oracle_ray_radii(oracle, dirs, limit)
        if radii is None:
            continue
        # Rays in the slice's plane (the other coordinates 0, as the slice's at).
        planar = [k for k in range(len(dirs)) if np.all(dirs[k, others] == 0) and np.isfinite(radii[k])]
        if not planar or any(grid.at[k] != 0 for k in others):
            continue
        ends = np.array([radii[k] * dirs[k, [a, b]] for k in planar])
        order = np.argsort(np.arctan2(ends[:, 1], ends[:, 0]))
        ends = np.vstack([ends[order], ends[order][:1]])
        ax.plot(ends[:, 0], ends[:, 1], "k-", lw=0.9, label="oracle radius along rays")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper right", fontsize=7)


def roa_figure(table, spec: SweepSpec, g: int, limit: float, path: Path, certificate=None, oracle=None) -> Path | None:
    """Heat maps per controller on grid g at one limit; None if no rows."""
    cols = columns(table)
    grid = spec.grids[g]
    panels = [(c, grid_masks(cols, spec, g, limit, c)) for c in spec.controllers]
    panels = [(c, codes) for c, codes in panels if codes is not None]
    if not panels:
        return None
    X, Y = cell_corners(grid)
    costs = [grid_values(cols, spec, g, limit, c, "cost")[codes == 0] for c, codes in panels]
    positive = np.concatenate([v[v > 0] for v in costs]) if costs else np.array([])
    norm = (
        LogNorm(vmin=positive.min(), vmax=positive.max()) if positive.size and positive.max() > positive.min() else None
    )
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels) + 0.8, 4.4), squeeze=False, sharey=True)
    fell = ListedColormap(["#d9d9d9", "#5a5a5a"])
    mesh = None
    for ax, (controller, codes) in zip(axes[0], panels, strict=True):
        failed = np.ma.masked_where(codes == 0, np.where(codes == 2, 1, 0))
        ax.pcolormesh(X, Y, failed, cmap=fell, vmin=0, vmax=1, shading="flat")
        cost = np.ma.masked_where(codes != 0, grid_values(cols, spec, g, limit, controller, "cost"))
        if norm is not None:
            cost = np.ma.masked_where(codes != 0, np.maximum(cost.filled(np.nan), norm.vmin))  # cost 0 at x0 = 0
        mesh = ax.pcolormesh(X, Y, cost, cmap="viridis", norm=norm, shading="flat")
        k = int((codes == 0).sum())
        ax.set_title(f"{controller}: {k}/{codes.size} cells balance", fontsize=10)
        ax.set_xlabel(_axis_label(grid.axes[0]))
        _draw_certificate(ax, certificate, grid)
        _draw_oracle(ax, oracle, spec, grid, limit)
    axes[0][0].set_ylabel(_axis_label(grid.axes[1]))
    if mesh is not None and norm is not None:
        fig.colorbar(mesh, ax=axes[0].tolist(), label="cost of the balanced run (log)", shrink=0.85)
    others = [STATE_AXES[k] for k in range(4) if STATE_AXES[k] not in grid.axes]
    held = ", ".join(f"{n} = {grid.at[STATE_AXES.index(n)]:g}" for n in others)
    fig.suptitle(
        f"{spec.name}: slice {grid.label} ({held}), torque limit {_limit_label(limit)}, {spec.duration:g} s runs\n"
        "coloured: balanced; light grey: fell; dark grey: ran away",
        fontsize=9,
        y=1.04,
    )
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def diff_figure(table, spec: SweepSpec, g: int, limit: float, controller: str, path: Path, certificate=None):
    """Where only ``controller`` or only lqr balances on grid g; None without both."""
    cols = columns(table)
    grid = spec.grids[g]
    mine, ref = grid_masks(cols, spec, g, limit, controller), grid_masks(cols, spec, g, limit, REFERENCE)
    if mine is None or ref is None:
        return None
    a, b = mine == 0, ref == 0
    code = np.where(a & b, 1, np.where(a & ~b, 2, np.where(~a & b, 3, 0)))
    X, Y = cell_corners(grid)
    colours = ["#f0f0f0", "#9ecae1", "#d95f02", "#7570b3"]
    fig, ax = plt.subplots(figsize=(5.6, 4.6))
    ax.pcolormesh(X, Y, code, cmap=ListedColormap(colours), vmin=-0.5, vmax=3.5, shading="flat")
    labels = ["neither", "both", f"only {controller}", f"only {REFERENCE}"]
    counts = [int((code == k).sum()) for k in range(4)]
    handles = [plt.Rectangle((0, 0), 1, 1, color=colours[k]) for k in range(4)]
    ax.legend(handles, [f"{labels[k]}: {counts[k]}" for k in range(4)], loc="lower left", fontsize=8)
    ax.set_xlabel(_axis_label(grid.axes[0]))
    ax.set_ylabel(_axis_label(grid.axes[1]))
    _draw_certificate(ax, certificate, grid)
    ax.set_title(f"{controller} against {REFERENCE}: slice {grid.label}, limit {_limit_label(limit)}", fontsize=10)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def radius_figure(table, spec: SweepSpec, r: int, path: Path, oracle=None) -> Path:
    """Radius along the rays of set r against the torque limit, per controller."""
    cols = columns(table)
    limits = list(spec.torque_limits)
    finite = [v for v in limits if math.isfinite(v)]
    inf_at = (max(finite) * 1.25 if finite else 1.0) if any(math.isinf(v) for v in limits) else None
    xs = [v if math.isfinite(v) else inf_at for v in limits]
    order = np.argsort(xs)
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for controller in spec.controllers:
        radii = np.array([ray_radii(cols, spec, r, v, controller)["radius"] for v in limits])  # (L, rays)
        x = np.asarray(xs)[order]
        med, lo, hi = (np.median(radii, axis=1)[order], radii.min(axis=1)[order], radii.max(axis=1)[order])
        line = ax.plot(x, med, marker="o", lw=2, label=f"{controller}: median of {radii.shape[1]} rays")[0]
        ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.12)
        for ray in radii[order].T:  # each ray, thin
            ax.plot(x, ray, color=line.get_color(), lw=0.7, alpha=0.45, marker=".", ms=3)
    dirs = spec.rays[r].unit_directions()
    found = [(x, oracle_ray_radii(oracle, dirs, v)) for x, v in zip(xs, limits, strict=True)]
    found = sorted((x, rr) for x, rr in found if rr is not None)
    if found:
        x = np.array([x for x, _ in found])
        radii = np.array([rr for _, rr in found])  # (L, rays), nan where the oracle has no row
        label = f"oracle: median of {int(np.isfinite(radii).sum(axis=1).max())} rays"
        ax.plot(x, np.nanmedian(radii, axis=1), "k--", marker="*", ms=8, lw=1.5, label=label)
        for ray in radii.T:
            ax.plot(x, ray, "k", lw=0.5, alpha=0.35, ls="--", marker=".", ms=3)
    ticks = [f"{v:g}" if math.isfinite(v) else "none" for v in np.asarray(limits)[order]]
    ax.set_xticks(np.asarray(xs)[order], ticks)
    ax.set_xlabel("torque limit (N·m)")
    ax.set_ylabel("balanced radius |x0| (mixed rad, rad/s)")
    rays = spec.rays[r]
    resolution = (
        f"bisection to {rays.max_radius / 2**rays.bisection_steps:.3g}" if rays.method == "bisection" else "radius grid"
    )
    ax.set_title(
        f"{spec.name}: balanced radius along rays ({rays.name or f'rays{r}'}, {resolution})\n"
        "thick: median over rays; thin: each ray; shaded: min–max",
        fontsize=9,
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def robustness_figure(table, spec: SweepSpec, a: int, limit: float, path: Path) -> Path:
    """Success probability against robustness axis a, 95% Wilson intervals."""
    cols = columns(table)
    axis = spec.robustness[a]
    values = np.asarray(axis.values, dtype=float)
    fig, ax = plt.subplots(figsize=(6, 4.2))
    spread = 0.01 * (values.max() - values.min() if values.size > 1 else 1.0)
    for n_c, controller in enumerate(spec.controllers):
        sel = (cols["section"] == "robustness") & (cols["group"] == a) & (cols["torque_limit"] == limit)
        sel &= cols["controller"] == controller
        p, lo, hi = [], [], []
        for i in range(len(values)):
            mine = sel & (cols["i"] == i)
            n, k = int(mine.sum()), int(cols["balanced"][mine].astype(bool).sum())
            ci = wilson(k, n)
            p.append(k / n if n else np.nan)
            lo.append(ci[0])
            hi.append(ci[1])
        p, lo, hi = np.asarray(p), np.asarray(lo), np.asarray(hi)
        x = values + (n_c - (len(spec.controllers) - 1) / 2) * spread
        ax.errorbar(
            x, p, yerr=[np.maximum(0.0, p - lo), np.maximum(0.0, hi - p)], marker="o", capsize=3, label=controller
        )
    ax.set_ylim(-0.03, 1.03)
    ax.set_xlabel(axis.field)
    ax.set_ylabel("P(balanced), 95% Wilson interval")
    n_states = len(axis.states())
    ax.set_title(
        f"{spec.name}: {axis.name or axis.field}, limit {_limit_label(limit)}, {n_states} initial states per value",
        fontsize=9,
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def write_figures(table, spec: SweepSpec, out_dir: Path, certificate=None, oracle=None) -> list[Path]:
    """Every figure the spec's axes allow, into ``out_dir``.

    Args:
        certificate: None, or (P (4, 4) public order, rho): the certified set
            x^T P x <= rho (e.g. from ``acrobot_drake.roa.certificate``), drawn
            on every slice.
        oracle: None, or an oracle file's columns, drawn over the ROA and radius figures.
    """
    out_dir = Path(out_dir)
    paths: list[Path] = []
    for g, grid in enumerate(spec.grids):
        for limit in spec.torque_limits:
            stem = f"{_safe(grid.label)}-{_limit_name(limit)}"
            p = roa_figure(table, spec, g, limit, out_dir / f"roa-{stem}.png", certificate, oracle)
            if p is not None:
                paths.append(p)
            for controller in spec.controllers:
                if controller == REFERENCE:
                    continue
                path = out_dir / f"diff-{stem}-{_safe(controller)}-vs-{REFERENCE}.png"
                p = diff_figure(table, spec, g, limit, controller, path, certificate)
                if p is not None:
                    paths.append(p)
    for r, rays in enumerate(spec.rays):
        name = f"radius-vs-limit-{_safe(rays.name or f'rays{r}')}.png"
        paths.append(radius_figure(table, spec, r, out_dir / name, oracle))
    for a, axis in enumerate(spec.robustness):
        for limit in spec.torque_limits:
            name = f"robustness-{_safe(axis.name or axis.field)}-{_limit_name(limit)}.png"
            paths.append(robustness_figure(table, spec, a, limit, out_dir / name))
    return paths
