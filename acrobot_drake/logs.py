"""Trajectory logs as plain CSV: ``t,q1,q1dot,q2,q2dot,u``.

One row per control step k: t = k dt (s), the plant's public state at t_k (rad,
rad/s), and the torque u applied on [t_k, t_k + dt) (N*m). When a Kalman
filter ran, four more columns ``q1_hat,q1dot_hat,q2_hat,q2dot_hat`` hold the
estimate the controller used at t_k.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from acrobot_drake.state import PUBLIC_STATE_NAMES

#: The CSV header, exactly (full state feedback).
CSV_COLUMNS: tuple[str, ...] = ("t", *PUBLIC_STATE_NAMES, "u")
#: The header when the controllers were fed a Kalman filter's estimate.
CSV_COLUMNS_WITH_ESTIMATE: tuple[str, ...] = (*CSV_COLUMNS, *(f"{name}_hat" for name in PUBLIC_STATE_NAMES))


def write_csv(path: Path, *, t: np.ndarray, x: np.ndarray, u: np.ndarray, x_hat: np.ndarray | None = None) -> None:
    """Writes t (K,), x (K, 4), u (K,) and, if given, x_hat (K, 4) with full float precision."""
    columns = [t, x, u] if x_hat is None else [t, x, u, x_hat]
    header = CSV_COLUMNS if x_hat is None else CSV_COLUMNS_WITH_ESTIMATE
    np.savetxt(path, np.column_stack(columns), delimiter=",", header=",".join(header), comments="", fmt="%.17g")


def read_csv(path: Path) -> dict[str, np.ndarray]:
    """Reads a log back as column name -> (K,) array.

    Raises:
        ValueError: the header is neither ``CSV_COLUMNS`` nor ``CSV_COLUMNS_WITH_ESTIMATE``.
    """
    path = Path(path)
    with path.open() as f:
        header = f.readline().strip()
    for columns in (CSV_COLUMNS, CSV_COLUMNS_WITH_ESTIMATE):
        if header == ",".join(columns):
            break
    else:
        raise ValueError(f"{path}: header {header!r} is not {','.join(CSV_COLUMNS)!r} (+ estimate columns)")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name: data[:, i] for i, name in enumerate(columns)}
