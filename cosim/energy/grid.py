"""Positions on the uniform SOC grids shared by the DP, the MDP and the MPC-EMS."""

from __future__ import annotations

import numpy as np


def grid_position(soc, lo, ds: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Lower bracket index and upper weight of (finite) ``soc`` on the uniform grid lo + i ds (i < n), clamped
    to the grid; ``lo`` may be an array broadcasting with ``soc``. Positions within 1e-9 of a grid point snap
    to it, so that an unchanged SOC stays exactly on its point."""
    x = np.clip((soc - lo) / ds, 0.0, n - 1.0)
    r = np.rint(x)
    x = np.where(np.abs(x - r) < 1e-9, r, x)
    j = np.minimum(x.astype(np.int64), n - 2)
    return j, x - j
