"""The comparison's report: the text table ``compare`` prints, and the figures' subtitle."""

from __future__ import annotations

import math

import numpy as np

from acrobot_drake.controllers import resolve
from acrobot_drake.paper.reported import REPORTED
from acrobot_drake.results.metrics import SUCCESS_BAND_RAD, SUCCESS_WINDOW_S
from acrobot_drake.state import PUBLIC_STATE_NAMES, PUBLIC_STATE_UNITS


def _instance_summary(name: str, configs: dict) -> str:
    """``name`` and the horizon, weight W when its config has them."""
    _, config = resolve(name, configs)
    shown = [f"{f} {getattr(config, f):g}" for f in ("horizon", "W") if hasattr(config, f)]
    return f"{name} ({', '.join(shown)})" if shown else name


def figure_subtitle(comparison) -> str:
    """A small line of context (scenario, weights, controllers) for every figure."""
    sc = comparison.scenario
    limit = "none" if math.isinf(sc.torque_limit) else f"{sc.torque_limit:g} N·m"
    q = ", ".join(f"{v:g}" for v in np.diag(comparison.design.Q))
    x0 = ", ".join(f"{v:g}" for v in sc.x0)
    text = (
        f"scenario {sc.name}: x0 = [{x0}], dt = {sc.dt:g} s, Spong parameters (paper's Table 1 unavailable)\n"
        f"Q = diag({q}), R = {sc.R:g}, torque limit {limit}; "
        + "; ".join(_instance_summary(name, sc.controller_configs) for name in comparison.trajectories)
    )
    if sc.name != "paper":
        text += f"\n{sc.description}"
    return text


def _balanced_text(metrics: dict) -> str:
    if metrics["success"] is None:
        return f"undefined (run < {SUCCESS_WINDOW_S:g} s)"
    stopped, reason = metrics.get("stopped_at_s"), metrics.get("stop_reason")
    if metrics["success"]:
        return "yes" if stopped is None else f"yes ({reason} at {stopped:.2f} s)"
    return "NO" if stopped is None else f"NO, {reason} at {stopped:.2f} s"


def _fmt(value) -> str:
    if value is None:
        return "not settled"
    if isinstance(value, float):
        return f"{value:.3g}"
    return str(value)


def _mode_change_text(value) -> str:
    """A mode-change time (s) to 2 decimals, ``never`` for None, ``-`` for a controller without modes."""
    if value == "-":
        return value
    return "never" if value is None else f"{value:.2f}"


def format_report(comparison) -> str:
    """The comparison table, next to the paper's reported numbers, as text."""
    sc, design = comparison.scenario, comparison.design
    names = list(comparison.metrics)
    lines = []
    limit = "none" if math.isinf(sc.torque_limit) else f"{sc.torque_limit:g} N*m"
    lines.append(f"Scenario {sc.name!r}: x0 = {list(sc.x0)}, dt = {sc.dt:g} s, {sc.duration:g} s simulated")
    lines.append(f"  {sc.description}")
    lines.append(
        "Plant: Spong acrobot parameters from models/acrobot.urdf (the paper's Table 1 is "
        "unavailable), frictionless, continuous-time, elbow torque held over each period."
    )
    lines.append(
        f"Weights: Q = diag{tuple(float(v) for v in np.diag(design.Q))} (public order q1, q1dot, q2, q2dot), "
        f"R = {sc.R:g}; torque limit {limit}."
    )
    for name in names:
        kind, config = resolve(name, sc.controller_configs)
        lines.append(f"  {name}: {kind.describe(config, design=design, scenario=sc)}")
    lines.append("")
    header = ["quantity", "paper MPC", "paper LQR", *names]
    rows = [header]
    for q in REPORTED:
        row = [f"{q.label} ({q.unit})", _fmt(q.mpc), _fmt(q.lqr)]
        row += [_fmt(comparison.metrics[n][q.metric][q.state]) for n in names]
        rows.append(row)
    rows.append(["max |u| (N*m)", "-", "-", *[_fmt(comparison.metrics[n]["max_abs_u"]) for n in names]])
    rows.append(["cost sum x'Qx + R u^2", "-", "-", *[_fmt(comparison.metrics[n]["cost"]) for n in names]])
    rows.append(["||x(T)||", "-", "-", *[_fmt(comparison.metrics[n]["final_state_norm"]) for n in names]])
    rows.append(["fallbacks", "-", "-", *[str(comparison.metrics[n]["fallbacks"]) for n in names]])
    rows.append(
        [
            "steps at torque limit (%)",
            "-",
            "-",
            *[f"{100 * comparison.metrics[n]['torque_limit_fraction']:.1f}" for n in names],
        ]
    )
    rows.append(
        [
            f"balanced (|q| <= {SUCCESS_BAND_RAD:g} rad, last {SUCCESS_WINDOW_S:g} s)",
            "-",
            "-",
            *[_balanced_text(comparison.metrics[n]) for n in names],
        ]
    )
    if any("first_mode_change_s" in comparison.metrics[n] for n in names):
        # A controller with modes (swingup: its swing-up time, the first entry into the hand-off set).
        rows.append(
            [
                "first mode change (s)",
                "-",
                "-",
                *[_mode_change_text(comparison.metrics[n].get("first_mode_change_s", "-")) for n in names],
            ]
        )
        rows.append(["mode changes", "-", "-", *[str(comparison.metrics[n].get("mode_changes", "-")) for n in names]])
    if any("estimation_rms" in comparison.metrics[n] for n in names):
        for state, unit in zip(PUBLIC_STATE_NAMES, PUBLIC_STATE_UNITS, strict=True):
            rows.append(
                [
                    f"RMS {state} - estimate ({unit})",
                    "-",
                    "-",
                    *[_fmt(comparison.metrics[n].get("estimation_rms", {}).get(state, "-")) for n in names],
                ]
            )
    for stat in ("median", "p99"):
        rows.append(
            [
                f"solve time {stat} (ms)",
                "-",
                "-",
                *[
                    _fmt(comparison.metrics[n]["solve_time_ms"][stat])
                    if "solve_time_ms" in comparison.metrics[n]
                    else "-"
                    for n in names
                ],
            ]
        )
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    for j, r in enumerate(rows):
        lines.append("  ".join(cell.ljust(widths[i]) if i == 0 else cell.rjust(widths[i]) for i, cell in enumerate(r)))
        if j == 0:
            lines.append("  ".join("-" * w for w in widths))
    lines.append("")
    lines.append(
        "Settling = time after which the signal stays within 2% of its peak |value|; the paper's "
        "numbers come from other (unknown) parameters and weights: compare orderings, not values."
    )
    return "\n".join(lines)
