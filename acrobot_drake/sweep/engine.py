"""Runs a sweep's work items on Dask distributed, chunk by chunk, into Parquet.

Tasks take and return plain data: a chunk is ``{"base": scenario YAML text,
"duration": s, "items": [item dicts]}`` (:func:`acrobot_drake.sweep.spec.work_items`)
and :func:`run_chunk` returns a list of row dicts. Drake systems are built
inside the worker (they do not pickle); what can be cached per worker process
is (see :mod:`acrobot_drake.sweep.adapter`).

Results do not depend on the number of workers or the chunking: every run is
a deterministic function of its item (seeded noise, no warm start shared
between runs), rows are sorted by (item, step), and the timing columns
(:data:`~acrobot_drake.sweep.adapter.TIMING_COLUMNS`) are the only ones that
differ between two runs of a sweep.

Never loses work: each finished chunk is written to
``<out>/chunks/items-<first>-<last>.parquet`` (written to a temporary name, then
renamed), so an interrupted sweep continues with ``resume=True``, computing only
the items no chunk file holds, whatever the chunk size was.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from pydrake.common.yaml import yaml_load_typed

from acrobot_drake.controllers import resolve
from acrobot_drake.design import design_for
from acrobot_drake.loop.disturbances import DisturbanceConfig
from acrobot_drake.scenario import Scenario, dump_scenario, validate
from acrobot_drake.state import PUBLIC_STATE_NAMES
from acrobot_drake.sweep.adapter import run_one
from acrobot_drake.sweep.spec import (
    SpecError,
    SweepSpec,
    apply_field,
    count_runs,
    dump_spec,
    run_scenario,
    validate_spec,
    work_items,
)

#: The row table's columns and types; inputs first, then the outcome.
ROW_SCHEMA = pa.schema(
    [
        ("item", pa.int64()),
        ("step", pa.int64()),
        ("section", pa.string()),
        ("group", pa.int64()),
        ("i", pa.int64()),
        ("j", pa.int64()),
        ("controller", pa.string()),
        ("torque_limit", pa.float64()),
        ("axis_field", pa.string()),
        ("axis_value", pa.float64()),
        ("radius", pa.float64()),
        *[(f"x0_{name}", pa.float64()) for name in PUBLIC_STATE_NAMES],
        ("outcome", pa.string()),
        ("balanced", pa.bool_()),
        ("stop_time_s", pa.float64()),
        ("stop_reason", pa.string()),
        ("cost", pa.float64()),
        ("max_abs_u", pa.float64()),
        ("fallbacks", pa.int64()),
        ("steps", pa.int64()),
        *[(f"xf_{name}", pa.float64()) for name in PUBLIC_STATE_NAMES],
        ("solve_time_median_ms", pa.float64()),
        ("solve_time_max_ms", pa.float64()),
        ("run_wall_s", pa.float64()),
        ("run_cpu_s", pa.float64()),
    ]
)

#: Wall seconds per simulated second of one run through today's simulate, for
#: a run that balances and one that falls, measured here on a quiet machine from
#: single 5 s runs at 3 N*m (lqr 0.075 s balanced, 0.4-0.9 s fallen; mpc 0.12 s
#: balanced, 14.5 s fallen: its safeguard QP runs at most steps). Only for the
#: estimate printed before a sweep starts; controllers not measured count as mpc.
SECONDS_PER_SIMULATED_SECOND: dict[str, tuple[float, float]] = {"lqr": (0.015, 0.12), "mpc": (0.024, 2.9)}

_BASES: dict[str, Scenario] = {}


def _base(text: str) -> Scenario:
    base = _BASES.get(text)
    if base is None:
        if len(_BASES) >= 16:
            _BASES.clear()
        base = yaml_load_typed(schema=Scenario, data=text)
        _BASES[text] = base
    return base


def _row(item: dict, step: int, x0, radius: float, outcome: dict) -> dict:
    row = {
        "item": item["item"],
        "step": step,
        "section": item["section"],
        "group": item["group"],
        "i": item["i"],
        "j": item["j"],
        "controller": item["controller"],
        "torque_limit": item["torque_limit"],
        "axis_field": item["axis_field"],
        "axis_value": item["axis_value"],
        "radius": radius,
    }
    for k, name in enumerate(PUBLIC_STATE_NAMES):
        row[f"x0_{name}"] = float(x0[k])
    row.update(outcome)
    return row


def item_scenario(
    base: Scenario,
    duration: float,
    item: dict,
    x0,
    *,
    estimate_from_x0: bool = True,
    lost_angle: float | None = None,
    proven_sets: dict | None = None,
) -> Scenario:
    """The scenario of one run of an item, from x0 (4,).

    Args:
        proven_sets: ``"controller|limit"`` -> (P, rho), the set proven
            invariant for that controller at that limit (:func:`proven_sets`);
            a run stops as balanced once inside it, where it applies.
    """
    sc = run_scenario(
        base,
        duration=duration,
        controller=item["controller"],
        torque_limit=item["torque_limit"],
        x0=x0,
        estimate_from_x0=estimate_from_x0,
        lost_angle=lost_angle,
    )
    if item["axis_field"]:
        sc = apply_field(sc, item["axis_field"], item["axis_value"])
    found = (proven_sets or {}).get(_set_key(item["controller"], item["torque_limit"]))
    if found is not None and lost_angle is not None and _nominal_loop(sc):
        P, rho = found
        sc = dataclasses.replace(sc, early_stop=dataclasses.replace(sc.early_stop, balanced_P=P, balanced_rho=rho))
    return sc


def _set_key(controller: str, torque_limit: float) -> str:
    return f"{controller}|{float(torque_limit)!r}"


def _nominal_loop(sc: Scenario) -> bool:
    """Whether a run's loop is the one the sets are proven for: the true state
    fed back, no computation delay, no disturbance, the nominal plant."""
    return (
        not sc.estimator.enabled
        and not sc.computation_delay
        and sc.model_error.is_nominal
        and sc.disturbances == DisturbanceConfig()
    )


def proven_sets(spec: SweepSpec, base: Scenario) -> dict:
    """``"controller|limit"`` -> (P as nested lists, rho): each controller kind's
    proven invariant set at each limit of the spec (its ``invariant_set``, e.g.
    the SOS certificate for lqr and mpc; computed here once, in the main
    process), for the kinds that have one."""
    sets = {}
    for controller in spec.controllers:
        for limit in spec.torque_limits:
            sc = validate(
                run_scenario(base, duration=spec.duration, controller=controller, torque_limit=limit, x0=base.x0)
            )
            kind, config = resolve(controller, sc.controller_configs)
            if kind.invariant_set is None or not math.isfinite(limit):
                continue
            found = kind.invariant_set(config, design=design_for(sc), scenario=sc)
            if found is not None:
                P, rho = found
                sets[_set_key(controller, limit)] = (np.asarray(P, dtype=float).tolist(), float(rho))
    return sets


def _quiet_in_worker() -> None:
    """In a Dask worker, Drake's INFO lines (the MPC safeguard's "Clarabel returns
    InsufficientProgress") would interleave with the progress line: keep warnings."""
    try:
        from distributed import get_worker

        get_worker()
    except (ImportError, ValueError):
        return
    import logging

    logging.getLogger("drake").setLevel(logging.WARNING)


