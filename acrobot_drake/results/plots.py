"""Figures in the spirit of the paper's Figs. 2-5, plus the torque.

Each figure plots one signal against time, one curve per controller, from the
logged trajectories only; where a Kalman filter ran, the estimate x̂ the
controller used is drawn beside the true state, thin and dotted in the same colour.
Where the motor has a torque limit, the torque figure shows |u| <= limit as a
band, and every figure shades, in each controller's colour, the control periods
in which that controller's torque sat on the limit (:func:`saturated_intervals`,
the criterion of ``torque_limit_fraction`` in the metrics).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")  # files only; no display is needed or assumed.
import matplotlib.pyplot as plt  # noqa: E402

from acrobot_drake.controllers import style_of  # noqa: E402
from acrobot_drake.loop import Trajectory  # noqa: E402
from acrobot_drake.state import ANGLE_INDICES, PUBLIC_STATE_NAMES, PUBLIC_STATE_UNITS  # noqa: E402

_TITLES = {
    "q1": "Angle of link 1 from upright, q1 (paper Fig. 2)",
    "q1dot": "Angular velocity of link 1, q1dot (paper Fig. 3)",
    "q2": "Elbow angle, q2 (paper Fig. 4)",
    "q2dot": "Elbow angular velocity, q2dot (paper Fig. 5)",
    "u": "Elbow torque u (held over each control period)",
}
_SYMBOLS = {"q1": "q1", "q1dot": "q̇1", "q2": "q2", "q2dot": "q̇2", "u": "u"}


def controller_colour(name: str, index: int = 0) -> tuple[float, float, float]:
    """The RGB colour (each in [0, 1]) of a controller instance, the same in
    every figure and viewer: its kind's colour for a kind's default instance,
    else tab10's colour number ``index`` (its place in the run)."""
    return tuple(float(c) for c in matplotlib.colors.to_rgb(style_of(name, index)["color"]))


#: The file names :func:`write_figures` produces.
FIGURE_FILES: tuple[str, ...] = tuple(f"{name}.png" for name in (*PUBLIC_STATE_NAMES, "u"))


#: |u| at or above this fraction of the limit counts as saturated (as in the metrics).
SATURATION_FRACTION: float = 1.0 - 1e-6


def saturated_intervals(t: np.ndarray, u: np.ndarray, torque_limit: float) -> list[tuple[float, float]]:
    """The time intervals [start, end) (s) over which the held torque sits on the limit.

    Args:
        t: (K,) sample times t_k = k dt, s (uniform).
        u: (K,) torque held on [t_k, t_k + dt), N*m.
        torque_limit: N*m; infinite gives no interval.

    Returns:
        Maximal runs of consecutive steps with |u_k| >= ``SATURATION_FRACTION`` * limit,
        each as (t_first, t_last + dt).
    """
    t, u = np.asarray(t, dtype=float), np.asarray(u, dtype=float)
    if not np.isfinite(torque_limit) or t.size == 0:
        return []
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    on = np.abs(u) >= torque_limit * SATURATION_FRACTION
    edges = np.diff(np.concatenate([[0], on.astype(int), [0]]))
    starts, ends = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    return [(float(t[a]), float(t[b - 1] + dt)) for a, b in zip(starts, ends, strict=True)]


