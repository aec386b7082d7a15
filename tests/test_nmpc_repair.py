"""The RTI's plan repair: a plan whose linear predictions drifted from the model is re-simulated
before it is linearised, so the Riccati recursion of a falling run stays finite (no reset)."""

from __future__ import annotations

import numpy as np
import pytest

from acrobot_drake.nmpc import rti
from acrobot_drake.nmpc.model import AcrobotModel
from acrobot_drake.nmpc.rti import RtiMemory, RtiNmpc

Q = np.diag([10.0, 1.0, 10.0, 1.0])  # the project's weights per dt = 0.01 s
R = 1.0
LIMIT = 3.0  # N*m

# The first 25 measured states (public order, rad and rad/s, 6 significant digits) of
# `python -m acrobot_drake.compare --controllers nmpc --x0 -0.25 0 0.615 0 --torque-limit 3
# --duration 2`, before the repair: the limit is active over the whole horizon from step 0, and at
# step 24 (inside the sweeps' 1 rad rule) the Riccati recursion of the linearisation overflowed
# (the plan's predicted tail had reached |x| ~ 3e3 and defects ~ 3e19), a reset.
FALLING = np.array(
    [
        [-0.25, 0.0, 0.615, 0.0],
        [-0.250057, -0.0114136, 0.615111, 0.0221956],
        [-0.250228, -0.0228485, 0.615444, 0.044431],
        [-0.250514, -0.0343262, 0.616, 0.0667458],
        [-0.250915, -0.0458681, 0.616779, 0.0891796],
        [-0.251432, -0.0574954, 0.617784, 0.111772],
        [-0.252065, -0.0692294, 0.619015, 0.134562],
        [-0.252817, -0.0810913, 0.620476, 0.15759],
        [-0.253688, -0.0931021, 0.622168, 0.180893],
        [-0.254679, -0.105283, 0.624095, 0.204511],
        [-0.255794, -0.117654, 0.62626, 0.228481],
        [-0.257033, -0.130237, 0.628666, 0.252842],
        [-0.258399, -0.143051, 0.631318, 0.277631],
        [-0.259895, -0.156117, 0.63422, 0.302884],
        [-0.261523, -0.169455, 0.637377, 0.328638],
        [-0.263285, -0.183084, 0.640795, 0.354927],
        [-0.265185, -0.197024, 0.644478, 0.381786],
        [-0.267227, -0.211293, 0.648432, 0.409249],
        [-0.269412, -0.22591, 0.652665, 0.437348],
        [-0.271746, -0.240892, 0.657181, 0.466114],
        [-0.274785, -0.366677, 0.663097, 0.716563],
        [-0.279076, -0.491252, 0.671504, 0.964479],
        [-0.284604, -0.614201, 0.682375, 1.20899],
        [-0.290818, -0.628709, 0.6946, 1.2363],
        [-0.297182, -0.644118, 0.707106, 1.26523],
    ]
)


@pytest.fixture(scope="module")
def model():
    return AcrobotModel.from_plant()


@pytest.fixture(scope="module")
def nmpc(model):
    return RtiNmpc(model=model, Q=Q, R=R, torque_limit=LIMIT)


def _replay(nmpc, states):
    memory, infos = None, []
    for x in states:
        with np.errstate(all="ignore"):  # the unrepaired run overflows on purpose
            _, memory, info = nmpc.step(x, memory)
        infos.append(info)
    return infos


def test_without_the_repair_the_falling_replay_resets_on_the_riccati_recursion(nmpc, monkeypatch):
    # The replay reproduces the failure the repair is for (else the next test proves nothing).
    monkeypatch.setattr(rti, "DEFECT_LIMIT", np.inf)
    infos = _replay(nmpc, FALLING)
    resets = [k for k, info in enumerate(infos) if info["reset"]]
    assert resets == [24]
    assert infos[24]["reset_reason"].startswith("non-finite or non-positive Riccati recursion")


def test_with_the_repair_the_falling_replay_never_resets_and_every_step_is_certified(nmpc):
    infos = _replay(nmpc, FALLING)
    assert not any(info["reset"] or info["fallback"] for info in infos)
    for info in infos:
        # The certificate's own tolerances (1e-9 relative), as the RTI accepts answers.
        assert info["kkt"]["primal"] <= 1e-9 * LIMIT and info["kkt"]["stationarity"] <= 1e-9
    # The repair is what changed step 24: its plan's tail was re-simulated.
    assert infos[24]["repaired"] > 0


def test_the_repair_replaces_the_tail_by_the_rk4_rollout_of_the_plans_inputs(nmpc, model):
    x = np.array([0.1, 0.0, -0.1, 0.0])
    plan = nmpc.lqr_rollout(x)
    X, U = plan.X.copy(), plan.U.copy()
    X[31] += np.array([0.0, 5.0, 0.0, -5.0])  # node 31: defects of 5 rad/s into and out of it
    F, G = model.rk4_step_and_jacobians(X[:-1], U, nmpc.intervals)
    X2, F2, G2, repaired = nmpc._repair(X, U, F, G)
    assert repaired == nmpc.N - 30  # the first bad defect is node 30's (into node 31)
    np.testing.assert_array_equal(X2[:31], X[:31])  # nodes up to the bad defect's start kept
    # Node 31 onward: the sequential RK4 rollout of U from node 30, i.e. the clipped-LQR rollout
    # itself (same arithmetic, so bit-identical up to the batched vs single-state evaluation:
    # 1e-12 absolute, rad and rad/s, is rounding).
    np.testing.assert_allclose(X2[31:], plan.X[31:], rtol=0, atol=1e-12)
    # The returned linearisation is that of the repaired plan, so its defects are rounding.
    assert np.max(np.abs(F2 - X2[1:])) <= 1e-12
    _, G_ref = model.rk4_step_and_jacobians(X2[:-1], U, nmpc.intervals)
    np.testing.assert_allclose(G2, G_ref, rtol=0, atol=1e-12)


def test_near_upright_the_repair_never_triggers(nmpc, model):
    # Inside the balancing region (at 3 N*m it is small) the shifted plan's defects are far below DEFECT_LIMIT: the fast
    # path (and every plan) is exactly the RTI's as before.
    x, memory = np.array([0.02, 0.0, 0.001, 0.01]), None  # the benchmark's x0
    for _ in range(500):  # 5 s, the benchmark's run
        u, memory, info = nmpc.step(x, memory)
        assert info["repaired"] == 0 and not info["reset"]
        for _ in range(10):
            x = model.rk4_step(x, u, nmpc.dt / 10)
    assert np.max(np.abs(x)) < 1e-3  # and it balanced (the benchmark measures |x(T)| ~ 7e-5)


def test_a_repaired_memory_is_plain_data(nmpc):
    # The repair acts inside the step on a copy: the caller's memory is not modified.
    memory = nmpc.lqr_rollout(np.array([0.1, 0.0, -0.1, 0.0]))
    memory.X[31] += 5.0
    before = memory.to_vector().copy()
    nmpc.step(memory.X[0], memory)
    np.testing.assert_array_equal(memory.to_vector(), before)
    assert isinstance(memory, RtiMemory)
