"""Watching a comparison: every controller's acrobot side by side, replayed from the logs.

The simulations run first, as fast as possible, and log one public state per
control step (:class:`acrobot_drake.loop.Trajectory`). This module replays
those logs in a separate *viewer* diagram, so that all controllers move at once
in one scene and in simulated time::

    TrajectorySource (Drake-order states of every acrobot, first-order hold)
        -> MultibodyPositionToGeometryPose -> SceneGraph -> DrakeVisualizer (LCM, Meldis)
                                                        -> MeshcatVisualizer (live or recorded)

The viewer plant holds one acrobot model instance per controller, parsed from
``models/acrobot.urdf`` under the controller's name as a scope (instance
``lqr::acrobot``, bodies ``lqr::acrobot::link1`` in the viewers' scene trees).
Acrobot i's base is welded at y = :func:`offset_y`: ``SPACING_M`` apart along
the joint axis (y), the row centred on y = 0, so that each swings in its own
x-z plane. Both links of an acrobot take the controller's colour (the colours
of :mod:`acrobot_drake.results.plots`), and a name plate (a textured quad with the
controller's name in its colour) floats above it. The viewer plant is never
simulated: it only turns positions into poses. Lengths (the acrobot's height,
the links drawn in the animation) are read from the model's geometry.

A legend in three forms, because no single one reaches every viewer:

- the name plates, in the scene itself (Meshcat, Meldis, the replay page);
- the controller's name in every link's path of the scene tree (Meshcat's and
  Meldis's control panel lists ``lqr::acrobot``);
- :func:`legend_text`, printed by ``compare`` (colour, controller, offset).

The matplotlib animation (:mod:`acrobot_drake.viz.animation`) draws the same
acrobots from the side.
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
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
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
#: Height of the name plates' centres above the upright acrobot's tip, m.
LABEL_CLEARANCE_M: float = 0.5
#: Name plate size (width, height), m.
LABEL_SIZE_M: tuple[float, float] = (0.9, 0.3)
#: The viewers' publish period, s (64 frames per simulated second).
PUBLISH_PERIOD_S: float = 1.0 / 64.0
#: The links whose geometry every acrobot shows (the URDF's bodies with visuals).
LINK_NAMES: tuple[str, ...] = ("base", "link1", "link2")
#: The Meshcat camera looks at the middle of the row of acrobots from this
#: direction (unit vector after normalising): mostly across the swing plane
#: (-y), turned 40 degrees toward +x so that the acrobots stand apart on screen.
CAMERA_DIRECTION: tuple[float, float, float] = (math.sin(math.radians(40)), -math.cos(math.radians(40)), 0.12)
#: Camera distance from the row's centre, m.
CAMERA_DISTANCE_M: float = 5.5


def meldis_camera_file() -> Path:
    """Meldis's ``--meshcat-params`` file that aims its camera at the row of acrobots."""
    return Path(__file__).resolve().parent / "meldis_camera.yaml"


def offset_y(index: int, count: int) -> float:
    """The y position of acrobot ``index`` of ``count``, m: ``SPACING_M`` apart,
    the row centred on y = 0 (where Meldis's camera looks)."""
    return SPACING_M * (index - (count - 1) / 2.0)


def instance_name(controller: str) -> str:
    """The viewer plant's model instance name of a controller's acrobot."""
    return f"{controller}::acrobot"


@dataclasses.dataclass
class ReplayScene:
    """The viewer plant, its SceneGraph and the acrobot of each controller.

    Attributes:
        plant: finalised MultibodyPlant holding one acrobot per controller; not in
            any diagram (only :class:`MultibodyPositionToGeometryPose` uses it).
        scene_graph: the SceneGraph the plant's geometry is registered with.
        instances: controller name -> its model instance.
        offsets_y: controller name -> its base's y position, m.
        colours: controller name -> Rgba of its links and plate text.
    """

    plant: MultibodyPlant
    scene_graph: SceneGraph
    instances: dict
    offsets_y: dict[str, float]
    colours: dict[str, Rgba]


