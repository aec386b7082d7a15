"""Controllers as plug-ins: the registry of controller kinds.

Each module here defines one kind: its config dataclass, its Drake system (a
:class:`~acrobot_drake.controllers.base.DiscreteController`), and a
``KIND = ControllerKind(...)`` with its description, validation, report line
and plot style. :data:`KINDS` below is the one place that lists them; nothing
else in the package names a controller.

A scenario runs controller *instances* by name (``controllers: [lqr, mpc_n50]``).
A name is looked up in the scenario's ``controller_configs`` (name -> a config
with its kind as YAML tag, e.g. ``mpc_n50: !MpcConfig {horizon: 50}``); a name
not configured there is a kind's name and runs that kind's defaults.

Adding a controller: write its module (config, system, ``KIND``), add one line
to :data:`KINDS`, and a test (docs/architecture.md walks through it).
"""

import typing

from acrobot_drake.checks import ScenarioError
from acrobot_drake.controllers import lqr, mpc, mpc_paper, nmpc, passive, swingup
from acrobot_drake.controllers.base import ControllerKind, DiscreteController, Step

#: Every controller kind, by name, in the order --help lists them.
KINDS: dict[str, ControllerKind] = {
    kind.name: kind for kind in (lqr.KIND, mpc.KIND, mpc_paper.KIND, nmpc.KIND, passive.KIND, swingup.KIND)
}

#: The type of a scenario's ``controller_configs`` values: any kind's config
#: (a YAML value says which with its tag, the config's class name).
ControllerConfig = typing.Union[tuple(kind.config for kind in KINDS.values())]  # noqa: UP007

__all__ = ["KINDS", "ControllerConfig", "ControllerKind", "DiscreteController", "Step", "kind_of", "make_controller"]


def kind_of(config) -> ControllerKind:
    """The kind whose config class ``config`` is an instance of."""
    for kind in KINDS.values():
        if type(config) is kind.config:
            return kind
    raise TypeError(f"{type(config).__name__} is not the config of a registered controller kind")


def resolve(name: str, controller_configs: dict) -> tuple[ControllerKind, object]:
    """(kind, config) of the instance ``name``.

    Raises:
        ScenarioError: ``name`` is neither configured nor a kind's name.
    """
    if name in controller_configs:
        config = controller_configs[name]
        return kind_of(config), config
    if name in KINDS:
        return KINDS[name], KINDS[name].config()
    known = sorted(set(KINDS) | set(controller_configs))
    raise ScenarioError(
        f"unknown controller {name!r}; choose from {', '.join(known)} (or configure it under controller_configs)"
    )


def make_controller(name: str, *, design, scenario) -> DiscreteController:
    """Builds the named controller instance of a (validated) scenario."""
    kind, config = resolve(name, scenario.controller_configs)
    controller = kind.build(config, design=design, scenario=scenario)
    controller.set_name(name)
    return controller


#: Colours of instances that are not a kind's default one: tab10's colours
#: that no kind uses, so such an instance never looks like a kind's default.
INSTANCE_COLOURS: tuple[str, ...] = ("tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")


def style_of(name: str, index: int) -> dict:
    """Matplotlib style of instance ``name``: its kind's colour and line when
    the instance is the kind's default one (``mpc``), else colour number
    ``index`` (its place in the run) of :data:`INSTANCE_COLOURS`, solid."""
    if name in KINDS:
        return {"color": KINDS[name].color, "linestyle": KINDS[name].linestyle}
    return {"color": INSTANCE_COLOURS[index % len(INSTANCE_COLOURS)], "linestyle": "-"}
