"""Watching a comparison: every controller's acrobot side by side, replayed from the logs.

The simulations run first, as fast as possible, and log one public state per
control step (:class:`acrobot_drake.loop.Trajectory`). This module replays
those logs in a separate *viewer* diagram, so that all controllers move at once
in one scene and in simulated time::

    TrajectorySource (Drake-order states of every acrobot and trail, first-order hold)
        -> MultibodyPositionToGeometryPose -> SceneGraph -> DrakeVisualizer (LCM, Meldis)
                                                        -> MeshcatVisualizer (live or recorded)

The viewer plant holds one acrobot model instance per controller, parsed from
``models/acrobot.urdf`` under the controller's name as a scope (instance
``lqr::acrobot``, bodies ``lqr::acrobot::link1`` in the viewers' scene trees).
Acrobot i's pivot is welded at (0, :func:`offset_y`, 0): ``SPACING_M`` apart
along the joint axis (y), the row centred on the origin, so that each swings in
its own x-z plane. The scene around them, all of it SceneGraph geometry (so
Meldis, Meshcat and the page show the same):

- link 1 in a dark and link 2 in a light shade of the controller's colour
  (:func:`link_shades`; the colours of :mod:`acrobot_drake.results.plots`),
  dark spheres on the shoulder and the elbow;
- a stand under each pivot down to a floor :data:`FLOOR_CLEARANCE_M` below the
  hanging acrobot's tip (:func:`floor_z`, from the URDF's link lengths), so
  a hanging or fallen acrobot never sinks through it;
- a fading trail of each tip: ``TRAIL_BEADS`` spheres (bodies of the instance
  ``lqr::trail``) where the tip was ``TRAIL_STEP_S``, 2 ``TRAIL_STEP_S``, ...
  earlier, smaller and more transparent the older they are;
- a name plate (a textured quad with the controller's name in its colour) above
  the highest point any acrobot reaches in the replay, facing the camera.

The viewer plant is never simulated: it only turns positions into poses.
Lengths are read from the model's geometry. The cameras
(:mod:`acrobot_drake.viz.camera`) are chosen from the scene's extent over the
whole replay.

A legend in three forms, because no single one reaches every viewer:

- the name plates, in the scene itself (Meshcat, Meldis, the replay page);
- the controller's name in every link's path of the scene tree (Meshcat's and
  Meldis's control panel lists ``lqr::acrobot``);
- :func:`legend_text`, printed by ``compare`` (colour, controller, offset).

The matplotlib animation (:mod:`acrobot_drake.viz.animation`) draws the same
acrobots from the side; the replay page (:func:`replay_html`) adds the time
controls and the traces of :mod:`acrobot_drake.viz.page`.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from pydrake.geometry import (
    Box,
    Cylinder,
    DrakeVisualizer,
    DrakeVisualizerParams,
    GeometryInstance,
    IllustrationProperties,
    Mesh,
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Rgba,
    Role,
    SceneGraph,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.systems.rendering import MultibodyPositionToGeometryPose
from pydrake.trajectories import PiecewisePolynomial

from acrobot_drake.loop import Trajectory
from acrobot_drake.plant import model_file
from acrobot_drake.results.plots import controller_colour
from acrobot_drake.state import ANGLE_INDICES, to_drake

#: The replay page's default file name in the output folder.
REPLAY_HTML: str = "replay.html"
#: Distance between neighbouring acrobots along the joint axis y, m.
SPACING_M: float = 1.5
#: Gap between the highest point any acrobot reaches and the name plates' lower edge, m.
LABEL_CLEARANCE_M: float = 0.3
#: Name plate size (width, height), m: about a third of the reach, legible in a view of the whole row.
LABEL_SIZE_M: tuple[float, float] = (1.2, 0.4)
#: The viewers' publish period, s (64 frames per simulated second).
PUBLISH_PERIOD_S: float = 1.0 / 64.0
#: The links whose geometry every acrobot shows (the URDF's bodies with visuals).
LINK_NAMES: tuple[str, ...] = ("base", "link1", "link2")
#: Gap between the hanging acrobot's lowest point (its tip) and the floor, m.
FLOOR_CLEARANCE_M: float = 0.3
#: Radius the viewers draw the links with, m: thicker than the URDF's 0.03 m, so
#: that a link is several pixels wide in a view of the whole row (lengths stay the URDF's).
LINK_RADIUS_M: float = 0.045
#: Radius of the shoulder and elbow markers, m.
JOINT_MARKER_RADIUS_M: float = 0.07
#: Number of trail beads per tip, and the time between neighbouring beads, s (a 0.6 s trail).
TRAIL_BEADS: int = 12
TRAIL_STEP_S: float = 0.05
#: Radius (m) and opacity of the newest and of the oldest trail bead (linear in between).
TRAIL_RADIUS_M: tuple[float, float] = (0.045, 0.015)
TRAIL_ALPHA: tuple[float, float] = (0.85, 0.12)
#: RGB of the joint markers, the stands and the floor.
JOINT_RGB: tuple[float, float, float] = (0.12, 0.12, 0.12)
STAND_RGB: tuple[float, float, float] = (0.48, 0.45, 0.42)
FLOOR_RGB: tuple[float, float, float] = (0.86, 0.86, 0.82)
#: The Meshcat camera looks at the middle of the scene from this direction (unit
#: vector after normalising): mostly across the swing plane (-y), turned 40
#: degrees toward +x so that the acrobots stand apart on screen, slightly from above.
CAMERA_DIRECTION: tuple[float, float, float] = (math.sin(math.radians(40)), -math.cos(math.radians(40)), 0.12)


def meldis_camera_file() -> Path:
    """Meldis's ``--meshcat-params`` file: its camera framing the row of acrobots
    (see :func:`acrobot_drake.viz.camera.meldis_params_yaml`) and its floor grid
    moved to :func:`floor_z`."""
    return Path(__file__).resolve().parent / "meldis_camera.yaml"


def offset_y(index: int, count: int) -> float:
    """The y position of acrobot ``index`` of ``count``, m: ``SPACING_M`` apart,
    the row centred on y = 0 (where Meldis's camera looks)."""
    return SPACING_M * (index - (count - 1) / 2.0)


def instance_name(controller: str) -> str:
    """The viewer plant's model instance name of a controller's acrobot."""
    return f"{controller}::acrobot"


def trail_instance_name(controller: str) -> str:
    """The viewer plant's model instance holding a controller's trail beads."""
    return f"{controller}::trail"


def link_shades(controller: str, index: int = 0) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """(link 1's, link 2's) RGB: a dark and a light shade of the controller's
    colour (:func:`controller_colour`): 0.62 of it, and 45 % of the way to white."""
    rgb = np.asarray(controller_colour(controller, index))
    dark = 0.62 * rgb
    light = rgb + 0.45 * (1.0 - rgb)
    return tuple(float(c) for c in dark), tuple(float(c) for c in light)


def floor_z() -> float:
    """Height of the floor's top face, m, in the replay's world (pivots at z = 0):
    ``FLOOR_CLEARANCE_M`` below a hanging acrobot's tip, the reach
    (:func:`upright_height`, L1 + L2 from the URDF) below the pivot."""
    return -(upright_height() + FLOOR_CLEARANCE_M)


@dataclasses.dataclass
class ReplayScene:
    """The viewer plant, its SceneGraph and the acrobot of each controller.

    Attributes:
        plant: finalised MultibodyPlant holding one acrobot (and one trail) per
            controller; not in any diagram (only
            :class:`MultibodyPositionToGeometryPose` uses it).
        scene_graph: the SceneGraph the plant's geometry is registered with.
        instances: controller name -> its acrobot's model instance.
        offsets_y: controller name -> its pivot's y position, m.
        colours: controller name -> Rgba of its plate text (the controller's colour).
        shades: controller name -> (link 1's, link 2's) Rgba.
        trails: controller name -> its trail's bead bodies, newest first.
        floor_z: height of the floor's top face, m.
        plate_z: height of the name plates' centres, m.
        tip: controller name -> (link 2 body, tip point in link 2's frame, m).
    """

    plant: MultibodyPlant
    scene_graph: SceneGraph
    instances: dict
    offsets_y: dict[str, float]
    colours: dict[str, Rgba]
    shades: dict[str, tuple[Rgba, Rgba]] = dataclasses.field(default_factory=dict)
    trails: dict[str, list] = dataclasses.field(default_factory=dict)
    floor_z: float = 0.0
    plate_z: float = 0.0
    tip: dict[str, tuple] = dataclasses.field(default_factory=dict)


def _rgba(rgb, alpha: float = 1.0) -> Rgba:
    r, g, b = rgb
    return Rgba(r, g, b, alpha)


def _name_plate(folder: Path, controller: str, rgb: tuple[float, float, float]) -> Path:
    """Writes a textured quad (OBJ + MTL + PNG) showing ``controller`` in its colour.

    The quad lies in its own x-z plane, facing -y, centred at the origin, of
    ``LABEL_SIZE_M``; texture coordinates map the PNG upright onto it.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    width, height = LABEL_SIZE_M
    png = folder / f"{controller}_plate.png"
    fig = plt.figure(figsize=(3.0 * width / height, 3.0), dpi=100)
    fig.patch.set_facecolor("white")
    fig.add_artist(plt.Rectangle((0.02, 0.04), 0.96, 0.92, fill=False, edgecolor=rgb, linewidth=10))
    text = fig.text(0.5, 0.5, controller, ha="center", va="center", color=rgb, fontsize=150, fontweight="bold")
    # Shrink long names to fit inside the border.
    extent = text.get_window_extent(fig.canvas.get_renderer())
    text.set_fontsize(150 * min(1.0, 0.85 * fig.bbox.width / extent.width))
    fig.savefig(png, facecolor="white")
    plt.close(fig)
    mtl = folder / f"{controller}_plate.mtl"
    mtl.write_text(f"newmtl plate\nKa 1 1 1\nKd 0 0 0\nKs 0 0 0\nKe 1 1 1\nmap_Ke {png.name}\n")
    obj = folder / f"{controller}_plate.obj"
    w, h = width / 2.0, height / 2.0
    obj.write_text(
        f"mtllib {mtl.name}\n"
        f"v {-w} 0 {-h}\nv {w} 0 {-h}\nv {w} 0 {h}\nv {-w} 0 {h}\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
        "vn 0 -1 0\n"
        "usemtl plate\n"
        # Counter-clockwise seen from -y (the side the plate faces), and the
        # reverse, so that it shows from both sides.
        "f 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n"
        "f 1/1/1 3/3/1 2/2/1\nf 1/1/1 4/4/1 3/3/1\n"
    )
    return obj


def _visual(plant: MultibodyPlant, body, X_BG: RigidTransform, shape, name: str, rgba: Rgba) -> None:
    geometry = GeometryInstance(X_BG, shape, name)
    props = IllustrationProperties()
    props.AddProperty("phong", "diffuse", rgba)
    geometry.set_illustration_properties(props)
    plant.RegisterVisualGeometry(body, geometry)


def build_replay_scene(
    builder: DiagramBuilder,
    *,
    controllers: Sequence[str],
    asset_folder: Path,
    top_z: float | None = None,
) -> ReplayScene:
    """Adds a SceneGraph holding one shaded, labelled acrobot on its stand, with
    a tip trail, per controller.

    Args:
        builder: the viewer diagram's builder (a SceneGraph is added to it).
        controllers: controller names, in the order they stand along +y.
        asset_folder: an existing folder for the name plates' mesh files; it
            must outlive the viewers (Meldis reads the files when it loads).
        top_z: the highest point any acrobot reaches in the replay, m (see
            :func:`motion_top`); the plates float ``LABEL_CLEARANCE_M`` above
            it. Default: the upright acrobot's tip.

    Raises:
        ValueError: no controller, or a name given twice.
    """
    controllers = list(controllers)
    if not controllers:
        raise ValueError("no controller to show")
    if len(set(controllers)) != len(controllers):
        raise ValueError(f"controllers listed twice: {controllers!r}")
    scene_graph = builder.AddSystem(SceneGraph())
    scene_graph.set_name("viewer_scene_graph")
    plant = MultibodyPlant(time_step=0.0)
    plant.set_name("viewer_plant")
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    instances, offsets, shades, trails, colours, tips = {}, {}, {}, {}, {}, {}
    facing = _plate_orientation()
    reach = upright_height()
    floor = -(reach + FLOOR_CLEARANCE_M)
    plate_z = (reach if top_z is None else max(float(top_z), 0.0)) + LABEL_CLEARANCE_M + LABEL_SIZE_M[1] / 2.0
    for i, name in enumerate(controllers):
        (instance,) = Parser(plant, model_name_prefix=name).AddModels(str(model_file()))
        y = offsets[name] = offset_y(i, len(controllers))
        # The URDF welds its base to the world at the origin; re-weld it at the offset.
        plant.RemoveJoint(plant.GetJointByName("base_weld", instance))
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base", instance), RigidTransform([0.0, y, 0.0]))
        instances[name] = instance
        dark, light = link_shades(name, i)
        shades[name] = (_rgba(dark), _rgba(light))
        colours[name] = _rgba(controller_colour(name, i))
        link1 = plant.GetBodyByName("link1", instance)
        # Joint markers on link 1: the shoulder at its origin, the elbow where the elbow joint sits.
        X_1E = plant.GetJointByName("elbow", instance).frame_on_parent().GetFixedPoseInBodyFrame()
        joint = _rgba(JOINT_RGB)
        _visual(plant, link1, RigidTransform(), Sphere(JOINT_MARKER_RADIUS_M), f"{name}_shoulder_marker", joint)
        _visual(plant, link1, X_1E, Sphere(JOINT_MARKER_RADIUS_M), f"{name}_elbow_marker", joint)
        # The stand: a post behind the pivot's axle (+y, away from the camera) down to the floor, and a foot.
        post_y = y + 0.16
        height = -floor
        stand = _rgba(STAND_RGB)
        world = plant.world_body()
        _visual(plant, world, RigidTransform([0, post_y, -height / 2]), Box(0.06, 0.06, height), f"{name}_post", stand)
        _visual(plant, world, RigidTransform([0, post_y, floor + 0.02]), Box(0.6, 0.4, 0.04), f"{name}_foot", stand)
        plate = _name_plate(asset_folder, name, controller_colour(name, i))
        # No diffuse colour: the viewers then paint the plate with its texture.
        plate_geometry = GeometryInstance(
            RigidTransform(facing, [0.0, y, plate_z]), Mesh(str(plate)), f"{name}_name_plate"
        )
        plate_geometry.set_illustration_properties(IllustrationProperties())
        plant.RegisterVisualGeometry(world, plate_geometry)
        # The trail: free bodies (posed by the replay, never simulated), newest first.
        trail = plant.AddModelInstance(trail_instance_name(name))
        trails[name] = []
        for j in range(TRAIL_BEADS):
            f = j / max(TRAIL_BEADS - 1, 1)
            radius = TRAIL_RADIUS_M[0] + f * (TRAIL_RADIUS_M[1] - TRAIL_RADIUS_M[0])
            alpha = TRAIL_ALPHA[0] + f * (TRAIL_ALPHA[1] - TRAIL_ALPHA[0])
            bead = plant.AddRigidBody(f"bead{j}", trail, SpatialInertia.SolidSphereWithMass(1e-3, radius))
            _visual(plant, bead, RigidTransform(), Sphere(radius), f"{name}_bead{j}", _rgba(light, alpha))
            trails[name].append(bead)
    # The floor: one slab under the whole row, its top face at floor_z.
    half_row = SPACING_M * (len(controllers) - 1) / 2.0
    _visual(
        plant,
        plant.world_body(),
        RigidTransform([0.0, 0.0, floor - 0.01]),
        Box(2 * reach + 2.0, 2 * half_row + 2.0, 0.02),
        "floor",
        _rgba(FLOOR_RGB),
    )
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    for name, instance in instances.items():
        for link, shade in zip(("link1", "link2"), shades[name], strict=True):
            for geometry_id in plant.GetVisualGeometriesForBody(plant.GetBodyByName(link, instance)):
                if not isinstance(inspector.GetShape(geometry_id), Cylinder):
                    continue  # the joint markers keep their colour
                # The viewers draw the link thicker than the URDF's cylinder, along
                # the same axis and of the same length, in its shade; the URDF's
                # cylinder stays (the lengths are read from it) but is not drawn.
                cylinder = inspector.GetShape(geometry_id)
                drawn = GeometryInstance(
                    inspector.GetPoseInFrame(geometry_id),
                    Cylinder(max(LINK_RADIUS_M, cylinder.radius()), cylinder.length()),
                    f"{name}_{link}_drawn",
                )
                props = IllustrationProperties()
                props.AddProperty("phong", "diffuse", shade)
                drawn.set_illustration_properties(props)
                scene_graph.RemoveRole(plant.get_source_id(), geometry_id, Role.kIllustration)
                frame_id = plant.GetBodyFrameIdOrThrow(plant.GetBodyByName(link, instance).index())
                scene_graph.RegisterGeometry(plant.get_source_id(), frame_id, drawn)
        body, _, p_tip = link_segments(plant, scene_graph, instances[name])[-1]
        tips[name] = (body, p_tip)
    return ReplayScene(
        plant=plant,
        scene_graph=scene_graph,
        instances=instances,
        offsets_y=offsets,
        colours=colours,
        shades=shades,
        trails=trails,
        floor_z=floor,
        plate_z=plate_z,
        tip=tips,
    )


def upright_height() -> float:
    """Height of the upright acrobot's highest point above its shoulder, m, from
    the URDF's link geometry (L1 + L2 for the Spong acrobot): its reach."""
    from acrobot_drake.plant import add_plant_with_scene_graph

    plant, scene_graph = add_plant_with_scene_graph(DiagramBuilder())
    context = plant.CreateDefaultContext()  # q = 0: upright
    instance = plant.GetModelInstanceByName("acrobot")
    heights = [
        plant.EvalBodyPoseInWorld(context, body).multiply(p)[2]
        for body, *ends in link_segments(plant, scene_graph, instance)
        for p in ends
    ]
    return float(max(heights))


def acrobot_points(public_states: np.ndarray) -> np.ndarray:
    """Shoulder, elbow and tip of one acrobot at each public state, relative to its pivot.

    Args:
        public_states: (K, 4) [q1, q1dot, q2, q2dot], rad and rad/s.

    Returns:
        (K, 3, 3): for each state the (x, y, z) of the shoulder, the elbow and
        the tip, m, from the URDF plant's kinematics and link geometry.
    """
    from acrobot_drake.plant import add_plant_with_scene_graph

    plant, scene_graph = add_plant_with_scene_graph(DiagramBuilder())
    context = plant.CreateDefaultContext()
    instance = plant.GetModelInstanceByName("acrobot")
    (b1, s1, e1), (b2, _, e2) = link_segments(plant, scene_graph, instance)
    out = np.empty((len(public_states), 3, 3))
    for k, x in enumerate(np.asarray(public_states, dtype=float)):
        plant.SetPositionsAndVelocities(context, to_drake(x))
        X1, X2 = plant.EvalBodyPoseInWorld(context, b1), plant.EvalBodyPoseInWorld(context, b2)
        out[k] = [X1.multiply(s1), X1.multiply(e1), X2.multiply(e2)]
    return out


def motion_top(trajectories: dict[str, Trajectory]) -> float:
    """The highest z (m, relative to the pivots) any elbow or tip reaches in the logs."""
    return float(max(acrobot_points(_with_final(tr))[:, 1:, 2].max() for tr in trajectories.values()))


def _with_final(tr: Trajectory) -> np.ndarray:
    return np.vstack([tr.x, tr.x_final])


def _plate_orientation() -> RotationMatrix:
    """Turns the plates (which face -y) about z to face the Meshcat camera."""
    dx, dy, _ = CAMERA_DIRECTION
    return RotationMatrix.MakeZRotation(math.atan2(dx, -dy))


def _period(trajectories: dict[str, Trajectory], dt: float | None) -> float:
    if dt is not None:
        return float(dt)
    longest = max(trajectories.values(), key=lambda tr: tr.t.size)
    if longest.t.size < 2:
        raise ValueError("a one-step log does not give its period: pass dt")
    return float(longest.t[1] - longest.t[0])


def aligned_states(
    trajectories: dict[str, Trajectory], *, dt: float | None = None
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Every log on the longest log's times, angles unwrapped.

    A run stopped early (``stopped_at``: a runaway, or an early stop) holds its
    final state from its end on, so that every acrobot stays in the scene.
    Angles are unwrapped in time (the logs wrap them into [-pi, pi]), so
    interpolation between samples never spins an acrobot the long way round.

    Returns:
        (times (K+1,), controller -> public states (K+1, 4)): t_k = k dt of the
        longest log and its end time.

    Raises:
        ValueError: a log not sampled at the longest log's times.
    """
    names = list(trajectories)
    longest = max(trajectories.values(), key=lambda tr: tr.t.size)
    times = np.append(longest.t, longest.t[-1] + _period(trajectories, dt))
    public = {}
    for name in names:
        tr = trajectories[name]
        n = tr.t.size
        if n > longest.t.size or not np.array_equal(tr.t, longest.t[:n]):
            raise ValueError(f"log of {name!r} is not sampled at the times of {longest.controller!r}")
        x = np.vstack([tr.x, np.repeat(tr.x_final[None, :], times.size - n, axis=0)])
        for i in ANGLE_INDICES:
            x[:, i] = np.unwrap(x[:, i])
        public[name] = x
    return times, public


def replay_states(
    scene: ReplayScene, trajectories: dict[str, Trajectory], *, dt: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The viewer plant's state at every logged instant.

    The public states (:func:`aligned_states`) are converted to Drake's order by
    :func:`acrobot_drake.state.to_drake` and placed into the plant's full
    state through the plant (per model instance). Trail bead j of a controller
    sits where its tip was j * ``TRAIL_STEP_S`` earlier (rounded to whole
    samples; at the start, where the tip was at t = 0).

    Args:
        dt: the control period, s; by default the logs' first step (needed for
            a log of one step).

    Returns:
        (times (K+1,), states (n, K+1)): t_k = k dt and the end time, with the
        logged x_k and the final state; n = the plant's number of states.

    Raises:
        ValueError: a controller without an acrobot, or logs of different times.
    """
    names = list(trajectories)
    if set(names) != set(scene.instances):
        raise ValueError(f"trajectories of {sorted(names)} but acrobots of {sorted(scene.instances)}")
    times, public = aligned_states(trajectories, dt=dt)
    period = _period(trajectories, dt)
    context = scene.plant.CreateDefaultContext()
    states = np.empty((scene.plant.num_multibody_states(), times.size))
    tips = {name: np.empty((times.size, 3)) for name in names}
    for k in range(times.size):
        for name in names:
            scene.plant.SetPositionsAndVelocities(context, scene.instances[name], to_drake(public[name][k]))
            body, p_tip = scene.tip[name]
            tips[name][k] = scene.plant.EvalBodyPoseInWorld(context, body).multiply(p_tip)
        states[:, k] = scene.plant.GetPositionsAndVelocities(context)
    lag = max(1, round(TRAIL_STEP_S / period))
    for k in range(times.size):
        for name in names:
            for j, bead in enumerate(scene.trails.get(name, [])):
                scene.plant.SetFreeBodyPose(context, bead, RigidTransform(tips[name][max(k - j * lag, 0)]))
        # Only the beads changed: the acrobots' positions are rewritten from the first pass.
        for name in names:
            scene.plant.SetPositionsAndVelocities(context, scene.instances[name], to_drake(public[name][k]))
        states[:, k] = scene.plant.GetPositionsAndVelocities(context)
    return times, states


@dataclasses.dataclass
class Replay:
    """A built viewer diagram, ready to play.

    Attributes:
        simulator: advances the replay; its time is the simulated time of the logs.
        end_time: the last logged instant, s.
        scene: the acrobots.
        meshcat_visualizer: the MeshcatVisualizer, if one was added.
        times, states: the replayed states (see :func:`replay_states`).
        camera: (camera position, target), m, world frame, chosen from the scene's extent.
    """

    simulator: Simulator
    end_time: float
    scene: ReplayScene
    meshcat_visualizer: MeshcatVisualizer | None
    times: np.ndarray | None = None
    states: np.ndarray | None = None
    camera: tuple[np.ndarray, np.ndarray] | None = None


def build_replay(
    trajectories: dict[str, Trajectory],
    *,
    asset_folder: Path,
    lcm=None,
    meshcat: Meshcat | None = None,
    dt: float | None = None,
    aspect: float = 1.0,
) -> Replay:
    """Builds the viewer diagram replaying ``trajectories``.

    Args:
        trajectories: controller name -> its logged run (all of one scenario).
        asset_folder: an existing folder for the name plates (see
            :func:`build_replay_scene`).
        lcm: a DrakeLcm to publish on (Meldis listens), or None.
        meshcat: a Meshcat to draw in, or None; its camera is aimed so that the
            whole scene over the whole replay is in view
            (:func:`acrobot_drake.viz.camera.camera_pose`) and its grid moved to the floor.
        dt: the control period, s (see :func:`replay_states`).
        aspect: the Meshcat view's width / height the camera is chosen for.
    """
    from acrobot_drake.viz.camera import camera_pose, scene_box

    builder = DiagramBuilder()
    _, public = aligned_states(trajectories, dt=dt)
    top = max(float(acrobot_points(x)[:, 1:, 2].max()) for x in public.values())
    scene = build_replay_scene(builder, controllers=list(trajectories), asset_folder=asset_folder, top_z=top)
    times, states = replay_states(scene, trajectories, dt=dt)
    source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(times, states)))
    source.set_name("logged_states")
    to_pose = builder.AddSystem(MultibodyPositionToGeometryPose(scene.plant, input_multibody_state=True))
    builder.Connect(source.get_output_port(), to_pose.get_input_port())
    builder.Connect(to_pose.get_output_port(), scene.scene_graph.get_source_pose_port(scene.plant.get_source_id()))
    if lcm is not None:
        DrakeVisualizer.AddToBuilder(
            builder=builder,
            scene_graph=scene.scene_graph,
            lcm=lcm,
            params=DrakeVisualizerParams(publish_period=PUBLISH_PERIOD_S),
        )
    camera = camera_pose(*scene_box(scene, states), aspect=aspect)
    visualizer = None
    if meshcat is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder, scene.scene_graph, meshcat, MeshcatVisualizerParams(publish_period=PUBLISH_PERIOD_S)
        )
        meshcat.SetCameraPose(camera_in_world=camera[0], target_in_world=camera[1])
        # Meshcat's grid (at z = 0 by default) on the floor, a hair above the slab so that they do not flicker.
        meshcat.SetTransform("/Grid", RigidTransform([0.0, 0.0, scene.floor_z + 0.002]))
        meshcat.SetProperty("/Axes", "visible", False)  # the world triad would stand among the pivots
    diagram = builder.Build()
    diagram.set_name("replay")
    return Replay(
        simulator=Simulator(diagram),
        end_time=float(times[-1]),
        scene=scene,
        meshcat_visualizer=visualizer,
        times=times,
        states=states,
        camera=camera,
    )