def run_chunk(chunk: dict) -> list[dict]:
    """Runs one chunk of items (in a worker); returns its rows, plain dicts.

    A bisection item runs ``steps`` times on its ray: radius r = (lo + hi) / 2
    from lo = 0, hi = max_radius, then lo = r if it balanced, else hi = r.
    """
    _quiet_in_worker()
    base = _base(chunk["base"])
    rows = []
    for item in chunk["items"]:
        if item["bisection"] is None:
            outcome = run_one(
                item_scenario(
                    base,
                    chunk["duration"],
                    item,
                    item["x0"],
                    estimate_from_x0=chunk["estimate_from_x0"],
                    lost_angle=chunk["lost_angle"],
                    proven_sets=chunk["proven_sets"],
                )
            )
            rows.append(_row(item, 0, item["x0"], item["radius"], outcome))
            continue
        direction = np.asarray(item["direction"], dtype=float)
        lo, hi = 0.0, float(item["bisection"]["max_radius"])
        for step in range(int(item["bisection"]["steps"])):
            radius = 0.5 * (lo + hi)
            x0 = [float(v) for v in radius * direction]
            outcome = run_one(
                item_scenario(
                    base,
                    chunk["duration"],
                    item,
                    x0,
                    estimate_from_x0=chunk["estimate_from_x0"],
                    lost_angle=chunk["lost_angle"],
                    proven_sets=chunk["proven_sets"],
                )
            )
            rows.append(_row(item, step, x0, radius, outcome))
            if outcome["balanced"]:
                lo = radius
            else:
                hi = radius
    return rows


