"""Trajectory logs as plain CSV: ``t,q1,q1dot,q2,q2dot,u``.

One row per control step k: t = k dt (s), the plant's public state at t_k (rad,
rad/s), and the torque u applied on [t_k, t_k + dt) (N*m).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from acrobot_drake.state import PUBLIC_STATE_NAMES

#: The CSV header, exactly.
CSV_COLUMNS: tuple[str, ...] = ("t", *PUBLIC_STATE_NAMES, "u")


def write_csv(path: Path, *, t: np.ndarray, x: np.ndarray, u: np.ndarray) -> None:
    """Writes t (K,), x (K, 4) and u (K,) with full float precision."""
    table = np.column_stack([t, x, u])
    np.savetxt(path, table, delimiter=",", header=",".join(CSV_COLUMNS), comments="", fmt="%.17g")


def read_csv(path: Path) -> dict[str, np.ndarray]:
    """Reads a log back as column name -> (K,) array.

    Raises:
        ValueError: the header is not exactly ``CSV_COLUMNS``.
    """
    path = Path(path)
    with path.open() as f:
        header = f.readline().strip()
    if header != ",".join(CSV_COLUMNS):
        raise ValueError(f"{path}: header {header!r} is not {','.join(CSV_COLUMNS)!r}")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name: data[:, i] for i, name in enumerate(CSV_COLUMNS)}
