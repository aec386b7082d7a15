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

from __future__ import annotations

from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia

from acrobot_drake.scenario import ModelErrorConfig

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
