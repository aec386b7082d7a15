"""Cameras chosen from the scene's extent: every acrobot in view, upright, hanging or fallen.

One rule for every viewer: a pinhole camera looking at a target from a fixed
direction (:data:`acrobot_drake.viz.replay.CAMERA_DIRECTION`) backs off until
the eight corners of the scene's box lie inside its field of view (with a
margin). Meshcat's and the page's camera look at the box's centre; Meldis's
(a shipped file, :func:`meldis_params_yaml`) can only look at the origin, the
middle of the row of pivots, so it frames the box of everything the acrobots
can reach.
"""

from __future__ import annotations

import math

import numpy as np

#: Meshcat's default camera's vertical field of view, degrees (three.js
#: PerspectiveCamera(75, ...) in Meshcat's viewer).
MESHCAT_FOV_DEG: float = 75.0
#: The corners of the box stay within this fraction of the half field of view.
FILL: float = 0.9


def box_of_points(points: np.ndarray, pad: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) corners of the axis-aligned box around (N, 3) points, grown by ``pad`` (m)."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    return points.min(axis=0) - pad, points.max(axis=0) + pad


def scene_box(scene, states: np.ndarray, *, every: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """The box (lo, hi), m, holding every acrobot over the replay, its stand and its name plate.

    Args:
        scene: a :class:`acrobot_drake.viz.replay.ReplayScene`.
        states: (n, K) the viewer plant's states (:func:`replay_states`); every
            ``every``-th one is looked at (and the last).
    """
    from acrobot_drake.viz.replay import JOINT_MARKER_RADIUS_M, LABEL_SIZE_M, link_segments

    plant = scene.plant
    context = plant.CreateDefaultContext()
    segments = {name: link_segments(plant, scene.scene_graph, inst) for name, inst in scene.instances.items()}
    points = []
    columns = [*range(0, states.shape[1], every), states.shape[1] - 1]
    for k in columns:
        plant.SetPositionsAndVelocities(context, states[:, k])
        for segs in segments.values():
            for body, p_start, p_end in segs:
                X = plant.EvalBodyPoseInWorld(context, body)
                points += [X.multiply(p_start), X.multiply(p_end)]
    half_plate = LABEL_SIZE_M[0] / 2.0
    for y in scene.offsets_y.values():
        points.append([0.0, y, scene.floor_z])  # the stand's foot
        for dx in (-half_plate, half_plate):
            points.append([dx, y, scene.plate_z + LABEL_SIZE_M[1] / 2.0])
    return box_of_points(np.array(points), pad=JOINT_MARKER_RADIUS_M)


def camera_pose(
    lo,
    hi,
    *,
    direction=None,
    target=None,
    fov_deg: float = MESHCAT_FOV_DEG,
    aspect: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """(camera position, target), m, world frame (z up), that keeps the box in view.

    The camera sits at target + d * direction, looking at the target with
    world z up; d is the least distance at which every corner c of the box
    satisfies |c_right| <= FILL tan(hfov / 2) depth and |c_up| <= FILL
    tan(vfov / 2) depth, depth = d - (c - target) . direction (exact for a
    pinhole camera).

    Args:
        lo, hi: the box's corners, m.
        direction: from the target toward the camera (normalised here);
            default :data:`acrobot_drake.viz.replay.CAMERA_DIRECTION`.
        target: the point looked at, m; default the box's centre.
        fov_deg: the vertical field of view, degrees.
        aspect: the view's width / height.
    """
    if direction is None:
        from acrobot_drake.viz.replay import CAMERA_DIRECTION

        direction = CAMERA_DIRECTION
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    target = 0.5 * (lo + hi) if target is None else np.asarray(target, dtype=float)
    back = np.asarray(direction, dtype=float)
    back /= np.linalg.norm(back)
    right = np.cross(-back, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, -back)
    tan_v = FILL * math.tan(math.radians(fov_deg) / 2.0)
    tan_h = FILL * aspect * math.tan(math.radians(fov_deg) / 2.0)
    distance = 0.0
    for corner in np.array(np.meshgrid(*zip(lo, hi, strict=True))).reshape(3, -1).T:
        c = corner - target
        distance = max(distance, c @ back + max(abs(c @ right) / tan_h, abs(c @ up) / tan_v))
    return target + distance * back, target


def reach_box(count: int) -> tuple[np.ndarray, np.ndarray]:
    """The box of everything ``count`` acrobots in a row can reach in any
    motion, with their stands and plates (plates above the upright tip), m."""
    from acrobot_drake.viz.replay import (
        JOINT_MARKER_RADIUS_M,
        LABEL_CLEARANCE_M,
        LABEL_SIZE_M,
        floor_z,
        offset_y,
        upright_height,
    )

    reach = upright_height()
    ys = [offset_y(i, count) for i in range(count)]
    top = reach + LABEL_CLEARANCE_M + LABEL_SIZE_M[1]
    points = [[x, y, z] for x in (-reach, reach) for y in (min(ys), max(ys)) for z in (floor_z(), top)]
    return box_of_points(np.array(points), pad=JOINT_MARKER_RADIUS_M)


#: Meldis's camera is chosen for this many acrobots (compare's default three)
#: in a view this wide for its height (a browser tab).
MELDIS_COUNT: int = 3
MELDIS_ASPECT: float = 1.6


def meldis_params_yaml(count: int = MELDIS_COUNT, aspect: float = MELDIS_ASPECT) -> str:
    """The text of ``acrobot_drake/viz/meldis_camera.yaml`` (Drake's MeshcatParams):
    the default camera's position framing :func:`reach_box` while looking at
    the origin (Meldis cannot move its target), and the floor grid moved to the floor."""
    from acrobot_drake.viz.replay import floor_z

    position, _ = camera_pose(*reach_box(count), target=np.zeros(3), aspect=aspect)
    x, y, z = (round(float(v), 3) for v in position)
    return (
        "# Meldis's initial camera for the side-by-side replay (compare --meldis):\n"
        "#   python -m pydrake.visualization.meldis -p 7000 --meshcat-params acrobot_drake/viz/meldis_camera.yaml\n"
        "# Written by acrobot_drake.viz.camera.meldis_params_yaml() (a test checks it is current):\n"
        f"# the camera at world ({x}, {y}, {z}) m looks at the origin, the middle of the row of\n"
        f"# pivots, and keeps everything {count} acrobots can reach (upright, hanging or fallen),\n"
        "# their stands and name plates in view. MeshcatParams (Drake) take the camera's\n"
        "# position in Meshcat's y-up frame [x, z, -y]. The floor grid moves down to the floor,\n"
        "# the world triad (among the pivots) is hidden.\n"
        "initial_properties:\n"
        "  - path: /Cameras/default/rotated/<object>\n"
        "    property: position\n"
        f"    value: [{x}, {z}, {-y}]\n"
        "  - path: /Grid\n"
        "    property: position\n"
        f"    value: [0.0, 0.0, {round(floor_z() + 0.002, 3)}]\n"
        "  - path: /Axes\n"
        "    property: visible\n"
        "    value: false\n"
    )


if __name__ == "__main__":  # python -m acrobot_drake.viz.camera > acrobot_drake/viz/meldis_camera.yaml
    print(meldis_params_yaml(), end="")
