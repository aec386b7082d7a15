"""What every command-line tool shares: one-line usage errors and the scenario options.

The scenario options (:func:`add_scenario_arguments`) are the same in
``compare``, ``bench`` and ``scenarios_table``-like tools: a scenario (shipped
name or YAML file), a few common flags, and ``--scenario-text`` YAML merged onto
the scenario. A flag the user did not give changes nothing: no tool's default
ever overwrites a scenario value.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import re
import signal
import sys
from collections.abc import Callable
from pathlib import Path

from acrobot_drake.checks import ScenarioError
from acrobot_drake.controllers import KINDS
from acrobot_drake.scenario import Scenario, load_scenario, merge_yaml, named_scenarios, validate, with_horizon

#: What argparse takes for a negative number rather than an option: it knows
#: only -1 and -.5, so ``--x0 -1e-3 0 0 0`` or ``--torque-limit -inf`` would be
#: read as unknown options; these are numbers (a value is then checked as one).
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)


class OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line on stderr and exit status 2, and
    every number a user can type (``-1e-3``, ``-inf``) is parsed as a value."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # argparse keeps this pattern as an attribute of the parser (since
        # Python 2.7); widening it is the documented behaviour's only knob.
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def output_folder(text: str) -> Path:
    """An --out value: a non-empty path (``--out ''`` would mean the current folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("--out must name a folder, got an empty string")
    return Path(text)


class Terminated(BaseException):
    """SIGTERM, raised where the program is, so that every ``finally`` cleans up."""


def run_tool(main: Callable[[list[str] | None], int], argv: list[str] | None = None, *, prog: str) -> int:
    """Runs a tool's ``main`` under the project's process conventions.

    SIGINT and SIGTERM end it with one line on stderr and exit status 130 and
    143 (staging folders are removed on the way out, so an earlier result is
    untouched); a closed stdout (``| head``) ends it quietly with 141; text
    that the terminal's encoding cannot show is escaped, never an error.
    """
    for stream in (sys.stdout, sys.stderr):
        if hasattr(stream, "reconfigure"):
            stream.reconfigure(errors="backslashreplace")

    def terminate(signum, frame):
        raise Terminated()

    previous = signal.signal(signal.SIGTERM, terminate)
    try:
        status = main(argv)
        sys.stdout.flush()  # a reader that went away fails here, not in the interpreter's exit
        return status
    except KeyboardInterrupt:
        print(f"{prog}: interrupted (Ctrl-C); nothing half-written was left", file=sys.stderr)
        return 130
    except Terminated:
        print(f"{prog}: terminated (SIGTERM); nothing half-written was left", file=sys.stderr)
        return 143
    except BrokenPipeError:
        # The reader went away (e.g. `| head -1`): say nothing more on stdout.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    finally:
        signal.signal(signal.SIGTERM, previous)


def controller_list(text: str) -> list[str]:
    """``lqr,mpc`` -> ['lqr', 'mpc'] (names are checked against the scenario later)."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"no controller named in {text!r}")
    return names


def controllers_help() -> str:
    return "; ".join(f"{name}: {kind.description}" for name, kind in KINDS.items())


def add_scenario_arguments(
    parser: argparse.ArgumentParser, *, horizon_help: str | None = None, controllers: bool = True
) -> None:
    """--scenario, --scenario-text, --x0, --duration, --dt, --horizon, --torque-limit and (unless
    ``controllers`` is false, for a tool that picks its own) --controllers."""
    parser.add_argument(
        "--scenario",
        metavar="NAME_OR_FILE",
        help="a shipped scenario name (`python -m acrobot_drake.compare --list-scenarios` lists them) or a "
        "scenario YAML file; the options below override it",
    )
    parser.add_argument(
        "--scenario-text",
        metavar="YAML",
        help="YAML merged onto the scenario after the other options, e.g. "
        "'{controllers: [lqr, mpc_n50], controller_configs: {mpc_n50: !MpcConfig {horizon: 50}}}' "
        "(keys as in a scenario file; see docs/architecture.md)",
    )
    parser.add_argument(
        "--x0",
        type=float,
        nargs=4,
        metavar=("Q1", "Q1DOT", "Q2", "Q2DOT"),
        help="initial state, rad and rad/s (default: the scenario's; the paper's is 0.02 0 0.001 0.01)",
    )
    parser.add_argument("--duration", type=float, metavar="S", help="simulated time, s (default: the scenario's)")
    parser.add_argument(
        "--dt", type=float, metavar="S", help="control period and discretisation step, s (default: the scenario's)"
    )
    parser.add_argument(
        "--horizon",
        type=int,
        metavar="N",
        help=horizon_help
        or "horizon of every running controller that has one, in its own intervals (control steps for mpc and "
        "mpc_paper, h-long intervals for nmpc; default: the scenario's)",
    )
    parser.add_argument(
        "--torque-limit", type=float, metavar="NM", help="|u| limit in N*m, 'inf' for none (default: the scenario's)"
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="run a request beyond the work limits (steps, horizon, memory, frames: see acrobot_drake/budget.py) "
        "anyway, printing the estimate",
    )
    if not controllers:
        return
    parser.add_argument(
        "--controllers",
        type=controller_list,
        metavar="LIST",
        help="comma-separated controller instances to run (default: the scenario's). Each is a kind's name "
        f"(its defaults) or a name configured in the scenario's controller_configs. Kinds: {controllers_help()}",
    )


def _override_text(value) -> str:
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(f"{v:g}" for v in value) + "]"
    return f"{value:g}"


def _check_flags(args: argparse.Namespace) -> None:
    """The flags' own values, named as the user typed them (the scenario's
    validation names scenario fields)."""
    if args.horizon is not None and args.horizon < 1:
        raise ScenarioError(f"--horizon (horizon, steps) must be an integer >= 1, got {args.horizon!r}")
    for flag, field, value, allow_inf in (
        ("--torque-limit", "torque_limit, N*m", args.torque_limit, True),
        ("--dt", "dt, s", args.dt, False),
        ("--duration", "duration, s", args.duration, False),
    ):
        if value is None:
            continue
        if math.isnan(value) or value <= 0 or (math.isinf(value) and not allow_inf):
            bound = "> 0 ('inf' for none)" if allow_inf else "finite and > 0"
            raise ScenarioError(f"{flag} ({field}) must be {bound}, got {value!r}")


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    """The scenario file (or defaults) with the command line's overrides applied, validated.

    Raises:
        ScenarioError: a bad file, value or override.
    """
    _check_flags(args)
    scenario = load_scenario(args.scenario)
    overrides = {}
    flags = {"x0": args.x0, "duration": args.duration, "dt": args.dt, "torque_limit": args.torque_limit}
    for field, value in flags.items():
        if value is not None:
            overrides[field] = list(value) if field == "x0" else value
    if getattr(args, "controllers", None) is not None:
        overrides["controllers"] = args.controllers
    changed = [f for f in ("x0", "duration", "dt", "torque_limit", "horizon") if getattr(args, f) is not None]
    if changed:
        # Say in the name itself that this is not the file's scenario as shipped.
        shown = ", ".join(f"{f}={_override_text(getattr(args, f))}" for f in changed)
        overrides["name"] = f"{scenario.name} ({shown})"
    scenario = dataclasses.replace(scenario, **overrides)
    if args.horizon is not None:
        scenario = with_horizon(scenario, args.horizon)
    if getattr(args, "scenario_text", None):
        named = scenario.name
        scenario = merge_yaml(scenario, args.scenario_text)
        if scenario.name == named:
            scenario = dataclasses.replace(scenario, name=f"{named} (with --scenario-text)")
    return validate(scenario)


def format_scenario_list() -> str:
    """The shipped scenarios, ``name  description``, one per line, sorted by name."""
    rows = []
    for name, path in sorted(named_scenarios().items()):
        try:
            description = load_scenario(path).description
        except ScenarioError as e:
            description = f"(unreadable: {e})"
        rows.append((name, description))
    width = max(len(name) for name, _ in rows)
    return "\n".join(f"{name.ljust(width)}  {description}" for name, description in rows)
