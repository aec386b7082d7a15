"""The side-view animation for slides (GIF, or MP4 with ffmpeg): every
controller's acrobot from its logs, side by side in x (the x-z plane), at
1280 x 720 pixels by default, with a legend, a time readout and, in the
``panel`` layout, q1, q2 and u against time under the robots with a cursor.
Its scene (the URDF's link lengths, the two shades, the joint markers, the
stands and floor, the tip trails, the logs' states) is the replay's
(:mod:`acrobot_drake.viz.replay`); only the drawing is matplotlib's.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from acrobot_drake.loop import Trajectory
from acrobot_drake.results.plots import controller_colour
from acrobot_drake.viz.replay import (
    ANIMATION_SUFFIXES,
    JOINT_RGB,
    LABEL_CLEARANCE_M,
    STAND_RGB,
    TRAIL_ALPHA,
    TRAIL_BEADS,
    TRAIL_STEP_S,
    acrobot_points,
    aligned_states,
    floor_z,
    link_shades,
    upright_height,
)

#: The animation's default size, pixels (width, height): 720p, a 16:9 slide.
ANIMATION_SIZE_PX: tuple[int, int] = (1280, 720)
#: The layouts of :func:`write_animation`: the robots alone, or robots above and traces below.
ANIMATION_LAYOUTS: tuple[str, ...] = ("row", "panel")
#: Dots per inch the figure is drawn at (the size in inches follows from the pixels).
ANIMATION_DPI: int = 100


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
    trajectories: dict[str, Trajectory],
    path: Path,
    *,
    fps: float = 20.0,
    dt: float | None = None,
    size: tuple[int, int] = ANIMATION_SIZE_PX,
    layout: str = "row",
    torque_limit: float = math.inf,
) -> int:
    """Writes a side view (x-z plane) of every controller's acrobot as GIF or MP4.

    The acrobots stand side by side along x, one pivot every
    :func:`upright_height` (so a fallen one just reaches its neighbour), each on
    its stand above the floor, link 1 and link 2 in the two shades of its
    controller's colour (:func:`link_shades`), with joint markers, a fading
    trail of the tip and its name above, a legend and a readout of the
    simulated time. Frame j shows the logs, linearly interpolated, at
    t_j = j / fps (see :func:`animation_frame_count`); the file plays at
    ``fps``, so in real time. The view holds every acrobot over the whole run.

    Args:
        trajectories: controller name -> its logged run (all of one scenario).
        path: ``.gif`` (Pillow) or ``.mp4`` (ffmpeg, when on PATH).
        fps: frames per second of simulated (and of playing) time.
        dt: the control period, s (see :func:`aligned_states`).
        size: (width, height) in pixels, each at least 320 x 180.
        layout: ``row`` (the robots) or ``panel`` (the robots above, q1, q2
            and u against time below, with a cursor at the frame's time).
        torque_limit: N*m; in the panel layout the torque axis shows it as a band.

    Returns:
        The number of frames written.

    Raises:
        ValueError: a bad suffix, MP4 without ffmpeg, fps <= 0, a bad size or layout.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import animation
    from matplotlib.legend_handler import HandlerTuple
    from matplotlib.lines import Line2D

    path = Path(path)
    check_animation_target(path)
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"animation fps must be > 0, got {fps!r}")
    if layout not in ANIMATION_LAYOUTS:
        raise ValueError(f"animation layout {layout!r} is not one of {', '.join(ANIMATION_LAYOUTS)}")
    width_px, height_px = (int(v) for v in size)
    if width_px < 320 or height_px < 180 or width_px % 2 or height_px % 2:
        raise ValueError(f"animation size must be even and at least 320x180 pixels, got {size!r}")
    names = list(trajectories)
    times, public = aligned_states(trajectories, dt=dt)
    n_frames = animation_frame_count(float(times[-1]), fps)
    frame_times = np.arange(n_frames) / fps
    spacing = upright_height()
    floor = floor_z()
    # points[name]: (frames, 3, 2) x-z of shoulder, elbow and tip; trail[name]: (frames, beads, 2).
    points, trail = {}, {}
    lags = TRAIL_STEP_S * np.arange(TRAIL_BEADS)
    for i, name in enumerate(names):
        x = public[name]
        at_frames = np.column_stack([np.interp(frame_times, times, x[:, c]) for c in range(4)])
        pts = acrobot_points(at_frames)[:, :, [0, 2]]
        pts[:, :, 0] += spacing * i
        points[name] = pts
        tips = acrobot_points(x)[:, 2, :][:, [0, 2]]
        tips[:, 0] += spacing * i
        when = np.clip(frame_times[:, None] - lags[None, :], 0.0, None)
        trail[name] = np.stack([np.interp(when, times, tips[:, c]) for c in range(2)], axis=-1)
    every = np.vstack([p.reshape(-1, 2) for p in points.values()])
    label_z = max(float(every[:, 1].max()), 0.0) + LABEL_CLEARANCE_M
    margin = 0.35

    # Text sizes are stated for 720 rows and scale with the height, so that a
    # smaller animation keeps the same layout.
    scale = height_px / 720.0
    fig = plt.figure(figsize=(width_px / ANIMATION_DPI, height_px / ANIMATION_DPI), dpi=ANIMATION_DPI)
    if layout == "panel":
        grid = fig.add_gridspec(2, 3, height_ratios=(2.2, 1.0), hspace=0.42, wspace=0.28)
        ax = fig.add_subplot(grid[0, :])
        trace_axes = [fig.add_subplot(grid[1, c]) for c in range(3)]
    else:
        ax, trace_axes = fig.add_subplot(1, 1, 1), []
    ax.set_xlabel(
        f"x (m): side view of the swing planes, pivots {spacing:g} m apart; replayed from the logs", fontsize=11 * scale
    )
    ax.set_ylabel("z (m)", fontsize=11 * scale)
    ax.grid(True, alpha=0.25)
    ax.axhspan(floor - 10.0, floor, color="0.85", zorder=0)
    ax.axhline(floor, color="0.45", linewidth=1.2, zorder=1)
    artists, handles = {}, []
    for i, name in enumerate(names):
        colour = controller_colour(name, i)
        dark, light = link_shades(name, i)
        pivot = spacing * i
        ax.axvline(pivot, color="0.85", linewidth=0.8, zorder=0)  # the upright
        post = {"color": STAND_RGB, "linewidth": 5, "zorder": 2, "solid_capstyle": "butt"}
        ax.plot([pivot + 0.08, pivot + 0.08], [floor, 0.0], **post)
        ax.plot([pivot - 0.25, pivot + 0.4], [floor + 0.02, floor + 0.02], color=STAND_RGB, linewidth=6, zorder=2)
        ax.text(
            pivot,
            label_z,
            name,
            ha="center",
            va="bottom",
            color=colour,
            fontsize=17 * scale,
            fontweight="bold",
            zorder=6,
        )
        sizes = np.linspace(60, 8, TRAIL_BEADS)
        alphas = np.linspace(TRAIL_ALPHA[0], TRAIL_ALPHA[1], TRAIL_BEADS)
        beads = ax.scatter(
            trail[name][0, :, 0],
            trail[name][0, :, 1],
            s=sizes,
            color=[(*light, a) for a in alphas],
            zorder=3,
            linewidths=0,
        )
        (link1,) = ax.plot([], [], color=dark, linewidth=7, solid_capstyle="round", zorder=4)
        (link2,) = ax.plot([], [], color=light, linewidth=6, solid_capstyle="round", zorder=4)
        (joints,) = ax.plot(
            [], [], "o", markersize=8, markerfacecolor="white", markeredgecolor=JOINT_RGB, markeredgewidth=2, zorder=5
        )
        artists[name] = (link1, link2, joints, beads)
        handles.append((Line2D([], [], color=dark, linewidth=6), Line2D([], [], color=light, linewidth=6)))
    # In the band above the axes, right of the time readout: never over an acrobot.
    fig.legend(
        handles=handles,
        labels=[f"{name} (link 1, link 2)" for name in names],
        handler_map={tuple: HandlerTuple(ndivide=None, pad=0.0)},
        loc="upper right",
        bbox_to_anchor=(0.985, 0.995),
        ncol=min(len(names), 4),
        fontsize=11 * scale,
        frameon=False,
    )
    clock = fig.text(0.012, 0.975, "", ha="left", va="top", fontsize=20 * scale, family="monospace", fontweight="bold")
    cursors = []
    if trace_axes:
        specs = (("q1 (rad)", 0), ("q2 (rad)", 2), ("u (N·m)", None))
        for tax, (label, column) in zip(trace_axes, specs, strict=True):
            for i, name in enumerate(names):
                tr = trajectories[name]
                style = {"color": controller_colour(name, i), "linewidth": 1.4}
                if column is None:
                    tax.step(tr.t, tr.u, where="post", **style)
                else:
                    y = np.asarray(tr.x[:, column], dtype=float).copy()
                    y[1:][np.abs(np.diff(y)) > np.pi] = np.nan  # no vertical line across a wrap
                    tax.plot(tr.t, y, **style)
            if column is None and math.isfinite(torque_limit):
                tax.axhspan(-torque_limit, torque_limit, color="#efefef", zorder=0)
                for v in (-torque_limit, torque_limit):
                    tax.axhline(v, color="#666666", linestyle="--", linewidth=0.9)
            tax.set_xlim(0.0, float(times[-1]))
            tax.set_title(label, fontsize=11 * scale)
            tax.set_xlabel("t (s)", fontsize=9 * scale)
            tax.tick_params(labelsize=8)
            tax.grid(True, alpha=0.3)
            cursors.append(tax.axvline(0.0, color="#d00000", linewidth=1.5))
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.08 if trace_axes else 0.09, top=0.92)
    # Equal scales in x and z: grow the shorter range (about its centre) to the axes' shape.
    x_lo, x_hi = every[:, 0].min() - margin - 0.3, every[:, 0].max() + margin + 0.3
    z_lo, z_hi = floor - 0.15, label_z + 0.8  # the names' height above label_z
    box = ax.get_position()
    shape = (box.width * width_px) / (box.height * height_px)
    if (x_hi - x_lo) / (z_hi - z_lo) < shape:
        grow = 0.5 * ((z_hi - z_lo) * shape - (x_hi - x_lo))
        x_lo, x_hi = x_lo - grow, x_hi + grow
    else:
        grow = 0.5 * ((x_hi - x_lo) / shape - (z_hi - z_lo))
        z_lo, z_hi = z_lo - grow, z_hi + grow
    ax.set_xlim(x_lo, x_hi)
    ax.set_ylim(z_lo, z_hi)
    ax.set_aspect("equal", adjustable="box")

    def draw(j):
        changed = []
        for name, (link1, link2, joints, beads) in artists.items():
            p = points[name][j]
            link1.set_data(p[:2, 0], p[:2, 1])
            link2.set_data(p[1:, 0], p[1:, 1])
            joints.set_data(p[:2, 0], p[:2, 1])
            beads.set_offsets(trail[name][j])
            changed += [link1, link2, joints, beads]
        for cursor in cursors:
            cursor.set_xdata([frame_times[j], frame_times[j]])
        clock.set_text(f"t = {frame_times[j]:5.2f} s")
        return [*changed, *cursors, clock]

    movie = animation.FuncAnimation(fig, draw, frames=n_frames, blit=False)
    if path.suffix.lower() == ".gif":
        writer = animation.PillowWriter(fps=fps)
    else:
        writer = animation.FFMpegWriter(fps=fps)
    movie.save(str(path), writer=writer, dpi=ANIMATION_DPI)
    plt.close(fig)
    return n_frames
