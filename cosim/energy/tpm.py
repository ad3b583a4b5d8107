"""Power-demand transition probability matrix (eq. 13), a maximum-likelihood estimate.

Grids (documented, from ``EnergyConfig``): ``p_dem_bins`` uniform power bins between
``p_dem_min_kw`` and ``p_dem_max_kw`` (demand outside goes to the end bins) and ``speed_bins``
uniform speed bins on [0, ``speed_max_mps``] (faster goes to the last bin). A *cell* is a
(speed bin, power bin) pair, index ``c = iv * n_p + ip``.

Counts are taken over consecutive steps of every trace (one or many vehicles, one or many runs):
N[c, c'] = number of transitions from cell c to cell c'. Eq. 13 is the speed-conditioned marginal
p_{nk,m} = P(P_dem = m | P_dem = n, v = k) = sum_{v'} N[(k, n), (v', m)] / N_{nk}; the joint matrix
``matrix[c, c']`` additionally predicts the next speed bin (needed when speed is part of the RL state).

Fallback for a row with no observed transition (documented, in order):
  1. the speed-pooled row of the same power bin, P(m | n) = sum_k N_{nk,m} / sum_k N_{nk}, with the
     speed bin kept (v' = v) -- ``fallback`` code 1;
  2. if the power bin was never left at any speed: stay in the same cell (identity row) -- code 2.
Every row of ``matrix`` is therefore stochastic (sums to 1).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np

from cosim.energy.demand import Trace
from cosim.energy.settings import EnergyConfig


@dataclass(frozen=True, eq=False)
class DemandGrid:
    p_edges_w: np.ndarray
    v_edges_mps: np.ndarray

    @classmethod
    def from_config(cls, cfg: EnergyConfig) -> "DemandGrid":
        return cls(np.linspace(cfg.p_dem_min_kw, cfg.p_dem_max_kw, cfg.p_dem_bins + 1) * 1000.0,
                   np.linspace(0.0, cfg.speed_max_mps, cfg.speed_bins + 1))

    @property
    def n_p(self) -> int:
        return self.p_edges_w.size - 1

    @property
    def n_v(self) -> int:
        return self.v_edges_mps.size - 1

    @property
    def n_cells(self) -> int:
        return self.n_p * self.n_v

    def p_bin(self, p_w) -> np.ndarray:
        return np.clip(np.searchsorted(self.p_edges_w, p_w, side="right") - 1, 0, self.n_p - 1)

    def v_bin(self, v_mps) -> np.ndarray:
        return np.clip(np.searchsorted(self.v_edges_mps, v_mps, side="right") - 1, 0, self.n_v - 1)

    def cell(self, p_w, v_mps) -> np.ndarray:
        return self.v_bin(v_mps) * self.n_p + self.p_bin(p_w)

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """(power [W], speed [m/s]) at the centre of every cell."""
        pc = 0.5 * (self.p_edges_w[1:] + self.p_edges_w[:-1])
        vc = 0.5 * (self.v_edges_mps[1:] + self.v_edges_mps[:-1])
        return np.tile(pc, self.n_v), np.repeat(vc, self.n_p)


@dataclass(frozen=True, eq=False)
class TPM:
    grid: DemandGrid
    counts: np.ndarray      # (n_c, n_c) transition counts N[c, c']
    matrix: np.ndarray      # (n_c, n_c) row-stochastic, fallback applied
    fallback: np.ndarray    # (n_c,) 0 = MLE row, 1 = speed-pooled row, 2 = identity
    occupancy: np.ndarray   # (n_c,) samples seen in each cell
    p_mean_w: np.ndarray    # (n_c,) mean demand of the samples in the cell (cell centre if none)
    v_mean_mps: np.ndarray  # (n_c,) mean speed of the samples in the cell (cell centre if none)

    def eq13(self) -> np.ndarray:
        """P(P_dem' = m | P_dem = n, v = k) as an array [k, n, m] (eq. 13, fallback applied)."""
        g = self.grid
        return self.matrix.reshape(g.n_v, g.n_p, g.n_v, g.n_p).sum(axis=2)

    def pooled(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Speed-pooled chain over power bins: (matrix [n, m], occupancy, p_mean_w, v_mean_mps)."""
        g = self.grid
        cnt = self.counts.reshape(g.n_v, g.n_p, g.n_v, g.n_p).sum(axis=(0, 2))
        rows = cnt.sum(1)
        mat = np.where(rows[:, None] > 0, cnt / np.maximum(rows, 1)[:, None], np.eye(g.n_p))
        occ = self.occupancy.reshape(g.n_v, g.n_p)
        tot = occ.sum(0)
        pc, vc = g.centres()
        p_m = np.where(tot > 0, (occ * self.p_mean_w.reshape(g.n_v, g.n_p)).sum(0) / np.maximum(tot, 1),
                       pc[:g.n_p])
        v_m = np.where(tot > 0, (occ * self.v_mean_mps.reshape(g.n_v, g.n_p)).sum(0) / np.maximum(tot, 1),
                       0.5 * (g.v_edges_mps[0] + g.v_edges_mps[-1]))
        return mat, tot, p_m, v_m


def estimate_tpm(traces: Iterable[Trace], grid: DemandGrid) -> TPM:
    """Maximum-likelihood TPM of eq. 13 from any number of traces (module doc for the fallback)."""
    n = grid.n_cells
    counts = np.zeros((n, n))
    occ = np.zeros(n)
    p_sum = np.zeros(n)
    v_sum = np.zeros(n)
    for tr in traces:
        c = grid.cell(tr.p_dem_w, tr.speed_mps)
        np.add.at(occ, c, 1.0)
        np.add.at(p_sum, c, tr.p_dem_w)
        np.add.at(v_sum, c, tr.speed_mps)
        ok = tr.contiguous
        np.add.at(counts, (c[:-1][ok], c[1:][ok]), 1.0)
    pc, vc = grid.centres()
    p_mean = np.where(occ > 0, p_sum / np.maximum(occ, 1), pc)
    v_mean = np.where(occ > 0, v_sum / np.maximum(occ, 1), vc)
    rows = counts.sum(1)
    matrix = np.zeros((n, n))
    seen = rows > 0
    matrix[seen] = counts[seen] / rows[seen, None]
    fallback = np.zeros(n, dtype=np.int8)
    # speed-pooled rows per power bin
    cnt4 = counts.reshape(grid.n_v, grid.n_p, grid.n_v, grid.n_p)
    pooled = cnt4.sum(axis=(0, 2))
    pooled_rows = pooled.sum(1)
    for c in np.flatnonzero(~seen):
        iv, ip = divmod(int(c), grid.n_p)
        if pooled_rows[ip] > 0:
            matrix[c, iv * grid.n_p:(iv + 1) * grid.n_p] = pooled[ip] / pooled_rows[ip]
            fallback[c] = 1
        else:
            matrix[c, c] = 1.0
            fallback[c] = 2
    return TPM(grid, counts, matrix, fallback, occ, p_mean, v_mean)
