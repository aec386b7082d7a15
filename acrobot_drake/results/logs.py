"""Trajectory logs as plain CSV, one row per control step.

Columns: ``t`` (s), then every logged signal's CSV columns in the loop's order
(:class:`acrobot_drake.loop.bus.Signal`): always ``q1,q1dot,q2,q2dot`` (the
plant's public state at t_k, rad and rad/s) and ``u`` (the torque applied on
[t_k, t_k + dt), N*m); when a Kalman filter ran, ``q1_hat,q1dot_hat,q2_hat,q2dot_hat``
(the estimate the controller used at t_k); and whatever else a loop feature or
a controller names.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from acrobot_drake.state import PUBLIC_STATE_NAMES

#: The columns every log starts with, exactly.
CSV_COLUMNS: tuple[str, ...] = ("t", *PUBLIC_STATE_NAMES, "u")


def write_csv(path: Path, trajectory) -> None:
    """Writes a :class:`acrobot_drake.loop.Trajectory`'s CSV columns with full float precision."""
    header, data = trajectory.csv_columns()
    np.savetxt(path, data, delimiter=",", header=",".join(header), comments="", fmt="%.17g")


def read_csv(path: Path) -> dict[str, np.ndarray]:
    """Reads a log back as column name -> (K,) array.

    Raises:
        ValueError: the header does not start with ``CSV_COLUMNS`` or names a
            column twice.
    """
    path = Path(path)
    with path.open() as f:
        columns = f.readline().strip().split(",")
    if tuple(columns[: len(CSV_COLUMNS)]) != CSV_COLUMNS or len(set(columns)) != len(columns):
        raise ValueError(f"{path}: header {','.join(columns)!r} does not start with {','.join(CSV_COLUMNS)!r}")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name: data[:, i] for i, name in enumerate(columns)}
