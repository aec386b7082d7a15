"""What a sweep's rows say: ROA areas, sampled volumes, ray radii, success rates.

Everything is computed from ``runs.parquet`` (a pyarrow Table) and the spec
alone. Success means the row's ``balanced`` (the metrics' criterion: |q1|, |q2|
<= 0.1 rad over the last second).

- Grid slices: the ROA area on the slice is (balanced cells) x (cell area); its
  95% interval is the Wilson score interval of the balanced share, scaled by
  the grid's area. A grid is not a random sample: read the interval as a guide;
  the grid's own error is the boundary's resolution, one cell.
- Random samples: the sampled volume share, Wilson 95% interval, times the box's
  volume.
- Rays: the largest radius that balanced on each ray (bisection: known to
  max_radius / 2**steps; radius grid: the largest radius below the first
  failure, and how many radii beyond it balanced again: a monotonicity check).
- Robustness axes: the success probability per value, Wilson 95% interval.

Ratios are to clipped LQR (controller ``lqr``) at the same torque limit.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pyarrow as pa

from acrobot_drake.sweep.adapter import OUTCOMES
from acrobot_drake.sweep.spec import SweepSpec

#: z of a two-sided 95% interval.
Z95 = 1.959963984540054
REFERENCE = "lqr"


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial share k / n (0, 1 for n = 0)."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    denominator = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z / denominator * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    # At k = 0 (k = n) the bound is 0 (1) exactly; rounding would leave 3e-17 and put p outside.
    low = 0.0 if k == 0 else max(0.0, centre - half)
    high = 1.0 if k == n else min(1.0, centre + half)
    return low, high


def columns(table: pa.Table) -> dict[str, np.ndarray]:
    """The table as numpy arrays, one per column."""
    return {name: np.asarray(table.column(name).to_numpy(zero_copy_only=False)) for name in table.column_names}


def limit_text(limit: float) -> str:
    return "none" if math.isinf(limit) else f"{limit:g}"


def _ratio(value: float, reference: float | None) -> float | None:
    if reference is None or reference == 0:
        return None
    return value / reference


def grid_masks(cols: dict, spec: SweepSpec, g: int, limit: float, controller: str) -> np.ndarray | None:
    """(num[0], num[1]) outcome index (into OUTCOMES) per cell, or None if the grid has no rows for it."""
    grid = spec.grids[g]
    sel = (cols["section"] == "grid") & (cols["group"] == g) & (cols["torque_limit"] == limit)
    sel &= cols["controller"] == controller
    if not sel.any():
        return None
    codes = np.full(tuple(grid.num), -1, dtype=int)
    index = {name: k for k, name in enumerate(OUTCOMES)}
    for i, j, outcome in zip(cols["i"][sel], cols["j"][sel], cols["outcome"][sel], strict=True):
        codes[i, j] = index[outcome]
    return codes


def grid_values(cols: dict, spec: SweepSpec, g: int, limit: float, controller: str, column: str) -> np.ndarray:
    grid = spec.grids[g]
    sel = (cols["section"] == "grid") & (cols["group"] == g) & (cols["torque_limit"] == limit)
    sel &= cols["controller"] == controller
    values = np.full(tuple(grid.num), np.nan)
    values[cols["i"][sel], cols["j"][sel]] = cols[column][sel].astype(float)
    return values


def ray_radii(cols: dict, spec: SweepSpec, r: int, limit: float, controller: str) -> dict:
    """Per ray of set r: radius, the bracket's upper end, monotonicity violations."""
    rays = spec.rays[r]
    sel = (cols["section"] == "ray") & (cols["group"] == r) & (cols["torque_limit"] == limit)
    sel &= cols["controller"] == controller
    n = len(rays.unit_directions())
    radius, upper, violations = np.zeros(n), np.full(n, np.inf), np.zeros(n, dtype=int)
    for i in range(n):
        mine = sel & (cols["i"] == i)
        rs, ok = cols["radius"][mine], cols["balanced"][mine].astype(bool)
        if rays.method == "bisection":
            radius[i] = float(rs[ok].max()) if ok.any() else 0.0
            upper[i] = float(rs[~ok].min()) if (~ok).any() else float(rays.max_radius)
        else:
            order = np.argsort(rs)
            rs, ok = rs[order], ok[order]
            first_fail = int(np.argmin(ok)) if (~ok).any() else len(ok)
            radius[i] = float(rs[first_fail - 1]) if first_fail > 0 else 0.0
            upper[i] = float(rs[first_fail]) if first_fail < len(ok) else math.inf
            violations[i] = int(ok[first_fail:].sum())
    return {"radius": radius, "upper": upper, "violations": violations}


