"""The side-view animation (GIF, or MP4 with ffmpeg): every controller's acrobot
from its logs, side by side in x (the x-z plane), with a legend and a time
readout. Its scene (geometry, colours, states) is the replay's
(:mod:`acrobot_drake.viz.replay`); only the drawing is matplotlib's.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from acrobot_drake.loop import Trajectory
from acrobot_drake.results.plots import controller_colour
from acrobot_drake.viz.replay import (
    ANIMATION_SUFFIXES,
    build_replay_scene,
    link_segments,
    replay_states,
    upright_height,
)


def animation_frame_count(end_time: float, fps: float) -> int:
    """Frames of :func:`write_animation`: t_j = j / fps for every t_j <= end_time.

    That is floor(end_time * fps) + 1 frames (the first at t = 0), with a
    tolerance of 1e-9 frames so that e.g. 5 s at 20 fps gives 101, not 100.
    """
    return int(math.floor(end_time * fps + 1e-9)) + 1


def check_animation_target(path: Path) -> None:
    """Raises ValueError (one line, naming the file) if ``path`` cannot be written
    as an animation here: an unknown suffix, or MP4 without ffmpeg on PATH."""
    suffix = Path(path).suffix.lower()
    if suffix not in ANIMATION_SUFFIXES:
        raise ValueError(f"animation file {str(path)!r} must end in {' or '.join(ANIMATION_SUFFIXES)}")
    if suffix == ".mp4":
        from matplotlib import animation

        if not animation.writers.is_available("ffmpeg"):
            raise ValueError(f"animation file {str(path)!r}: MP4 needs ffmpeg on PATH (not found); use a .gif")


def write_animation(
    trajectories: dict[str, Trajectory], path: Path, *, fps: float = 20.0, dpi: int = 80, dt: float | None = None
) -> int:
    """Writes a side view (x-z plane) of every controller's acrobot as GIF or MP4.

    The acrobots stand side by side along x, one shoulder every
    :func:`upright_height` (so a fallen one just reaches its neighbour), each in
    its controller's colour and named under its shoulder, with a legend and a
    readout of the simulated time. Frame j shows the logs, linearly
    interpolated, at t_j = j / fps (see :func:`animation_frame_count`); the file
    plays at ``fps``, so in real time.

    Args:
        trajectories: controller name -> its logged run (all of one scenario).
        path: ``.gif`` (Pillow) or ``.mp4`` (ffmpeg, when on PATH).
        fps: frames per second of simulated (and of playing) time.
        dpi: dots per inch of the figure (4.8 inches high).
        dt: the control period, s (see :func:`replay_states`).

    Returns:
        The number of frames written.

    Raises:
        ValueError: a bad suffix, MP4 without ffmpeg, or fps <= 0.
    """
    import matplotlib.pyplot as plt
    from matplotlib import animation
    from matplotlib.lines import Line2D

    path = Path(path)
    check_animation_target(path)
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"animation fps must be > 0, got {fps!r}")
    builder = DiagramBuilder()
    with tempfile.TemporaryDirectory(prefix="acrobot-replay-") as folder:
        scene = build_replay_scene(builder, controllers=list(trajectories), asset_folder=Path(folder))
    times, states = replay_states(scene, trajectories, dt=dt)
    plant, context = scene.plant, scene.plant.CreateDefaultContext()
    segments = {name: link_segments(plant, scene.scene_graph, inst) for name, inst in scene.instances.items()}
    n_frames = animation_frame_count(float(times[-1]), fps)
    frame_times = np.arange(n_frames) / fps
    # points[name][j] = (2 * links, 2) array of (x, z) world points at frame j.
    spacing = upright_height()
    points = {name: [] for name in trajectories}
    for t in frame_times:
        state = np.array([np.interp(t, times, row) for row in states])
        plant.SetPositionsAndVelocities(context, state)
        for i, name in enumerate(trajectories):
            line = []
            for body, p_start, p_end in segments[name]:
                X_WB = plant.EvalBodyPoseInWorld(context, body)
                for p in (p_start, p_end):
                    p_W = X_WB.multiply(p)
                    line.append((p_W[0] + spacing * i, p_W[2]))
            points[name].append(np.array(line))
    every = np.vstack([p for frames in points.values() for p in frames])
    margin = 0.4
    fig, ax = plt.subplots(figsize=(2.4 + 2.4 * len(trajectories), 4.8), dpi=dpi)
    ax.set_xlim(every[:, 0].min() - margin, every[:, 0].max() + margin)
    ax.set_ylim(min(every[:, 1].min(), 0.0) - 2 * margin, every[:, 1].max() + margin)
    ax.set_aspect("equal")
    ax.set_xlabel(f"x (m), shoulders {spacing:g} m apart")
    ax.set_ylabel("z (m)")
    ax.grid(True, alpha=0.3)
    artists, handles = {}, []
    for i, name in enumerate(trajectories):
        colour = controller_colour(name, i)
        ax.axvline(spacing * i, color="0.75", linewidth=0.8, zorder=0)  # the upright
        ax.plot([spacing * i], [0.0], "s", color="0.3", markersize=7)
        ax.text(spacing * i, -margin, name, ha="center", va="top", color=colour, fontsize=11, fontweight="bold")
        (artists[name],) = ax.plot([], [], "-o", color=colour, linewidth=4, markersize=4, solid_capstyle="round")
        handles.append(Line2D([], [], color=colour, linewidth=4, label=name))
    # Outside the axes, where no acrobot can swing into them.
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9)
    ax.set_title("Side view (x-z plane) of each controller's acrobot, replayed from the logs", fontsize=10)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.93))
    clock = fig.text(0.01, 0.98, "", ha="left", va="top", fontsize=12, family="monospace")

    def draw(j):
        for name, line in artists.items():
            # Each link is drawn from its start to its end; consecutive links meet at the elbow.
            line.set_data(points[name][j][:, 0], points[name][j][:, 1])
        clock.set_text(f"t = {frame_times[j]:5.2f} s")
        return [*artists.values(), clock]

    movie = animation.FuncAnimation(fig, draw, frames=n_frames, blit=False)
    if path.suffix.lower() == ".gif":
        writer = animation.PillowWriter(fps=fps)
    else:
        writer = animation.FFMpegWriter(fps=fps)
    movie.save(str(path), writer=writer, dpi=dpi)
    plt.close(fig)
    return n_frames