def _rgba(controller: str, index: int) -> Rgba:
    r, g, b = controller_colour(controller, index)
    return Rgba(r, g, b, 1.0)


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
    fig.add_artist(plt.Rectangle((0.02, 0.04), 0.96, 0.92, fill=False, edgecolor=rgb, linewidth=8))
    text = fig.text(0.5, 0.5, controller, ha="center", va="center", color=rgb, fontsize=120, fontweight="bold")
    # Shrink long names to fit inside the border.
    extent = text.get_window_extent(fig.canvas.get_renderer())
    text.set_fontsize(120 * min(1.0, 0.85 * fig.bbox.width / extent.width))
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


def build_replay_scene(builder: DiagramBuilder, *, controllers: Sequence[str], asset_folder: Path) -> ReplayScene:
    """Adds a SceneGraph holding one coloured, labelled acrobot per controller.

    Args:
        builder: the viewer diagram's builder (a SceneGraph is added to it).
        controllers: controller names, in the order they stand along +y.
        asset_folder: an existing folder for the name plates' mesh files; it
            must outlive the viewers (Meldis reads the files when it loads).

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
    instances, offsets = {}, {}
    facing = _plate_orientation()
    plate_z = upright_height() + LABEL_CLEARANCE_M
    for i, name in enumerate(controllers):
        (instance,) = Parser(plant, model_name_prefix=name).AddModels(str(model_file()))
        offsets[name] = offset_y(i, len(controllers))
        # The URDF welds its base to the world at the origin; re-weld it at the offset.
        plant.RemoveJoint(plant.GetJointByName("base_weld", instance))
        plant.WeldFrames(
            plant.world_frame(), plant.GetFrameByName("base", instance), RigidTransform([0.0, offsets[name], 0.0])
        )
        instances[name] = instance
        plate = _name_plate(asset_folder, name, controller_colour(name, i))
        # No diffuse colour: the viewers then paint the plate with its texture.
        plate_geometry = GeometryInstance(
            RigidTransform(facing, [0.0, offsets[name], plate_z]), Mesh(str(plate)), f"{name}_name_plate"
        )
        plate_geometry.set_illustration_properties(IllustrationProperties())
        plant.RegisterVisualGeometry(plant.world_body(), plate_geometry)
    plant.Finalize()
    colours = {name: _rgba(name, i) for i, name in enumerate(controllers)}
    inspector = scene_graph.model_inspector()
    for name, instance in instances.items():
        for body_index in plant.GetBodyIndices(instance):
            body = plant.get_body(body_index)
            if body.name() == "base":
                continue  # the pivot keeps the URDF's grey
            for geometry_id in plant.GetVisualGeometriesForBody(body):
                props = IllustrationProperties(inspector.GetIllustrationProperties(geometry_id))
                props.UpdateProperty("phong", "diffuse", colours[name])
                # Remove, then assign anew: a kReplace would warn about visualisers
                # that cannot exist yet.
                scene_graph.RemoveRole(plant.get_source_id(), geometry_id, Role.kIllustration)
                scene_graph.AssignRole(plant.get_source_id(), geometry_id, props)
    return ReplayScene(plant=plant, scene_graph=scene_graph, instances=instances, offsets_y=offsets, colours=colours)


def upright_height() -> float:
    """Height of the upright acrobot's highest point above its shoulder, m, from
    the URDF's link geometry (L1 + L2 for the Spong acrobot)."""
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


def _plate_orientation() -> RotationMatrix:
    """Turns the plates (which face -y) about z to face the Meshcat camera."""
    dx, dy, _ = CAMERA_DIRECTION
    return RotationMatrix.MakeZRotation(math.atan2(dx, -dy))


def _period(trajectories: dict[str, Trajectory], dt: float | None) -> float:
    first = next(iter(trajectories.values()))
    if dt is not None:
        return float(dt)
    if first.t.size < 2:
        raise ValueError("a one-step log does not give its period: pass dt")
    return float(first.t[1] - first.t[0])