def summarise(table: pa.Table, spec: SweepSpec) -> dict:
    """The summary as JSON-ready data (see the module docstring)."""
    cols = columns(table)
    summary: dict = {
        "sweep": spec.name,
        "description": spec.description,
        "runs": int(table.num_rows),
        "outcomes": {name: int(np.count_nonzero(cols["outcome"] == name)) for name in OUTCOMES}
        if table.num_rows
        else {},
        "grids": [],
        "rays": [],
        "samples": [],
        "robustness": [],
    }
    for g, grid in enumerate(spec.grids):
        for limit in spec.torque_limits:
            reference = None
            ref_codes = grid_masks(cols, spec, g, limit, REFERENCE) if REFERENCE in spec.controllers else None
            entries = []
            for controller in spec.controllers:
                codes = grid_masks(cols, spec, g, limit, controller)
                if codes is None:
                    continue
                ok = codes == 0
                n, k = int(codes.size), int(ok.sum())
                lo, hi = wilson(k, n)
                entry = {
                    "grid": grid.label,
                    "axes": list(grid.axes),
                    "shear": float(grid.shear),
                    "torque_limit": limit_text(limit),
                    "controller": controller,
                    "cells": n,
                    "balanced": k,
                    "ran_away": int((codes == 2).sum()),
                    "share": k / n,
                    "share_95": [lo, hi],
                    "area": k * grid.cell_area,
                    "area_95": [lo * n * grid.cell_area, hi * n * grid.cell_area],
                    "grid_area": n * grid.cell_area,
                }
                if ref_codes is not None:
                    ref_ok = ref_codes == 0
                    entry["only_this"] = int((ok & ~ref_ok).sum())
                    entry["only_lqr"] = int((ref_ok & ~ok).sum())
                if controller == REFERENCE:
                    reference = entry["area"]
                entries.append(entry)
            for entry in entries:
                entry["ratio_to_lqr"] = _ratio(entry["area"], reference)
            summary["grids"].extend(entries)
    for r, rays in enumerate(spec.rays):
        for limit in spec.torque_limits:
            per = {c: ray_radii(cols, spec, r, limit, c) for c in spec.controllers}
            for controller, radii in per.items():
                entry = {
                    "rays": rays.name or f"rays{r}",
                    "torque_limit": limit_text(limit),
                    "controller": controller,
                    "method": rays.method,
                    "directions": rays.unit_directions().tolist(),
                    "radius": radii["radius"].tolist(),
                    "upper": [None if math.isinf(v) else v for v in radii["upper"].tolist()],
                    "median_radius": float(np.median(radii["radius"])),
                    "monotonicity_violations": int(radii["violations"].sum()),
                }
                if REFERENCE in per:
                    ref = per[REFERENCE]["radius"]
                    ratios = [a / b for a, b in zip(radii["radius"], ref, strict=True) if b > 0]
                    entry["median_ratio_to_lqr"] = float(np.median(ratios)) if ratios else None
                summary["rays"].append(entry)
    for s, samples in enumerate(spec.samples):
        for limit in spec.torque_limits:
            entries, reference = [], None
            for controller in spec.controllers:
                sel = (cols["section"] == "sample") & (cols["group"] == s) & (cols["torque_limit"] == limit)
                sel &= cols["controller"] == controller
                n, k = int(sel.sum()), int(cols["balanced"][sel].astype(bool).sum())
                lo, hi = wilson(k, n)
                entry = {
                    "samples": samples.name or f"samples{s}",
                    "torque_limit": limit_text(limit),
                    "controller": controller,
                    "n": n,
                    "balanced": k,
                    "share": k / n if n else None,
                    "share_95": [lo, hi],
                    "volume": (k / n if n else 0.0) * samples.volume,
                    "volume_95": [lo * samples.volume, hi * samples.volume],
                    "box_volume": samples.volume,
                }
                if controller == REFERENCE:
                    reference = entry["volume"]
                entries.append(entry)
            for entry in entries:
                entry["ratio_to_lqr"] = _ratio(entry["volume"], reference)
            summary["samples"].extend(entries)
    for a, axis in enumerate(spec.robustness):
        for limit in spec.torque_limits:
            for controller in spec.controllers:
                sel = (cols["section"] == "robustness") & (cols["group"] == a) & (cols["torque_limit"] == limit)
                sel &= cols["controller"] == controller
                ns, ks, ps, cis = [], [], [], []
                for i in range(len(axis.values)):
                    mine = sel & (cols["i"] == i)
                    n, k = int(mine.sum()), int(cols["balanced"][mine].astype(bool).sum())
                    ns.append(n)
                    ks.append(k)
                    ps.append(k / n if n else None)
                    cis.append(list(wilson(k, n)))
                summary["robustness"].append(
                    {
                        "axis": axis.name or axis.field,
                        "field": axis.field,
                        "torque_limit": limit_text(limit),
                        "controller": controller,
                        "values": [float(v) for v in axis.values],
                        "n": ns,
                        "balanced": ks,
                        "p": ps,
                        "p_95": cis,
                    }
                )
    return summary