def _figure(signal: str, unit: str, series, subtitle: str, *, saturation=None, torque_limit: float = np.inf):
    fig, ax = plt.subplots(figsize=(8, 4.2), dpi=110)
    if signal == "u" and np.isfinite(torque_limit):
        ax.axhspan(-torque_limit, torque_limit, color="#efefef", zorder=0, label=f"|u| ≤ {torque_limit:g} N·m")
        for v in (-torque_limit, torque_limit):
            ax.axhline(v, color="#666666", linestyle="--", linewidth=0.9, zorder=1)
    for label, index, intervals in saturation or ():
        colour = style_of(label, index)["color"]
        for k, (a, b) in enumerate(intervals):
            label_k = f"{label} saturated" if k == 0 else None
            ax.axvspan(a, b, color=colour, alpha=0.13, linewidth=0, zorder=0, label=label_k)
    for label, index, t, y, drawstyle in series:
        style = style_of(label, index)
        if drawstyle == "estimate":
            # Same colour as its controller, thin and dotted: x̂ beside x.
            ax.plot(t, y, label=f"{label} x̂", linewidth=1.0, color=style["color"], linestyle=":", alpha=0.9)
            continue
        ax.plot(t, y, label=label, drawstyle=drawstyle, linewidth=1.6, **style)
    ax.axhline(0.0, color="black", linewidth=0.6)
    ax.set_xlabel("time t (s)")
    ax.set_ylabel(f"{_SYMBOLS[signal]} ({unit})")
    ax.set_title(_TITLES[signal], fontsize=11)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8 if saturation else None)
    fig.text(0.01, 0.01, subtitle, ha="left", va="bottom", fontsize=7, color="0.35")
    fig.tight_layout(rect=(0.0, 0.035 * (subtitle.count("\n") + 1) if subtitle else 0.0, 1.0, 1.0))
    return fig


def write_figures(
    trajectories: dict[str, Trajectory], folder: Path, *, subtitle: str = "", torque_limit: float = np.inf
) -> list[Path]:
    """Writes q1.png, q1dot.png, q2.png, q2dot.png and u.png into ``folder``.

    Args:
        trajectories: controller name -> its logged run.
        folder: an existing directory.
        subtitle: a small line of context (scenario, weights) on every figure.
        torque_limit: the motor's |u| limit, N*m: the band on the torque figure
            and the saturated periods shaded on every figure (none if infinite).

    Returns:
        The paths written.
    """
    saturation = [
        (label, i, intervals)
        for i, (label, tr) in enumerate(trajectories.items())
        if (intervals := saturated_intervals(tr.t, tr.u, torque_limit))
    ]
    paths = []
    for i, (name, unit) in enumerate(zip(PUBLIC_STATE_NAMES, PUBLIC_STATE_UNITS, strict=True)):
        series = []
        for index, (label, tr) in enumerate(trajectories.items()):
            t, y = _break_wraps(tr.t, tr.x[:, i]) if i in ANGLE_INDICES else (tr.t, tr.x[:, i])
            series.append((label, index, t, y, "default"))
            if tr.x_hat is not None:
                # The estimate the controller used, next to the true state.
                t, y = _break_wraps(tr.t, tr.x_hat[:, i]) if i in ANGLE_INDICES else (tr.t, tr.x_hat[:, i])
                series.append((label, index, t, y, "estimate"))
        paths.append(_save(_figure(name, unit, series, subtitle, saturation=saturation), folder / f"{name}.png"))
    # u_k is held on [t_k, t_k + dt): a step plot drawn from each sample forward.
    series = [(label, i, tr.t, tr.u, "steps-post") for i, (label, tr) in enumerate(trajectories.items())]
    figure = _figure("u", "N·m", series, subtitle, saturation=saturation, torque_limit=torque_limit)
    paths.append(_save(figure, folder / "u.png"))
    return paths


def _break_wraps(t, angle):
    """(t, angle) with a gap (NaN) inserted at every jump of more than pi, so a
    wrap from +pi to -pi is not drawn as a vertical line."""
    jumps = np.nonzero(np.abs(np.diff(angle)) > np.pi)[0]
    if not jumps.size:
        return t, angle
    t_gap = 0.5 * (t[jumps] + t[jumps + 1])
    return np.insert(t, jumps + 1, t_gap), np.insert(np.asarray(angle, dtype=float), jumps + 1, np.nan)


def _save(fig, path: Path) -> Path:
    fig.savefig(path)
    plt.close(fig)
    return path
