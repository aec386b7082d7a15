"""--meldis: the scene reaches LCM (in-process ``memq://``, no network)."""

import dataclasses

from drake import lcmt_viewer_draw, lcmt_viewer_load_robot
from pydrake.lcm import DrakeLcm

from acrobot_drake.controllers import make_controller
from acrobot_drake.simulate import simulate


def test_simulation_publishes_load_and_draw_messages_for_every_link(scenario, design):
    lcm = DrakeLcm("memq://")
    loads, draws = [], []
    lcm.Subscribe("DRAKE_VIEWER_LOAD_ROBOT", lambda data: loads.append(lcmt_viewer_load_robot.decode(data)))
    lcm.Subscribe("DRAKE_VIEWER_DRAW", lambda data: draws.append(lcmt_viewer_draw.decode(data)))
    sc = dataclasses.replace(scenario, duration=0.2)
    simulate(scenario=sc, controller=make_controller("lqr", design=design, scenario=sc), meldis_lcm=lcm)
    while lcm.HandleSubscriptions(0) > 0:
        pass
    assert loads, "no load message"
    loaded = {link.name.split("::")[-1] for link in loads[0].link}
    assert {"base", "link1", "link2"} <= loaded, loaded
    # DrakeVisualizer draws at 1/64 s by default over 0.2 s: several frames,
    # each posing all three links.
    assert len(draws) >= 5
    assert {name.split("::")[-1] for name in draws[-1].link_name} >= {"link1", "link2"}
