"""The acrobot MultibodyPlant, parsed from ``models/acrobot.urdf``.

The URDF is the only source of the physical parameters; code that needs a mass
or a length asks the plant (see :func:`physical_parameters`).

Two plants are made from the same file, as in Drake's own acrobot examples:
a standalone continuous plant for linearisation (``Linearize`` fails on a plant
registered with a SceneGraph), and a plant registered with a SceneGraph inside
the simulation diagram, so that it can be visualised.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from acrobot_drake.state import to_drake

_MODEL_NAME = "acrobot.urdf"


def model_file() -> Path:
    """Path of the acrobot URDF.

    In a source checkout or an editable install this is ``<repo>/models/``; an
    installed wheel carries the same file as package ``acrobot_drake.models``.
    """
    checkout = Path(__file__).resolve().parents[1] / "models" / _MODEL_NAME
    if checkout.is_file():
        return checkout
    from importlib import resources

    packaged = resources.files("acrobot_drake.models") / _MODEL_NAME
    return Path(str(packaged))


def _add_model(plant: MultibodyPlant, model: Path | None) -> None:
    Parser(plant).AddModels(str(model or model_file()))
    plant.Finalize()


def make_plant(*, model: Path | None = None) -> MultibodyPlant:
    """A finalised continuous-time plant (time_step = 0), not registered with a
    SceneGraph: the one to linearise and to evaluate dynamics on."""
    plant = MultibodyPlant(time_step=0.0)
    _add_model(plant, model)
    return plant


def add_plant_with_scene_graph(builder: DiagramBuilder, *, model: Path | None = None):
    """Adds a continuous plant and a SceneGraph to ``builder``.

    Returns:
        (plant, scene_graph).
    """
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    plant.set_name("acrobot")
    _add_model(plant, model)
    return plant, scene_graph


def set_public_state(plant: MultibodyPlant, plant_context, x_public: np.ndarray) -> None:
    """Sets the plant's state from a public-order state [q1, q1dot, q2, q2dot]."""
    plant.SetPositionsAndVelocities(plant_context, to_drake(np.asarray(x_public, dtype=float)))


@dataclasses.dataclass(frozen=True)
class PhysicalParameters:
    """The acrobot's parameters as the plant holds them (SI units).

    Attributes:
        m1, m2: link masses, kg.
        L1: shoulder-to-elbow distance, m.
        Lc1, Lc2: joint-to-centre-of-mass distances, m.
        J1, J2: inertias about each centre of mass, about the joint axis, kg*m^2.
        g: gravitational acceleration, m/s^2 (Drake's default gravity field).
    """

    m1: float
    m2: float
    L1: float
    Lc1: float
    Lc2: float
    J1: float
    J2: float
    g: float


def physical_parameters(plant: MultibodyPlant) -> PhysicalParameters:
    """Reads the parameters back from a finalised plant (for reports and docs)."""
    link1 = plant.GetBodyByName("link1")
    link2 = plant.GetBodyByName("link2")
    elbow = plant.GetJointByName("elbow")
    L1 = float(elbow.frame_on_parent().GetFixedPoseInBodyFrame().translation()[2])
    inertia1 = link1.default_spatial_inertia().Shift(link1.default_com()).CalcRotationalInertia()
    inertia2 = link2.default_spatial_inertia().Shift(link2.default_com()).CalcRotationalInertia()
    return PhysicalParameters(
        m1=float(link1.default_mass()),
        m2=float(link2.default_mass()),
        L1=L1,
        Lc1=float(link1.default_com()[2]),
        Lc2=float(link2.default_com()[2]),
        J1=float(inertia1.get_moments()[1]),
        J2=float(inertia2.get_moments()[1]),
        g=float(-plant.gravity_field().gravity_vector()[2]),
    )