def rows_to_table(rows: list[dict]) -> pa.Table:
    return pa.Table.from_pylist(rows, schema=ROW_SCHEMA)


def sort_table(table: pa.Table) -> pa.Table:
    return table.sort_by([("item", "ascending"), ("step", "ascending")])


def _atomic_write_table(table: pa.Table, path: Path) -> None:
    handle, temporary = tempfile.mkstemp(prefix=f".{path.stem}-", suffix=".parquet.tmp", dir=path.parent)
    os.close(handle)
    try:
        pq.write_table(table, temporary)
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)


def atomic_write_text(path: Path, text: str) -> None:
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}-", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(handle, "w") as f:
            f.write(text)
        os.chmod(temporary, 0o644)
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)


def chunk_files(out_dir: Path) -> list[Path]:
    folder = Path(out_dir) / "chunks"
    return sorted(folder.glob("items-*.parquet")) if folder.is_dir() else []


def done_items(out_dir: Path) -> set[int]:
    """Items that finished chunk files in ``out_dir`` hold."""
    done: set[int] = set()
    for path in chunk_files(out_dir):
        done.update(pq.read_table(path, columns=["item"]).column("item").to_pylist())
    return done


def plan_chunks(items: list[dict], chunk_runs: int) -> list[list[dict]]:
    """Consecutive items in chunks of at most ``chunk_runs`` runs (an item is never split)."""
    chunks, current, runs = [], [], 0
    for item in items:
        if current and runs + item["runs"] > chunk_runs:
            chunks.append(current)
            current, runs = [], 0
        current.append(item)
        runs += item["runs"]
    if current:
        chunks.append(current)
    return chunks


def auto_chunk_runs(total_runs: int, workers: int) -> int:
    """About 8 chunks per worker, 4 to 64 runs each: a chunk of 5 s runs takes
    seconds, far above Dask's ~2 ms per task, and the last chunks stay short."""
    return int(min(64, max(4, math.ceil(total_runs / max(1, 8 * workers)))))


def estimate_seconds(items: list[dict], duration: float, workers: int | None) -> tuple[float, float]:
    """Wall time of the items if every run balanced, and if every run fell, s."""
    workers = (os.cpu_count() or 1) if workers is None else max(1, workers)
    low = high = 0.0
    for item in items:
        a, b = SECONDS_PER_SIMULATED_SECOND.get(item["controller"], SECONDS_PER_SIMULATED_SECOND["mpc"])
        low += item["runs"] * a
        high += item["runs"] * b
    return low * duration / workers, high * duration / workers


def estimate_range(items: list[dict], duration: float, workers: int | None) -> tuple[str, str]:
    low, high = estimate_seconds(items, duration, workers)
    return _duration_text(low), _duration_text(high)


def describe(spec: SweepSpec, items: list[dict]) -> str:
    """What the spec asks for, in words and runs."""
    parts = []
    for grid in spec.grids:
        parts.append(f"grid {grid.label} {grid.num[0]}x{grid.num[1]}")
    for rays in spec.rays:
        n = len(rays.unit_directions())
        per = f"{rays.bisection_steps} bisection runs" if rays.method == "bisection" else f"{len(rays.radii)} radii"
        parts.append(f"{n} rays x {per}")
    for s in spec.samples:
        parts.append(f"{s.num} random states")
    for axis in spec.robustness:
        parts.append(f"{axis.field} x {len(axis.values)} values x {len(axis.states())} states")
    return (
        f"({' + '.join(parts)}) x {len(spec.controllers)} controllers ({', '.join(spec.controllers)}) "
        f"x {len(spec.torque_limits)} torque limits = {count_runs(items)} runs of {spec.duration:g} s"
    )


