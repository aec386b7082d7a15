"""The swing-up law (acrobot_drake.swingup): its model against Drake's plant, the energy law it
predicts, and a swing-up with hand-off to clipped LQR in the project's closed loop."""

import dataclasses
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput

from acrobot_drake.plant import make_plant, set_public_state
from acrobot_drake.state import to_public, wrap_angles
from acrobot_drake.swingup import SpongSwingUp, SwingUpGains, model_from_urdf
from acrobot_drake.swingup.law import SwingUpPolicy, TopEnergyAdapter
from acrobot_drake.swingup.starts import perturbed_starts

LIMIT = 5.0  # N*m


@pytest.fixture(scope="module")
def model():
    return model_from_urdf()


def _random_states(count, seed):
    rng = np.random.default_rng(seed)
    return np.column_stack(
        [
            rng.uniform(-np.pi, np.pi, count),
            rng.normal(0, 3, count),
            rng.uniform(-np.pi, np.pi, count),
            rng.normal(0, 3, count),
        ]
    )


def test_energy_mass_matrix_and_bias_equal_drakes(model):
    # The law's closed-form E, M and h = C qdot - tau_g against Drake's plant at random states. The potential's
    # constant is 0: both measure height from the shoulder (the URDF's shoulder is at the world origin).
    # Tolerance 1e-9 relative: two double-precision computations of the same quantities (closed form vs. Drake's
    # multibody algorithms), measured to differ by <= 4e-15 here.
    plant = make_plant()
    context = plant.CreateDefaultContext()
    for x in _random_states(50, seed=1):
        set_public_state(plant, context, x)
        drake_energy = plant.CalcKineticEnergy(context) + plant.CalcPotentialEnergy(context)
        assert model.energy(x) == pytest.approx(drake_energy, rel=1e-9, abs=1e-9)
        assert model.mass_matrix(x[2]) == pytest.approx(plant.CalcMassMatrix(context), rel=1e-9, abs=1e-12)
        h_drake = plant.CalcBiasTerm(context) - plant.CalcGravityGeneralizedForces(context)
        assert model.bias(x) == pytest.approx(h_drake, rel=1e-9, abs=1e-9)
    assert model.energy([0.0, 0.0, 0.0, 0.0]) == model.upright_energy
    assert model.energy_error([np.pi, 0.0, 0.0, 0.0]) == pytest.approx(-2.0 * model.upright_energy, rel=1e-12)


def test_pfl_makes_the_elbow_follow_the_pd_target(model):
    # Collocated PFL: with the unclipped law (no energy terms), Drake's plant gives q2ddot = -kp q2 - kd q2dot.
    gains = SwingUpGains(energy_gain=0.0, kp=7.0, kd=3.0, torque_limit=math.inf)
    law = SpongSwingUp(model=model, gains=gains)
    plant = make_plant()
    context = plant.CreateDefaultContext()
    for x in _random_states(30, seed=2):
        set_public_state(plant, context, x)
        plant.get_actuation_input_port().FixValue(context, [law.torque(x)])
        xdot = to_public(plant.EvalTimeDerivatives(context).CopyToVector())
        assert xdot[3] == pytest.approx(-7.0 * x[2] - 3.0 * x[3], rel=1e-8, abs=1e-8)


def test_pfl_stiffness_follows_the_top_schedule(model):
    # With top_kp the desired elbow acceleration is -k(q1) q2 - kd q2dot, k(q1) = kp + (top_kp - kp) w^n,
    # w = (1 + cos q1) / 2, recomputed here independently; checked on Drake's plant (tolerance as above).
    gains = SwingUpGains(energy_gain=0.0, kp=2.0, kd=3.0, top_kp=40.0, top_power=4.0, torque_limit=math.inf)
    law = SpongSwingUp(model=model, gains=gains)
    plant = make_plant()
    context = plant.CreateDefaultContext()
    for x in _random_states(30, seed=4):
        k = 2.0 + 38.0 * ((1.0 + math.cos(x[0])) / 2.0) ** 4
        set_public_state(plant, context, x)
        plant.get_actuation_input_port().FixValue(context, [law.torque(x)])
        xdot = to_public(plant.EvalTimeDerivatives(context).CopyToVector())
        assert xdot[3] == pytest.approx(-k * x[2] - 3.0 * x[3], rel=1e-8, abs=1e-8)
    assert gains.stiffness(0.0) == 40.0 and gains.stiffness(math.pi) == pytest.approx(2.0, abs=1e-15)


