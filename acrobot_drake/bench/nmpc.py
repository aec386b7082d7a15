"""The benchmark's ``nmpc`` section: the RTI NMPC's time per step, QP iterations, resets, and its
first input against the converged NLP.

The states are the closed-loop ``nmpc`` run of the benchmark's scenario (the project's loop,
the MultibodyPlant). Its control steps are replayed in order with
:meth:`acrobot_drake.controllers.nmpc.NmpcController.advance`, on the states the controller
read, carrying the memory from step to step as the Context did: the same computation (the
replayed inputs equal the logged ones, reported), timed here per step with
``time.process_time`` (CPU) and ``time.perf_counter`` (wall), ``repeats`` times. On a few of
those states the NLP is solved to convergence (:class:`acrobot_drake.nmpc.rti.ConvergedReference`,
IPOPT from its own clipped-LQR guess, capped in iterations and time) and its first input
compared with the RTI's at that step.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from acrobot_drake.controllers import make_controller, resolve
from acrobot_drake.loop import simulate
from acrobot_drake.nmpc import rti
from acrobot_drake.nmpc.rti import ConvergedReference
from acrobot_drake.scenario import validate

#: The steps (control-step indices of the run) at which the converged reference is solved: the
#: cold start, the first warm step, and a few later ones (those beyond the run are dropped).
REFERENCE_STEPS = (0, 1, 10, 30, 100, 300)
#: IPOPT's caps for the reference: iterations, and CPU time per solve, s.
REFERENCE_MAX_ITERATIONS = 300
REFERENCE_TIME_LIMIT = 60.0


def with_nmpc(scenario):
    """The scenario running only its ``nmpc`` instance (its configured one, or the defaults)."""
    return validate(dataclasses.replace(scenario, controllers=["nmpc"]))


def _percentiles_ms(seconds) -> dict:
    ms = 1e3 * np.asarray(seconds, dtype=float)
    return {
        "median_ms": float(np.median(ms)),
        "p90_ms": float(np.percentile(ms, 90)),
        "p99_ms": float(np.percentile(ms, 99)),
        "max_ms": float(ms.max()),
    }


def nmpc_section(*, scenario, design, repeats: int, log=print) -> dict:
    """Runs the ``nmpc`` section (see the module docstring) and returns its figures.

    Args:
        scenario: the benchmark's (validated) scenario; its ``nmpc`` config is used.
        design: its design (weights, DLQR, limit).
        repeats: passes of the timed replay over the run's steps.
    """
    sc = with_nmpc(scenario)
    _, config = resolve("nmpc", sc.controller_configs)
    log(f"nmpc: closed loop, {sc.duration:g} s simulated")
    controller = make_controller("nmpc", design=design, scenario=sc)
    wall0 = time.perf_counter()
    run = simulate(scenario=sc, controller=controller)
    loop_wall = time.perf_counter() - wall0
    seen = run.x_hat if run.x_hat is not None else run.x  # what the controller read at each t_k
    log(f"nmpc: replaying {len(seen)} steps x {repeats}")
    cpu, wall, first = [], [], None
    for r in range(repeats):
        memory, steps = None, []
        for x in seen:
            c0, w0 = time.process_time(), time.perf_counter()
            step, memory, info = controller.advance(x, memory)
            wall.append(time.perf_counter() - w0)
            cpu.append(time.process_time() - c0)
            steps.append((step, info))
        if r == 0:
            first = steps
    u_replay = np.array([s.u for s, _ in first])
    iterations = np.array([i.get("qp_iterations", 0) for _, i in first])
    resets = int(sum(bool(i["reset"]) for _, i in first))
    fallbacks = int(sum(s.fallback for s, _ in first))
    report = {
        "config": dataclasses.asdict(config),
        "x0": [float(v) for v in sc.x0],
        "steps": len(seen),
        "repeats": repeats,
        "recursions_compiled": bool(rti.COMPILED),
        "cpu": _percentiles_ms(cpu),
        "wall": _percentiles_ms(wall),
        "qp_iterations_median": float(np.median(iterations)),
        "qp_iterations_max": int(iterations.max()),
        "resets": resets,
        "fallbacks": fallbacks,
        "loop_fallbacks": int(run.fallback.sum()),
        "balanced": bool(np.linalg.norm(run.x_final) < 1e-3),
        "final_state_norm": float(np.linalg.norm(run.x_final)),
        "replay_max_abs_du_vs_loop_Nm": float(np.abs(u_replay - run.u).max()),
        "loop_wall_s": loop_wall,
        "loop_real_time_factor": sc.num_steps * sc.dt / loop_wall,
    }
    reference = ConvergedReference(
        controller.rti, solver="ipopt", max_iterations=REFERENCE_MAX_ITERATIONS, time_limit=REFERENCE_TIME_LIMIT
    )
    rows = []
    for k in (k for k in REFERENCE_STEPS if k < len(seen)):
        log(f"nmpc: converged reference (IPOPT) at step {k}")
        w0 = time.perf_counter()
        plan, result = reference.solve(seen[k])
        solved = bool(result.is_success())
        step, info = first[k]
        rows.append(
            {
                "step": k,
                "x": [float(v) for v in seen[k]],
                "u_rti_Nm": float(step.u),
                "u_reference_Nm": float(plan.U[0]) if solved else None,
                "abs_du_Nm": float(abs(step.u - plan.U[0])) if solved else None,
                "n_active": int(info.get("n_active", 0)),
                "reference_solved": solved,
                "reference_wall_s": time.perf_counter() - w0,
            }
        )
    report["reference"] = rows
    return report


def _fmt(value, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}g}"


def format_markdown(section: dict) -> str:
    """The section as Markdown (bench.md's companion, ``nmpc.md``)."""
    c, cpu, wall = section["config"], section["cpu"], section["wall"]
    lines = [
        f"NMPC (RTI): N = {c['horizon']}, h = {c['h']:g} s, terminal scale {c['terminal_scale']:g}; closed loop "
        f"from x0 = {section['x0']}, {section['steps']} steps replayed {section['repeats']} times; recursions "
        f"compiled (numba): {'yes' if section['recursions_compiled'] else 'no'}. Balanced: "
        f"{'yes' if section['balanced'] else 'no'} (|x(T)| = {section['final_state_norm']:.2g}); replayed inputs "
        f"against the loop's: max |du| = {section['replay_max_abs_du_vs_loop_Nm']:.2g} N·m.",
        "",
        "| per step | median ms | p90 ms | p99 ms | max ms | QP iterations (median, max) | resets | fallbacks |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
        f"| CPU | {cpu['median_ms']:.3f} | {cpu['p90_ms']:.3f} | {cpu['p99_ms']:.3f} | {cpu['max_ms']:.3f} | "
        f"{section['qp_iterations_median']:g}, {section['qp_iterations_max']} | {section['resets']} | "
        f"{section['fallbacks']} |",
        f"| wall | {wall['median_ms']:.3f} | {wall['p90_ms']:.3f} | {wall['p99_ms']:.3f} | {wall['max_ms']:.3f} | "
        "| | |",
        "",
        "| step | x (rad, rad/s) | active limits in the plan | RTI u₀ (N·m) | converged u₀ (N·m) | \\|du\\| (N·m) |",
        "|---:|---|---:|---:|---:|---:|",
    ]
    for r in section["reference"]:
        x = ", ".join(f"{v:.3g}" for v in r["x"])
        lines.append(
            f"| {r['step']} | [{x}] | {r['n_active']} | {r['u_rti_Nm']:.4f} | "
            f"{'-' if r['u_reference_Nm'] is None else format(r['u_reference_Nm'], '.4f')} | "
            f"{_fmt(r['abs_du_Nm'])} |"
        )
    return "\n".join(lines) + "\n"