def play(replay: Replay, *, realtime_rate: float) -> None:
    """Plays the whole replay from t = 0.

    Args:
        realtime_rate: 1 paces it in real time (for a person watching); 0 runs
            it as fast as possible (for a recording).
    """
    replay.simulator.set_target_realtime_rate(realtime_rate)
    replay.simulator.Initialize()
    replay.simulator.AdvanceTo(replay.end_time)


def show_in_meldis(
    trajectories: dict[str, Trajectory], *, lcm, realtime_rate: float = 1.0, dt: float | None = None
) -> None:
    """Publishes the side-by-side replay on ``lcm`` for Meldis, in real time.

    LCM publishes whether or not anyone listens, so this runs the same with no
    Meldis.
    """
    with tempfile.TemporaryDirectory(prefix="acrobot-replay-") as folder:
        play(build_replay(trajectories, asset_folder=Path(folder), lcm=lcm, dt=dt), realtime_rate=realtime_rate)


def show_in_meshcat(
    trajectories: dict[str, Trajectory], *, meshcat: Meshcat, realtime_rate: float = 1.0, dt: float | None = None
) -> None:
    """Plays the replay in ``meshcat`` in real time, then leaves it there as a
    recording (Meshcat's Animations controls replay it)."""
    with tempfile.TemporaryDirectory(prefix="acrobot-replay-") as folder:
        replay = build_replay(trajectories, asset_folder=Path(folder), meshcat=meshcat, dt=dt, aspect=MESHCAT_ASPECT)
        replay.meshcat_visualizer.StartRecording(set_transforms_while_recording=True)
        play(replay, realtime_rate=realtime_rate)
        replay.meshcat_visualizer.StopRecording()
        replay.meshcat_visualizer.PublishRecording()


