"""The eq. 7 optimal control problem as one CasADi NLP, built once per horizon and re-solved every step.

Decision variables, stage-ordered for fatrop (u_0, x_1, u_1, ..., x_N; x_0 is a parameter):

- state x_k = (s_k, v_k): front position relative to the current one [m] and speed [m/s];
- control u_k = (a_k, b_k, sigma_k, eps_k): net acceleration [m/s^2], braking part of the traction
  force per unit mass [m/s^2], speed-window slack [m/s], "too close" spacing slack [m].

Plant (SUMO's Euler update): v_{k+1} = v_k + a_k dt, s_{k+1} = s_k + v_{k+1} dt.

Traction/braking split (eq. 2 made exact). Eq. 1 gives the gross traction force per unit mass
u = a + p(v), p(v) = (rho C_d A / 2M) v^2 + g (mu cos(theta) + sin(theta)). Writing u = u+ - u- with
u+ = u + b, u- = b, b >= 0, b >= -u, the wheel power of eq. 2 in one consistent form is
P_w / M = v (u+ - eta_rec u-) = v (u + (1 - eta_rec) b): drag and rolling resistance are counted once
(inside u), braking earns a credit eta_rec < 1 instead of costing fuel, and at the optimum
b = max(0, -u) exactly (any larger b only costs). The speed factor v of the power is the previous
plan's speed at the same time (a parameter), so the cost is convex in the decision variables;
this is sequential convex programming, and the two agree once the plan has converged.

Cost (eq. 7), per stage: phi1 * fuel / distance + phi2 * eps^2 + phi3 * (v - v_ref)^2 + phi4 * a^2
+ rho1 * sigma + rho2 * sigma^2, the fuel term in g/km over the predicted distance of the previous
plan. The spacing penalty is one-sided: eps >= (S0 + t_hw v + buffer) - gap.

Hard constraints: the safe gap gap_{k+1} >= S0 + t_hw v_{k+1} - r_{k+1}, where the relief r is zero
unless the vehicle starts inside the safe gap (then it shrinks linearly to zero within half the
horizon: a recovery tube instead of an infeasible problem); the braking condition (the follower
can stop behind a leader braking at full deceleration: tau v_{k+1} + D(v_{k+1}) <= gap_k - S0 +
D_l(v_l,k), with tau the reaction time: dt for the exact Euler stopping check of connected vehicles,
or SUMO's Krauss tau when its safe speed is kept, see :mod:`cosim.planner.mpc`); the stop line at red (s_{k+1} + e_{k+1} D(v_{k+1}) <= ub_{k+1}, with
e = 1 when the move into label k+1 happens under red, which is SUMO's "can still stop" check);
accel/decel and speed limits. D(v) = (v - b dt / 2)^2 / (2 b) bounds the Euler braking distance
from above. Soft: the speed window v_lo - sigma <= v <= v_hi + sigma.

Every physical constant enters as a parameter, so the generated C code depends only on N and the
solver, and one compiled library (see :mod:`cosim.planner.mpc_cache`) serves every scenario.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from cosim.planner.mpc_schedule import brake_distance

NX, NU = 2, 4
SCALARS = ("v0", "dt", "decel", "min_gap", "t_hw", "length", "tau", "c_drag", "c_roll", "brake_loss",
           "w_fuel", "w_space", "w_track", "w_track_end", "w_effort", "w_slack1", "w_slack2", "buffer",
           "w_reg")
STAGE_ARRAYS = (("leader_s", 1), ("leader_brake", 0), ("stop_ub", 0), ("stop_env", 0), ("v_lo", 0),
                ("v_hi", 0), ("v_ref", 0), ("v_bar", 0), ("gap_relief", 0))


class Layout:
    """Index map of the parameter vector and of the decision vector for horizon N."""

    def __init__(self, n: int):
        self.n = n
        self.index: dict[str, int | slice] = {}
        i = 0
        for name in SCALARS:
            self.index[name] = i
            i += 1
        for name, extra in STAGE_ARRAYS:
            self.index[name] = slice(i, i + n + extra)
            i += n + extra
        self.n_p = i
        self.n_w = n * NU + n * NX

    def u_offset(self, k: int) -> int:
        """Index of a_k in the decision vector."""
        return k * (NU + NX)

    def x_offset(self, k: int) -> int:
        """Index of s_k (k >= 1) in the decision vector."""
        return k * (NU + NX) - NX

    def split(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(s[1..N], v[1..N], u[0..N-1, :]) from a decision vector (views, no copies)."""
        blk = np.asarray(w, dtype=float).reshape(self.n, NU + NX)
        return blk[:, NU], blk[:, NU + 1], blk[:, :NU]

    def pack(self, s: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        blk = np.empty((self.n, NU + NX))
        blk[:, :NU] = u
        blk[:, NU] = s
        blk[:, NU + 1] = v
        return blk.ravel()


@dataclass(frozen=True)
class Symbolic:
    """The NLP in CasADi SX form plus the constant constraint bounds and equality flags."""

    w: ca.SX
    p: ca.SX
    f: ca.SX
    g: ca.SX
    lbg: np.ndarray
    ubg: np.ndarray
    equality: tuple[bool, ...]
    layout: Layout



def unpack(P, lay: Layout) -> tuple[dict, dict]:
    """Named views of a parameter vector (SX, MX or numpy)."""
    return ({name: P[lay.index[name]] for name in SCALARS},
            {name: P[lay.index[name]] for name, _ in STAGE_ARRAYS})


def stage(q: dict, arr: dict, k: int, n: int, s, v, u) -> tuple[object, object, list, object]:
    """Stage k of eq. 7 from state (s_k, v_k) and control u_k: next state, rows (expr, lo, hi), cost.

    Shared by the fatrop/IPOPT NLP below and the plain ``Opti`` reference (bench, tests), so both
    solve literally the same problem."""
    inf = ca.inf
    dt, bdec = q["dt"], q["decel"]
    a, brk, sig, eps = u[0], u[1], u[2], u[3]
    vn = v + a * dt
    sn = s + vn * dt
    vb = arr["v_bar"][k]
    p_lin = q["c_roll"] + q["c_drag"] * vb * (2.0 * vn - vb)   # tangent of p(v) at v_bar (<= p)
    gap_k = arr["leader_s"][k] - q["length"] - s
    gap_k1 = arr["leader_s"][k + 1] - q["length"] - sn
    rows = [
        (brk + a + p_lin, 0.0, inf),                                            # b >= -u
        (vn - sig - arr["v_hi"][k], -inf, 0.0),                                 # soft window
        (vn + sig - arr["v_lo"][k], 0.0, inf),
        (q["tau"] * vn + brake_distance(vn, bdec, dt) - gap_k + q["min_gap"]
         - arr["leader_brake"][k], -inf, 0.0),                                  # braking condition
        (q["min_gap"] + q["t_hw"] * vn - gap_k1 - arr["gap_relief"][k], -inf, 0.0),  # hard safe gap
        (q["min_gap"] + q["t_hw"] * vn + q["buffer"] - eps - gap_k1, -inf, 0.0),     # too close
        (sn + arr["stop_env"][k] * brake_distance(vn, bdec, dt) - arr["stop_ub"][k], -inf, 0.0),
    ]
    p_true = q["c_roll"] + q["c_drag"] * vn ** 2
    w_tr = q["w_track_end"] if k == n - 1 else q["w_track"]
    cost = (q["w_fuel"] * vb * (a + p_true + q["brake_loss"] * brk) * dt
            + q["w_space"] * eps ** 2 + w_tr * (vn - arr["v_ref"][k]) ** 2 + q["w_effort"] * a ** 2
            + q["w_slack1"] * sig + q["w_slack2"] * sig ** 2 + q["w_reg"] * brk ** 2)
    return sn, vn, rows, cost


def build_symbolic(n: int) -> Symbolic:
    """Assemble the NLP of the module docstring for horizon ``n``."""
    lay = Layout(n)
    P = ca.SX.sym("p", lay.n_p)
    q, arr = unpack(P, lay)
    w, g, lbg, ubg, eq = [], [], [], [], []
    f = 0
    s, v = ca.SX(0), q["v0"]
    for k in range(n):
        u = ca.SX.sym(f"u{k}", NU)
        x1 = ca.SX.sym(f"x{k + 1}", NX)
        sn, vn, rows, cost = stage(q, arr, k, n, s, v, u)
        w += [u, x1]
        # gap-closing constraint first (fatrop's structure detection)
        g.append(x1 - ca.vertcat(sn, vn))
        lbg += [0.0, 0.0]
        ubg += [0.0, 0.0]
        eq += [True, True]
        for expr, lo, hi in rows:
            g.append(expr)
            lbg.append(lo)
            ubg.append(hi)
            eq.append(False)
        f += cost
        s, v = x1[0], x1[1]
    return Symbolic(ca.vertcat(*w), P, f, ca.vertcat(*g), np.array(lbg), np.array(ubg), tuple(eq), lay)


def variable_bounds(lay: Layout, vmin_mps: float, vmax_mps: float, decel_mps2: float,
                    accel_mps2: float) -> tuple[np.ndarray, np.ndarray]:
    """lbx/ubx: accel/decel limits (SUMO's), speed limits, non-negative slacks and braking part."""
    lbx = np.full(lay.n_w, -np.inf)
    ubx = np.full(lay.n_w, np.inf)
    for k in range(lay.n):
        o = lay.u_offset(k)
        lbx[o], ubx[o] = -decel_mps2, accel_mps2
        lbx[o + 1:o + NU] = 0.0
        lbx[o + NU + 1], ubx[o + NU + 1] = vmin_mps, vmax_mps
    return lbx, ubx


def solver_options(name: str, sym: Symbolic, tol: float, max_iter: int) -> dict:
    """Options for the chosen NLP plugin (measured in bench/bench_mpc.py)."""
    if name == "fatrop":
        return {"structure_detection": "auto", "equality": list(sym.equality), "print_time": False,
                "record_time": False, "error_on_fail": False,
                "fatrop": {"print_level": 0, "tol": tol, "max_iter": max_iter, "mu_init": 1e-3,
                           "bound_push": 1e-3, "bound_frac": 1e-3}}
    if name == "ipopt":
        return {"print_time": False, "error_on_fail": False,
                "ipopt": {"print_level": 0, "sb": "yes", "tol": tol, "max_iter": max_iter,
                          "warm_start_init_point": "yes", "mu_init": 1e-3, "mu_strategy": "adaptive",
                          "warm_start_bound_push": 1e-6, "warm_start_mult_bound_push": 1e-6}}
    raise ValueError(f"unknown MPC solver {name!r}")


def wrap(solver: ca.Function, lbx: np.ndarray, ubx: np.ndarray, sym: Symbolic, duals: bool) -> ca.Function:
    """One callable with the bounds baked in: (w0, p) -> w, or with ``duals`` (IPOPT's warm start)
    (w0, p, lam_x0, lam_g0) -> (w, lam_x, lam_g). Fewer arguments, less conversion per call."""
    lay = sym.layout
    w0 = ca.MX.sym("w0", lay.n_w)
    p = ca.MX.sym("p", lay.n_p)
    bounds = dict(lbx=ca.DM(lbx), ubx=ca.DM(ubx), lbg=ca.DM(sym.lbg), ubg=ca.DM(sym.ubg))
    if not duals:
        r = solver(x0=w0, p=p, **bounds)
        return ca.Function("mpc_step", [w0, p], [r["x"]])
    lx = ca.MX.sym("lam_x0", lay.n_w)
    lg = ca.MX.sym("lam_g0", sym.g.shape[0])
    r = solver(x0=w0, p=p, lam_x0=lx, lam_g0=lg, **bounds)
    return ca.Function("mpc_step", [w0, p, lx, lg], [r["x"], r["lam_x"], r["lam_g"]])
