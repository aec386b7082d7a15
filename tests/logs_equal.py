"""One check several tests share: two logged runs are the same bit for bit."""

import numpy as np


def assert_same_logs(a, b) -> None:
    """Every logged signal of two trajectories equal bit for bit (the same operations
    on the same data), except solve_time, the one wall-clock measurement."""
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.u, b.u)
    np.testing.assert_array_equal(a.x_final, b.x_final)
    assert set(a.signals) == set(b.signals)
    for name in a.signals:
        if name != "solve_time":
            np.testing.assert_array_equal(a.signals[name], b.signals[name], err_msg=name)
