"""Which terms of the swing-up law matter: each variant of the shipped law on the same seeded starts, with and
without model error, in the project's Drake loop.

Usage:
    python analysis/swingup_ablation.py                          # 50 starts of seed 11, every variant and condition
    python analysis/swingup_ablation.py --starts 20 --variants shipped,lqr_capture_30 --conditions nominal

Every run is ``python -m acrobot_drake.swingup.montecarlo``'s (:func:`acrobot_drake.swingup.montecarlo.run_starts`:
one built diagram per variant and condition, a fresh Context per start) on the ``swing-up`` scenario with one
``swingup`` instance (target ``lqr``) whose :class:`~acrobot_drake.controllers.swingup.SwingUpConfig` differs
from the shipped one only in the fields listed in :data:`VARIANTS`; the conditions are ``model_error`` settings.
It prints a Markdown table: balanced within 30 s / starts, and the median swing-up time over the balanced starts.
Progress goes to stderr. Exit status 2 for an unknown variant or condition (one line).
"""

import argparse
import dataclasses
import sys
import time

import numpy as np

#: Variant name -> (description, SwingUpConfig fields changed from the shipped ones).
VARIANTS: dict[str, tuple[str, dict]] = {
    "earlier": (
        "the earlier law: k_p everywhere, no adaptation, no capture",
        {"top": False, "adapt_gain": 0.0, "capture_factor": 1.0},
    ),
    "earlier_lqr_capture_30": (
        "the earlier law + clipped-LQR capture 30ρ",
        {"top": False, "adapt_gain": 0.0, "capture": "lqr", "capture_factor": 30.0},
    ),
    "lqr_capture_30": (
        "top stiffness + adaptation + clipped-LQR capture 30ρ",
        {"capture": "lqr", "capture_factor": 30.0},
    ),
    "nmpc_capture_30": ("the same, NMPC capture 30ρ", {"capture_factor": 30.0}),
    "shipped": ("the same, NMPC capture 100ρ (**shipped**)", {}),
    "nmpc_capture_300": ("the same, NMPC capture 300ρ", {"capture_factor": 300.0}),
    "no_adaptation": ("shipped without the energy adaptation", {"adapt_gain": 0.0}),
    "no_top_stiffness": ("shipped without the top stiffness (k_p everywhere)", {"top": False}),
}

#: Condition name -> (column heading, scenario YAML merged onto swing-up).
CONDITIONS: dict[str, tuple[str, str]] = {
    "nominal": ("nominal", "{}"),
    "link2_heavier": ("link 2 ×1.1", "{model_error: {mass_scale: [1.0, 1.1]}}"),
    "link2_lighter": ("link 2 ×0.9", "{model_error: {mass_scale: [1.0, 0.9]}}"),
}


def _names(text: str | None, known: dict, what: str) -> list[str]:
    if text is None:
        return list(known)
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in known]
    if unknown or not names:
        raise ValueError(f"unknown {what} {', '.join(unknown) or repr(text)}; known: {', '.join(known)}")
    return names


def variant_config(name: str):
    """The SwingUpConfig of a variant (target lqr)."""
    from acrobot_drake.controllers.swingup import SwingUpConfig

    fields = dict(VARIANTS[name][1])
    if not fields.pop("top", True):
        fields["top_kp"] = SwingUpConfig().kp
    return SwingUpConfig(target="lqr", **fields)


def measure(variant: str, condition: str, starts: np.ndarray):
    """The Monte Carlo outcomes of one variant under one condition."""
    from acrobot_drake.scenario import load_scenario, merge_yaml
    from acrobot_drake.swingup.montecarlo import run_starts

    scenario = merge_yaml(load_scenario("swing-up"), CONDITIONS[condition][1])
    scenario = dataclasses.replace(
        scenario, controllers=["variant"], controller_configs={"variant": variant_config(variant)}
    )
    return run_starts(scenario, "variant", starts)


def cell(outcomes) -> str:
    ok = [o for o in outcomes if o.balanced]
    times = [o.swing_up_s for o in ok if o.swing_up_s is not None]
    median = f" ({np.median(times):.1f} s)" if times else ""
    return f"{len(ok)}/{len(outcomes)}{median}"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", type=int, default=50, help="seeded perturbed starts (default 50)")
    parser.add_argument("--seed", type=int, default=11, help="seed of the starts (default 11)")
    parser.add_argument("--variants", default=None, help=f"comma-separated, default all: {', '.join(VARIANTS)}")
    parser.add_argument("--conditions", default=None, help=f"comma-separated, default all: {', '.join(CONDITIONS)}")
    args = parser.parse_args(argv)
    try:
        variants = _names(args.variants, VARIANTS, "variant")
        conditions = _names(args.conditions, CONDITIONS, "condition")
        if args.starts < 1:
            raise ValueError(f"--starts must be >= 1, got {args.starts}")
    except ValueError as e:
        print(f"swingup_ablation: error: {e}", file=sys.stderr)
        return 2
    from acrobot_drake.swingup.starts import perturbed_starts

    starts = perturbed_starts(args.starts, seed=args.seed)
    wall, cpu = time.perf_counter(), time.process_time()
    rows = []
    for v in variants:
        cells = []
        for c in conditions:
            cells.append(cell(measure(v, c, starts)))
            print(f"{v} / {c}: {cells[-1]} ({time.perf_counter() - wall:.0f} s)", file=sys.stderr, flush=True)
        rows.append(f"| {VARIANTS[v][0]} | " + " | ".join(cells) + " |")
    print(f"{args.starts} starts of seed {args.seed}, 5 N·m, 30 s; balanced / starts (median swing-up time)\n")
    print("| law | " + " | ".join(CONDITIONS[c][0] for c in conditions) + " |")
    print("|---|" + "---|" * len(conditions))
    print("\n".join(rows))
    print(f"\n{time.perf_counter() - wall:.0f} s wall, {time.process_time() - cpu:.0f} s CPU", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