def test_energy_adapter_integrates_the_miss_at_aligned_passes_near_the_upright(model):
    adapter = TopEnergyAdapter(model=model, gain=0.5, energy_gate=1.5, q2_gate=0.1, limit=5.0)
    memory = adapter.initial()
    # Crossing the upright (q1 changes sign) with the links aligned and 0.6 rad/s: E~ = 1/2 M11 q1dot^2 + the
    # potential's deficit at q1 = -0.003, > 0 (too much energy), so the offset falls by 0.5 E~.
    before, after = [0.003, -0.6, 0.01, 0.0], [-0.003, -0.6, 0.01, 0.0]
    memory = adapter.step(memory, before)
    assert memory[0] == 0.0  # the first sample is no event (no previous sample)
    memory = adapter.step(memory, after)
    e_tilde = model.energy_error(after)
    assert e_tilde > 0 and memory[0] == pytest.approx(-0.5 * e_tilde, rel=1e-12)
    # A turning point below the upright (q1dot changes sign at q1 = 0.2): E~ < 0, the offset rises by 0.5 |E~|.
    offset = memory[0]
    fresh = np.array([offset, 0.0, 0.0, 0.0])  # the offset so far, no previous sample
    memory = adapter.step(adapter.step(fresh, [0.2, 0.01, 0.0, 0.0]), [0.2, -0.01, 0.0, 0.0])
    turn = model.energy_error([0.2, -0.01, 0.0, 0.0])
    assert turn < 0 and memory[0] == pytest.approx(offset - 0.5 * turn, rel=1e-12)
    # Not events: links not aligned (q2 = 0.2 rad), lower half (cos q1 < 1/2), energy far off (E~ < -1.5 J).
    for a, b in (
        ([0.003, -0.6, 0.2, 0.0], [-0.003, -0.6, 0.2, 0.0]),
        ([2.5, 0.01, 0.0, 0.0], [2.5, -0.01, 0.0, 0.0]),
        ([0.9, 0.01, 0.0, 0.0], [0.9, -0.01, 0.0, 0.0]),
    ):
        assert adapter.step(adapter.step(np.array([memory[0], 0.0, 0.0, 0.0]), a), b)[0] == memory[0]
    assert abs(model.energy_error([0.9, -0.01, 0.0, 0.0])) > 1.5  # the last one is gated by the energy
    # The offset is clipped to +-limit.
    big = TopEnergyAdapter(model=model, gain=100.0, limit=5.0)
    assert big.step(big.step(big.initial(), before), after)[0] == -5.0


def test_capture_is_the_clipped_lqr_only_below_its_level_and_the_law_uses_the_offset(model):
    rng = np.random.default_rng(5)
    P = np.diag([4.0, 1.0, 2.0, 0.5])
    K = np.array([-60.0, -10.0, -20.0, -5.0])
    gains = SwingUpGains(energy_gain=1.0, energy_sine_gain=5.0, kp=3.0, kd=4.0, top_kp=30.0, torque_limit=LIMIT)
    law = SpongSwingUp(model=model, gains=gains)
    policy = SwingUpPolicy(
        law=law, adapter=TopEnergyAdapter(model=model, gain=0.0), K=K, P=P, rho=0.01, capture_factor=30
    )
    memory = np.array([0.7, 0.0, 0.0, 1.0])  # offset 0.7 J; gain 0: never changes
    for _ in range(200):
        x = rng.normal(scale=0.15, size=4)
        u, new_memory, captured = policy.step(x, memory)
        assert captured == (x @ P @ x <= 0.3)
        expected = np.clip(-K @ x, -LIMIT, LIMIT) if captured else law.torque(x, energy_offset=0.7)
        assert u == expected and abs(u) <= LIMIT
        assert new_memory[0] == 0.7
    assert law.torque([0.5, 1.0, 0.1, 0.2], energy_offset=0.7) != law.torque([0.5, 1.0, 0.1, 0.2])


