"""Regions of attraction and Monte Carlo robustness sweeps.

``python -m acrobot_drake.sweep`` runs a declarative sweep (:mod:`.spec`: a base
scenario plus axes) on Dask distributed (:mod:`.engine`), every run through the
project's one closed loop behind :func:`.adapter.run_one`, and writes
``runs.parquet``, ``summary.json``/``summary.md`` (:mod:`.summary`) and figures
(:mod:`.figures`).

API::

    from acrobot_drake.sweep.spec import load_spec
    from acrobot_drake.sweep.engine import run_sweep
    result = run_sweep(load_spec("my.yaml"), "results/sweep", workers=2)
    result.table  # pyarrow Table, one row per run, sorted by (item, step)
"""