def _duration_text(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    if seconds < 60:
        return f"{seconds} s"
    if seconds < 3600:
        return f"{seconds // 60} min {seconds % 60:02d} s"
    return f"{seconds // 3600} h {(seconds % 3600) // 60:02d} min"


@dataclasses.dataclass
class SweepRun:
    """What :func:`run_sweep` did.

    Attributes:
        out_dir: the output folder. complete: every item has its rows.
        table: the sorted rows (None if not complete).
        runs_total, runs_done_now: runs the spec asks for; runs computed by this call.
        wall_s, cpu_s: this call's wall time and its own process's CPU time, s.
        workers: the number of Dask workers used (0: in this process).
    """

    out_dir: Path
    complete: bool
    table: pa.Table | None
    runs_total: int
    runs_done_now: int
    wall_s: float
    cpu_s: float
    workers: int


def run_sweep(
    spec: SweepSpec,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    chunk_runs: int | None = None,
    resume: bool = False,
    log=sys.stderr,
    max_chunks: int | None = None,
) -> SweepRun:
    """Validates, estimates and runs a sweep; writes chunks and ``runs.parquet``.

    Args:
        spec: the sweep. out_dir: the output folder (``chunks/``, ``sweep.yaml``,
            ``runs.parquet`` are written there; summary and figures by the caller).
        workers: LocalCluster processes (default: the machine's cores); 0 runs
            every chunk in this process (no Dask).
        scheduler: ``tcp://HOST:PORT`` of an existing Dask scheduler (then
            ``workers`` is ignored); its workers must import this package.
        chunk_runs: runs per task (default :func:`auto_chunk_runs`).
        resume: continue the sweep in ``out_dir`` (its ``sweep.yaml`` must equal
            ``spec``); computes only the items no chunk file holds.
        log: where the estimate and progress lines go (None: silent).
        max_chunks: stop after this many chunks are written (for tests of resume).

    Raises:
        SpecError: a bad spec, or an ``out_dir`` that holds another sweep or a
            sweep to resume without ``resume``; raised before anything is written.
    """
    wall0, cpu0 = time.perf_counter(), time.process_time()
    base = validate_spec(spec)
    out_dir = Path(out_dir)
    items = work_items(spec)
    spec_text = dump_spec(spec)
    if out_dir.exists() and not out_dir.is_dir():
        raise SpecError(f"--out {str(out_dir)!r} is not a folder")
    existing = chunk_files(out_dir)
    if existing and not resume:
        raise SpecError(f"--out {str(out_dir)!r} already holds a sweep's chunks; pass --resume or choose another --out")
    if resume and (out_dir / "sweep.yaml").is_file() and (out_dir / "sweep.yaml").read_text() != spec_text:
        raise SpecError(f"--resume: {str(out_dir / 'sweep.yaml')!r} is another spec than the one given")
    done = done_items(out_dir) if resume else set()
    missing = [item for item in items if item["item"] not in done]
    total_runs, todo_runs = count_runs(items), count_runs(missing)
    n_workers = (os.cpu_count() or 1) if workers is None else int(workers)
    if n_workers < 0:
        raise SpecError(f"--workers must be >= 0, got {workers!r}")
    if chunk_runs is None:
        chunk_runs = auto_chunk_runs(todo_runs, n_workers or 1)
    if chunk_runs < 1:
        raise SpecError(f"--chunk-runs must be >= 1, got {chunk_runs!r}")
    chunks = plan_chunks(missing, chunk_runs)

    def say(text: str) -> None:
        if log is not None:
            print(text, file=log, flush=True)

    say(f"sweep {spec.name!r}: {describe(spec, items)}")
    where = scheduler or (f"{n_workers} local worker processes" if n_workers else "this process")
    low, high = estimate_range(missing, spec.duration, n_workers or 1)
    say(
        f"  to run: {todo_runs} runs ({total_runs - todo_runs} already done) in {len(chunks)} chunks of <= "
        f"{chunk_runs} runs on {where}; estimated {low} if every run balances, {high} if every run falls "
        "(per-run times measured on a quiet machine; more under load)"
    )
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "chunks").mkdir(exist_ok=True)
    atomic_write_text(out_dir / "sweep.yaml", spec_text)
    (out_dir / "runs.parquet").unlink(missing_ok=True)  # stale until every chunk is in
    payload = {
        "base": dump_scenario(base),
        "duration": float(spec.duration),
        "estimate_from_x0": bool(spec.estimate_from_x0),
        "lost_angle": float(spec.lost_angle),
        "proven_sets": proven_sets(spec, base) if spec.stop_inside_proven_sets else {},
    }

    done_runs = [0]
    start = time.perf_counter()
    last_print = [0.0]

    def finished(chunk: list[dict], rows: list[dict]) -> None:
        first, last = chunk[0]["item"], chunk[-1]["item"]
        _atomic_write_table(rows_to_table(rows), out_dir / "chunks" / f"items-{first:07d}-{last:07d}.parquet")
        done_runs[0] += count_runs(chunk)
        now = time.perf_counter()
        if log is not None and (now - last_print[0] >= 1.0 or done_runs[0] == todo_runs):
            last_print[0] = now
            rate = done_runs[0] / max(now - start, 1e-9)
            left = (todo_runs - done_runs[0]) / rate if rate > 0 else math.inf
            say(f"  sweep: {done_runs[0]}/{todo_runs} runs, {rate:.1f} runs/s, {_duration_text(left)} left")

    written = 0
    if chunks and n_workers == 0 and scheduler is None:
        for chunk in chunks:
            finished(chunk, run_chunk({**payload, "items": chunk}))
            written += 1
            if max_chunks is not None and written >= max_chunks:
                break
    elif chunks:
        written, n_workers = _run_on_dask(payload, chunks, n_workers, scheduler, finished, max_chunks)
    complete = set(done_items(out_dir)) >= {item["item"] for item in items}
    table = None
    if complete:
        table = read_chunks(out_dir)
        if table.num_rows != total_runs:
            raise RuntimeError(f"internal error: {table.num_rows} rows for {total_runs} runs")
        _atomic_write_table(table, out_dir / "runs.parquet")
    return SweepRun(
        out_dir=out_dir,
        complete=complete,
        table=table,
        runs_total=total_runs,
        runs_done_now=done_runs[0],
        wall_s=time.perf_counter() - wall0,
        cpu_s=time.process_time() - cpu0,
        workers=n_workers,
    )