def replay_states(
    scene: ReplayScene, trajectories: dict[str, Trajectory], *, dt: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The viewer plant's state at every logged instant.

    The public states are converted to Drake's order by
    :func:`acrobot_drake.state.to_drake` and placed into the plant's full
    state through the plant (per model instance). Angles are unwrapped in
    time first (the logs wrap them into [-pi, pi]), so interpolation between
    samples never spins an acrobot the long way round.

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
    first = trajectories[names[0]]
    times = np.append(first.t, first.t[-1] + _period(trajectories, dt))
    context = scene.plant.CreateDefaultContext()
    states = np.empty((scene.plant.num_multibody_states(), times.size))
    public = {}
    for name in names:
        tr = trajectories[name]
        if tr.t.shape != first.t.shape or not np.array_equal(tr.t, first.t):
            raise ValueError(f"log of {name!r} is not sampled at the times of {names[0]!r}")
        x = np.vstack([tr.x, tr.x_final])
        for i in ANGLE_INDICES:
            x[:, i] = np.unwrap(x[:, i])
        public[name] = x
    for k in range(times.size):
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
    """

    simulator: Simulator
    end_time: float
    scene: ReplayScene
    meshcat_visualizer: MeshcatVisualizer | None


def build_replay(
    trajectories: dict[str, Trajectory],
    *,
    asset_folder: Path,
    lcm=None,
    meshcat: Meshcat | None = None,
    dt: float | None = None,
) -> Replay:
    """Builds the viewer diagram replaying ``trajectories``.

    Args:
        trajectories: controller name -> its logged run (all of one scenario).
        asset_folder: an existing folder for the name plates (see
            :func:`build_replay_scene`).
        lcm: a DrakeLcm to publish on (Meldis listens), or None.
        meshcat: a Meshcat to draw in, or None.
        dt: the control period, s (see :func:`replay_states`).
    """
    builder = DiagramBuilder()
    scene = build_replay_scene(builder, controllers=list(trajectories), asset_folder=asset_folder)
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
    visualizer = None
    if meshcat is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder, scene.scene_graph, meshcat, MeshcatVisualizerParams(publish_period=PUBLISH_PERIOD_S)
        )
        _aim_camera(meshcat, scene)
    diagram = builder.Build()
    diagram.set_name("replay")
    return Replay(simulator=Simulator(diagram), end_time=float(times[-1]), scene=scene, meshcat_visualizer=visualizer)


def _aim_camera(meshcat: Meshcat, scene: ReplayScene) -> None:
    ys = list(scene.offsets_y.values())
    target = np.array([0.0, 0.5 * (min(ys) + max(ys)), 1.5])
    direction = np.asarray(CAMERA_DIRECTION) / np.linalg.norm(CAMERA_DIRECTION)
    meshcat.SetCameraPose(camera_in_world=target + CAMERA_DISTANCE_M * direction, target_in_world=target)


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
        replay = build_replay(trajectories, asset_folder=Path(folder), meshcat=meshcat, dt=dt)
        replay.meshcat_visualizer.StartRecording(set_transforms_while_recording=True)
        play(replay, realtime_rate=realtime_rate)
        replay.meshcat_visualizer.StopRecording()
        replay.meshcat_visualizer.PublishRecording()


def replay_html(trajectories: dict[str, Trajectory], *, dt: float | None = None) -> str:
    """A self-contained HTML page replaying the comparison (Meshcat's static page).

    The replay is recorded as fast as possible at ``PUBLISH_PERIOD_S`` into a
    private Meshcat, published as its animation, and exported with every
    asset (three.js, the geometry, the name plates) inside the page, so it
    plays offline.
    """
    drake_log = logging.getLogger("drake")
    level = drake_log.level
    drake_log.setLevel(logging.WARNING)  # not "Meshcat listening at ...": nobody is to connect
    try:
        meshcat = Meshcat()
    finally:
        drake_log.setLevel(level)
    with tempfile.TemporaryDirectory(prefix="acrobot-replay-") as folder:
        replay = build_replay(trajectories, asset_folder=Path(folder), meshcat=meshcat, dt=dt)
        replay.meshcat_visualizer.StartRecording(set_transforms_while_recording=False)
        play(replay, realtime_rate=0.0)
        replay.meshcat_visualizer.StopRecording()
        replay.meshcat_visualizer.PublishRecording()
        return meshcat.StaticHtml()


def legend_text(trajectories: dict[str, Trajectory]) -> str:
    """One line per controller: its colour (hex), its offset along y, its name."""
    lines = []
    for i, name in enumerate(trajectories):
        r, g, b = controller_colour(name, i)
        hex_colour = "#{:02x}{:02x}{:02x}".format(*(round(255 * c) for c in (r, g, b)))
        y = offset_y(i, len(trajectories))
        lines.append(f"  {name}: colour {hex_colour}, base at y = {y:+g} m ({instance_name(name)})")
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
