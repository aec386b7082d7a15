"""Model error: the simulated plant's link parameters scaled from the URDF's.

The controllers and the filter are designed on the nominal plant parsed from
``models/acrobot.urdf``; the simulated plant is parsed from the same file and
its parameters are then changed in its Context (MultibodyPlant parameters), so
the URDF stays the one source of nominal values. Per link:

    m   -> mass_scale * m
    Lc  -> com_scale * Lc            (the centre of mass moves along the link)
    Jc  -> mass_scale * inertia_scale * Jc   (central rotational inertia)

The upright stays an equilibrium (every centre of mass stays on the link axis).
"""

import dataclasses

from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia

from acrobot_drake.checks import check_vector
from acrobot_drake.loop.bus import LoopBus, LoopFeature


@dataclasses.dataclass
class ModelErrorConfig:
    """The simulated plant differs from the nominal URDF the controllers and
    the filter are designed on. Factors are applied to the parsed plant's
    parameters (MultibodyPlant context), per link [link 1, link 2]; 1 is nominal.

    Attributes:
        mass_scale: scales the link mass and its central inertia together (the
            same shape, denser material).
        com_scale: scales the joint-to-centre-of-mass distance Lc.
        inertia_scale: scales the central rotational inertia only.
    """

    mass_scale: list[float] = dataclasses.field(default_factory=lambda: [1.0, 1.0])
    com_scale: list[float] = dataclasses.field(default_factory=lambda: [1.0, 1.0])
    inertia_scale: list[float] = dataclasses.field(default_factory=lambda: [1.0, 1.0])

    @property
    def is_nominal(self) -> bool:
        return all(v == 1.0 for v in (*self.mass_scale, *self.com_scale, *self.inertia_scale))


#: The URDF bodies of link 1 and link 2.
LINK_BODIES: tuple[str, ...] = ("link1", "link2")


def apply_model_error(plant: MultibodyPlant, plant_context, config: ModelErrorConfig) -> None:
    """Scales the links' mass, centre of mass and inertia in ``plant_context``.

    Args:
        plant: the finalised simulated plant.
        plant_context: its context (changed in place).
        config: validated scale factors; all ones leaves the context untouched.
    """
    if config.is_nominal:
        return
    for i, name in enumerate(LINK_BODIES):
        body = plant.GetBodyByName(name)
        nominal = body.default_spatial_inertia()  # about the body origin (the joint)
        mass = nominal.get_mass()
        p_com = nominal.get_com()
        central = nominal.Shift(p_com).CalcRotationalInertia()  # about the centre of mass
        scale_m, scale_c, scale_j = config.mass_scale[i], config.com_scale[i], config.inertia_scale[i]
        scaled = SpatialInertia.MakeFromCentralInertia(
            mass=mass * scale_m, p_PScm_E=p_com * scale_c, I_SScm_E=central * (scale_m * scale_j)
        )
        body.SetSpatialInertiaInBodyFrame(plant_context, scaled)


class ModelError(LoopFeature):
    """Scenario field ``model_error``: set in the plant's Context before each run."""

    fields = ("model_error",)

    def validate(self, scenario) -> None:
        error = scenario.model_error
        for what in ("mass_scale", "com_scale", "inertia_scale"):
            check_vector(getattr(error, what), f"model_error.{what}", 2, positive=True)

    def configure(self, bus: LoopBus, root_context, scenario) -> None:
        apply_model_error(bus.plant, bus.plant.GetMyMutableContextFromRoot(root_context), scenario.model_error)