def timing(table: pa.Table, *, wall_s: float | None = None, workers: int | None = None) -> dict:
    """Measured run times (not deterministic): median wall and CPU per run by
    controller and outcome, and the engine's overhead when ``wall_s`` of the
    whole sweep and its ``workers`` are given (all runs computed by that call)."""
    cols = columns(table)
    out: dict = {"per_run": []}
    for controller in sorted(set(cols["controller"].tolist())):
        for outcome in OUTCOMES:
            sel = (cols["controller"] == controller) & (cols["outcome"] == outcome)
            if sel.any():
                out["per_run"].append(
                    {
                        "controller": controller,
                        "outcome": outcome,
                        "runs": int(sel.sum()),
                        "median_wall_s": float(np.median(cols["run_wall_s"][sel])),
                        "median_cpu_s": float(np.median(cols["run_cpu_s"][sel])),
                    }
                )
    if wall_s is not None and workers:
        busy = float(cols["run_wall_s"].sum()) / workers
        out["sweep_wall_s"] = wall_s
        out["sum_of_run_wall_s_per_worker"] = busy
        out["engine_overhead"] = wall_s / busy - 1.0 if busy > 0 else None
    return out


def summary_json(summary: dict) -> str:
    return json.dumps(summary, indent=2, allow_nan=False) + "\n"


def _interval(pair) -> str:
    return f"[{pair[0]:.4g}, {pair[1]:.4g}]"


def _maybe(value, fmt="{:.3g}") -> str:
    return "–" if value is None else fmt.format(value)


def summary_markdown(summary: dict) -> str:
    """The summary as markdown tables."""
    lines = [f"# Sweep `{summary['sweep']}`", "", summary["description"], ""]
    outcomes = ", ".join(f"{v} {k}" for k, v in summary["outcomes"].items())
    lines += [f"{summary['runs']} runs: {outcomes}.", ""]
    if summary["grids"]:
        lines += [
            "## ROA area on 2-D slices",
            "",
            "Area = balanced cells x cell area (rad² for an angle pair); 95% interval: Wilson on the balanced share,"
            " a guide only (a grid is not a random sample; its own error is one cell along the boundary).",
            "",
            "| slice | limit (N·m) | controller | balanced / cells | area | 95% interval | ratio to lqr |"
            " only this | only lqr |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for e in summary["grids"]:
            lines.append(
                f"| {e['grid']} | {e['torque_limit']} | {e['controller']} | {e['balanced']} / {e['cells']} "
                f"| {e['area']:.4g} | {_interval(e['area_95'])} | {_maybe(e['ratio_to_lqr'])} "
                f"| {e.get('only_this', '–')} | {e.get('only_lqr', '–')} |"
            )
        lines.append("")
    if summary["samples"]:
        lines += [
            "## Sampled volume share (uniform random initial states)",
            "",
            "| samples | limit (N·m) | controller | balanced / n | share | 95% interval (Wilson) | volume "
            "| ratio to lqr |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for e in summary["samples"]:
            lines.append(
                f"| {e['samples']} | {e['torque_limit']} | {e['controller']} | {e['balanced']} / {e['n']} "
                f"| {_maybe(e['share'])} | {_interval(e['share_95'])} | {e['volume']:.4g} "
                f"| {_maybe(e['ratio_to_lqr'])} |"
            )
        lines.append("")
    if summary["rays"]:
        lines += [
            "## Radius along rays from upright",
            "",
            "| rays | limit (N·m) | controller | method | median radius | median ratio to lqr "
            "| monotonicity violations |",
            "|---|---|---|---|---|---|---|",
        ]
        for e in summary["rays"]:
            lines.append(
                f"| {e['rays']} | {e['torque_limit']} | {e['controller']} | {e['method']} | {e['median_radius']:.4g} "
                f"| {_maybe(e.get('median_ratio_to_lqr'))} | {e['monotonicity_violations']} |"
            )
        lines.append("")
    if summary["robustness"]:
        lines += ["## Success probability along robustness axes", ""]
        lines += ["| axis | limit (N·m) | controller | value | balanced / n | p | 95% interval (Wilson) |"]
        lines += ["|---|---|---|---|---|---|---|"]
        for e in summary["robustness"]:
            for v, n, k, p, ci in zip(e["values"], e["n"], e["balanced"], e["p"], e["p_95"], strict=True):
                lines.append(
                    f"| {e['axis']} | {e['torque_limit']} | {e['controller']} | {v:g} | {k} / {n} "
                    f"| {_maybe(p)} | {_interval(ci)} |"
                )
        lines.append("")
    return "\n".join(lines)