#: The width / height of the replay page's 3-D view its camera is chosen for:
#: the view is the window less the trace panel and the control bar
#: (:mod:`acrobot_drake.viz.page`), 560 x 644 pixels in a 1000 x 700 window.
PAGE_ASPECT: float = 0.85
#: The same for a live Meshcat window (a browser tab, wider than tall).
MESHCAT_ASPECT: float = 1.3


def replay_html(trajectories: dict[str, Trajectory], *, dt: float | None = None, torque_limit: float = math.inf) -> str:
    """A self-contained HTML page replaying the comparison: Meshcat's static
    page with a control bar (play/pause, restart, speed, a time slider and the
    simulated time) and, beside the 3-D view, q1, q2, u and any other per-step
    signal against time for every controller with a cursor that follows the
    replay (:func:`acrobot_drake.viz.page.decorate`).

    The replay is recorded as fast as possible at ``PUBLISH_PERIOD_S`` into a
    private Meshcat, published as its animation, and exported with every
    asset (three.js, the geometry, the name plates) inside the page, so it
    plays offline.

    Args:
        torque_limit: the motor's limit, N*m, drawn as a band on the torque
            trace (none when infinite).
    """
    from acrobot_drake.viz.page import decorate

    drake_log = logging.getLogger("drake")
    level = drake_log.level
    drake_log.setLevel(logging.WARNING)  # not "Meshcat listening at ...": nobody is to connect
    try:
        meshcat = Meshcat()
    finally:
        drake_log.setLevel(level)
    with tempfile.TemporaryDirectory(prefix="acrobot-replay-") as folder:
        replay = build_replay(trajectories, asset_folder=Path(folder), meshcat=meshcat, dt=dt, aspect=PAGE_ASPECT)
        replay.meshcat_visualizer.StartRecording(set_transforms_while_recording=False)
        play(replay, realtime_rate=0.0)
        replay.meshcat_visualizer.StopRecording()
        replay.meshcat_visualizer.PublishRecording()
        html = meshcat.StaticHtml()
    return decorate(html, trajectories, end_time=replay.end_time, torque_limit=torque_limit)