class _ContinuousLaw(LeafSystem):
    """u(t) = law.torque(x(t)) with direct feedthrough: the law as a continuous-time feedback."""

    def __init__(self, law):
        super().__init__()
        self._law = law
        self._x = self.DeclareVectorInputPort("drake_state", 4)
        self.DeclareVectorOutputPort("u", 1, self._calc)

    def _calc(self, context, output):
        output.SetAtIndex(0, self._law.torque(to_public(self._x.Eval(context))))


@pytest.mark.slow
def test_pure_pumping_energy_error_decays_as_predicted(model):
    # u = -k E~ q2dot (no PFL, no limit) gives dE~/dt = -k E~ q2dot^2 (frictionless: dE/dt = q2dot u), so
    # E~(t) = E~(0) exp(-k * integral q2dot^2 dt). Simulated continuously by Drake (RK3, accuracy 1e-10), logged
    # every 1 ms; the integral by the trapezoidal rule (error O(h^2) ~ 1e-6 relative here), tolerance 1e-3 relative.
    k = 0.2
    law = SpongSwingUp(model=model, gains=SwingUpGains(energy_gain=k, kp=0, kd=0, torque_limit=math.inf, pfl=False))
    builder = DiagramBuilder()
    plant = builder.AddSystem(make_plant())
    controller = builder.AddSystem(_ContinuousLaw(law))
    builder.Connect(plant.get_state_output_port(), controller.get_input_port())
    builder.Connect(controller.get_output_port(), plant.get_actuation_input_port())
    logger = LogVectorOutput(plant.get_state_output_port(), builder, publish_period=1e-3)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.get_mutable_integrator().set_target_accuracy(1e-10)
    context = simulator.get_mutable_context()
    set_public_state(plant, plant.GetMyMutableContextFromRoot(context), [np.pi - 0.3, 0.0, 0.4, 1.0])
    simulator.AdvanceTo(6.0)
    log = logger.FindLog(context)
    t, x = log.sample_times(), to_public(log.data().T)
    e_tilde = np.array([model.energy_error(xi) for xi in x])
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (x[1:, 3] ** 2 + x[:-1, 3] ** 2) * np.diff(t))])
    predicted = e_tilde[0] * np.exp(-k * integral)
    assert e_tilde[-1] / e_tilde[0] < 0.5  # the law pumped: half the missing energy is in (false for k = 0)
    assert np.abs(e_tilde - predicted).max() <= 1e-3 * abs(e_tilde[0])
    assert np.all(np.diff(np.abs(e_tilde)) <= 1e-6 * abs(e_tilde[0]))  # |E~| never grows (up to integration error)


