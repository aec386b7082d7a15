"""The swing-up gain map from a sweep's rows: ``python -m acrobot_drake.swingup.gainmap OUT [--png FILE]``.

Reads ``OUT/runs.parquet`` and ``OUT/sweep.yaml`` of a sweep whose controllers are ``swingup``
instances of its base scenario (``acrobot_drake/sweep/examples/swingup-gains.yaml``), and shows
P(balanced within the run) per (energy gain k_e, PFL stiffness k_p) and torque limit: k / n over the
sweep's seeded starts with its 95% Wilson interval (:func:`acrobot_drake.sweep.summary.wilson`).
The gains of each instance are read from the base scenario's ``controller_configs``, not from the
names. Prints a markdown table (one row per gain set, one column per limit) and draws one heat map
per limit, the shipped gains (:class:`acrobot_drake.controllers.swingup.SwingUpConfig`'s defaults)
outlined.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from acrobot_drake.sweep.adapter import STOP_TEXT
from acrobot_drake.sweep.summary import wilson


def gain_table(out_dir: str | Path) -> list[dict]:
    """One dict per (instance, torque limit): ``controller``, ``energy_gain``, ``kp``, ``torque_limit`` (N*m),
    ``balanced`` (k), ``n``, ``low``, ``high`` (the 95% Wilson interval of k / n), ``median_entry_s``: the median
    stop time of the runs stopped inside the proven set (the hand-off set: the swing-up time), nan if none."""
    from acrobot_drake.scenario import load_scenario
    from acrobot_drake.sweep.spec import load_spec

    out_dir = Path(out_dir)
    spec = load_spec(out_dir / "sweep.yaml")
    configs = load_scenario(spec.base).controller_configs
    table = pq.read_table(
        out_dir / "runs.parquet", columns=["controller", "torque_limit", "balanced", "stop_time_s", "stop_reason"]
    )
    controller = np.asarray(table.column("controller").to_pylist())
    limit = np.asarray(table.column("torque_limit").to_pylist(), dtype=float)
    ok = np.asarray(table.column("balanced").to_pylist(), dtype=bool)
    stop = np.asarray(table.column("stop_time_s").to_pylist(), dtype=float)
    inside = np.asarray(table.column("stop_reason").to_pylist()) == STOP_TEXT["balanced"]
    rows = []
    for name in spec.controllers:
        for lim in spec.torque_limits:
            sel = (controller == name) & (limit == lim)
            k, n = int(ok[sel].sum()), int(sel.sum())
            low, high = wilson(k, n)
            config = configs[name]
            rows.append(
                {
                    "controller": name,
                    "energy_gain": float(config.energy_gain),
                    "kp": float(config.kp),
                    "torque_limit": float(lim),
                    "balanced": k,
                    "n": n,
                    "low": low,
                    "high": high,
                    "median_entry_s": float(np.median(stop[sel & inside])) if (sel & inside).any() else math.nan,
                }
            )
    return rows


def markdown(rows: list[dict]) -> str:
    """The table: one row per gain set, one column per torque limit, 'k/n [low, high], median swing-up time'."""
    limits = sorted({r["torque_limit"] for r in rows})
    gains = sorted({(r["energy_gain"], r["kp"]) for r in rows})
    lines = [
        "| k_e | k_p | " + " | ".join(f"{lim:g} N·m" for lim in limits) + " |",
        "|---|---|" + "---|" * len(limits),
    ]
    for ke, kp in gains:
        cells = []
        for lim in limits:
            (r,) = [r for r in rows if (r["energy_gain"], r["kp"], r["torque_limit"]) == (ke, kp, lim)]
            cells.append(f"{r['balanced']}/{r['n']} [{r['low']:.2f}, {r['high']:.2f}], {r['median_entry_s']:.1f} s")
        lines.append(f"| {ke:g} | {kp:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def draw(rows: list[dict], path: str | Path) -> None:
    """One heat map of k / n per torque limit (k_e across, k_p up), each cell labelled k/n and its interval."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    from acrobot_drake.controllers.swingup import SwingUpConfig

    shipped = SwingUpConfig()
    limits = sorted({r["torque_limit"] for r in rows})
    kes = sorted({r["energy_gain"] for r in rows})
    kps = sorted({r["kp"] for r in rows})
    fig, axes = plt.subplots(1, len(limits), figsize=(4.2 * len(limits), 4.2), squeeze=False, constrained_layout=True)
    image = None
    for ax, lim in zip(axes[0], limits, strict=True):
        share = np.full((len(kps), len(kes)), np.nan)
        for r in rows:
            if r["torque_limit"] == lim and r["n"]:
                i, j = kps.index(r["kp"]), kes.index(r["energy_gain"])
                share[i, j] = r["balanced"] / r["n"]
                ax.text(
                    j,
                    i,
                    f"{r['balanced']}/{r['n']}\n[{r['low']:.2f}, {r['high']:.2f}]",
                    ha="center",
                    va="center",
                    fontsize=7,
                )
        image = ax.imshow(share, origin="lower", cmap="RdYlGn", vmin=0.0, vmax=1.0)
        if shipped.energy_gain in kes and shipped.kp in kps:
            j, i = kes.index(shipped.energy_gain), kps.index(shipped.kp)
            ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, lw=2.5, ec="black"))
        ax.set_xticks(range(len(kes)), [f"{v:g}" for v in kes])
        ax.set_yticks(range(len(kps)), [f"{v:g}" for v in kps])
        ax.set_xlabel("energy gain k_e, N·m/(J·rad/s)")
        ax.set_ylabel("PFL stiffness k_p (hanging), 1/s²")
        ax.set_title(f"|u| <= {lim:g} N·m")
    fig.colorbar(image, ax=axes[0].tolist(), shrink=0.8, label="P(balanced within 30 s), k/n [95% Wilson]")
    fig.suptitle("swing-up gain map (shipped gains outlined)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", help="the sweep's output folder (runs.parquet, sweep.yaml)")
    parser.add_argument("--png", default=None, help="write the figure here (default OUT/swingup-gains.png)")
    args = parser.parse_args(argv)
    rows = gain_table(args.out)
    print(markdown(rows))
    draw(rows, args.png or Path(args.out) / "swingup-gains.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