def legend_text(trajectories: dict[str, Trajectory]) -> str:
    """One line per controller: its colour and its links' shades (hex), its
    offset along y, its name."""

    def hex_of(rgb):
        return "#{:02x}{:02x}{:02x}".format(*(round(255 * c) for c in rgb))

    lines = []
    for i, name in enumerate(trajectories):
        dark, light = link_shades(name, i)
        y = offset_y(i, len(trajectories))
        lines.append(
            f"  {name}: colour {hex_of(controller_colour(name, i))} (link 1 {hex_of(dark)}, link 2 {hex_of(light)}), "
            f"base at y = {y:+g} m ({instance_name(name)})"
        )
    return "\n".join(lines)


#: File suffixes :func:`write_animation` can write.
ANIMATION_SUFFIXES: tuple[str, ...] = (".gif", ".mp4")


def link_segments(plant: MultibodyPlant, scene_graph: SceneGraph, instance) -> list[tuple]:
    """(body, p_B_start, p_B_end) of each link's cylinder, read from its visual
    geometry: the drawing takes its lengths from the model, never a constant."""
    from pydrake.geometry import Cylinder

    inspector = scene_graph.model_inspector()
    segments = []
    for name in LINK_NAMES:
        body = plant.GetBodyByName(name, instance)
        for geometry_id in plant.GetVisualGeometriesForBody(body):
            shape = inspector.GetShape(geometry_id)
            if isinstance(shape, Cylinder) and name != "base":
                X_BG = inspector.GetPoseInFrame(geometry_id)
                half = np.array([0.0, 0.0, shape.length() / 2.0])
                segments.append((body, X_BG.multiply(-half), X_BG.multiply(half)))
    return segments