def _load_script():
    # The helper runs the package's swingup kind (target lqr) and returns the pieces the tests check.
    path = Path(__file__).resolve().parent / "swingup_loop.py"
    spec = importlib.util.spec_from_file_location("swingup_loop", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


#: A perturbed start (perturbed_starts(20)[START]) that the shipped law swings up in 8.65 s in the project's loop,
#: and a duration that covers its entry plus a few seconds of balance (keeps the test short).
START, DURATION = 4, 13.0


@pytest.fixture(scope="module")
def swing_up_run():
    script = _load_script()
    return script.run(perturbed_starts(20)[START], duration=DURATION) + (script,)


def test_swing_up_hands_off_inside_the_set_and_balances(swing_up_run):
    scenario, handoff, law, trajectory, script = swing_up_run
    assert trajectory.stopped_at is None
    modes = script.modes_of(trajectory, handoff)
    assert modes.any(), "never entered the certified set"
    first = int(np.argmax(modes == 1))
    assert handoff.level(trajectory.x[first]) <= handoff.rho  # hand-off only inside the proven set
    assert all(handoff.level(x) > handoff.rho for x in trajectory.x[:first])  # and not before it was inside
    assert np.all(modes[first:] == 1)  # undisturbed, it never leaves balance mode
    # In balance mode the applied torque is the clipped LQR's, unsaturated (the set is below rho_limit).
    u_lqr = -trajectory.x[first:] @ handoff.K
    assert trajectory.u[first:] == pytest.approx(u_lqr, rel=1e-9, abs=1e-9)
    assert np.abs(u_lqr).max() < LIMIT
    assert first * scenario.dt <= DURATION - 3.0  # swung up with time to settle
    assert np.abs(wrap_angles(trajectory.x_final)).max() < 1e-3  # balanced at the upright


def test_torque_never_exceeds_the_limit_and_energy_follows_the_power(swing_up_run, model):
    _, _, _, trajectory, _ = swing_up_run
    assert np.abs(trajectory.u).max() <= LIMIT
    assert np.abs(trajectory.u).max() == pytest.approx(LIMIT)  # the limit is reached: the test is not vacuous
    # With u held on [t_k, t_k+1) and no friction, E_k+1 - E_k = u_k (q2_k+1 - q2_k) exactly (the integral of
    # q2dot u). Unwrapped q2 from the wrapped log; tolerance 1e-5 J per step for the integrator's 1e-8 accuracy.
    x = np.vstack([trajectory.x, trajectory.x_final])
    q2 = np.unwrap(x[:, 2])
    energy = np.array([model.energy(xi) for xi in x])
    assert np.diff(energy) == pytest.approx(trajectory.u * np.diff(q2), abs=1e-5)


#: A start (perturbed_starts(20)[18], seed 2026) and a duration for the model-error case: link 2 10% heavier than
#: the law's model. The shipped law hands off at 7.47 s here (measured); the law without the top stiffness, the
#: energy adaptation and the capture (the earlier law) had balanced 1 of 50 such starts.
MODEL_ERROR, ME_START, ME_DURATION = "{model_error: {mass_scale: [1.0, 1.1]}}", 18, 14.0


def test_model_error_case_hands_off_inside_the_set_and_balances():
    script = _load_script()
    x0 = perturbed_starts(20)[ME_START]
    scenario, handoff, _, trajectory = script.run(x0, duration=ME_DURATION, scenario_text=MODEL_ERROR)
    assert scenario.model_error.mass_scale == [1.0, 1.1]  # the plant is not the law's model
    modes = script.modes_of(trajectory, handoff)
    assert modes.any(), "never entered the certified set"
    first = int(np.argmax(modes == 1))
    assert handoff.level(trajectory.x[first]) <= handoff.rho  # hand-off only inside the proven set
    assert all(handoff.level(x) > handoff.rho for x in trajectory.x[:first])
    assert np.all(modes[first:] == 1)
    assert np.abs(trajectory.u).max() <= LIMIT
    # Balanced: the upright is an equilibrium of the heavier plant too, so the LQR converges to it (measured 8e-6).
    assert np.abs(wrap_angles(trajectory.x_final)).max() < 1e-3
    # The same start and plant with the earlier law (k_p everywhere, no adaptation, no capture) never hands off.
    _, _, _, old = script.run(
        x0,
        duration=ME_DURATION,
        scenario_text=MODEL_ERROR,
        gains=dataclasses.replace(script.SHIPPED_GAINS, top_kp=None),
        capture_factor=1.0,
        adapt_gain=0.0,
    )
    assert not script.modes_of(old).any()