def read_chunks(out_dir: Path) -> pa.Table:
    """Every chunk's rows, sorted by (item, step); an item in two files counts once."""
    tables = [pq.read_table(path, schema=ROW_SCHEMA) for path in chunk_files(out_dir)]
    table = sort_table(pa.concat_tables(tables)) if tables else ROW_SCHEMA.empty_table()
    # A chunk written again after an interrupted rename cannot happen (rename is
    # atomic), but two overlapping chunk files can if chunk sizes changed between
    # resumes of a killed sweep: keep the first copy of each (item, step).
    keys = np.stack([table.column("item").to_numpy(), table.column("step").to_numpy()], axis=1)
    if len(keys):
        keep = np.ones(len(keys), dtype=bool)
        keep[1:] = np.any(keys[1:] != keys[:-1], axis=1)
        if not keep.all():
            table = table.filter(pa.array(keep))
    return table


def _run_on_dask(payload, chunks, n_workers, scheduler, finished, max_chunks) -> tuple[int, int]:
    """Runs the chunks; returns (chunks written, workers the cluster had)."""
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler is None:
        cluster = LocalCluster(
            n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None, host="127.0.0.1"
        )
        client = Client(cluster)
    else:
        client = Client(scheduler)
    written = 0
    try:
        n_workers = len(client.scheduler_info()["workers"]) or n_workers
        futures = {}
        for chunk in chunks:
            future = client.submit(run_chunk, {**payload, "items": chunk}, pure=False)
            futures[future] = chunk
        for future in as_completed(list(futures)):
            finished(futures[future], future.result())
            written += 1
            if max_chunks is not None and written >= max_chunks:
                client.cancel(list(futures))
                break
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return written, n_workers
