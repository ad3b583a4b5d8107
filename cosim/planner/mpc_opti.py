"""The plain reference: eq. 7 written with CasADi's ``Opti`` stack and solved by IPOPT.

Same variables, stage terms (:func:`cosim.planner.mpc_problem.stage`), bounds and parameters as the
production solver, but the way most CasADi MPC examples are written: ``Opti`` variables and
parameters, ``opti.solve()`` each step, warm-started with ``set_initial`` from the previous
solution, CasADi's virtual machine, default IPOPT options. The benchmark's speed-up is measured
against this; the tests check that both give the same solution.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from cosim.planner.mpc_problem import NU, NX, Layout, stage, unpack


class OptiReference:
    """eq. 7 for horizon ``n`` in ``Opti`` form; :meth:`solve` takes the production parameter vector."""

    def __init__(self, n: int, vmin_mps: float, vmax_mps: float, decel_mps2: float, accel_mps2: float):
        self.layout = lay = Layout(n)
        opti = ca.Opti()
        self.P = opti.parameter(lay.n_p)
        self.U = opti.variable(NU, n)
        self.X = opti.variable(NX, n)          # x_1 .. x_N; x_0 = (0, v0) is a parameter
        q, arr = unpack(self.P, lay)
        cost = 0
        s, v = 0, q["v0"]
        for k in range(n):
            sn, vn, rows, c = stage(q, arr, k, n, s, v, self.U[:, k])
            opti.subject_to(self.X[0, k] == sn)
            opti.subject_to(self.X[1, k] == vn)
            for expr, lo, hi in rows:
                if np.isfinite(lo):
                    opti.subject_to(expr >= lo)
                if np.isfinite(hi):
                    opti.subject_to(expr <= hi)
            cost += c
            s, v = self.X[0, k], self.X[1, k]
        opti.subject_to(opti.bounded(-decel_mps2, self.U[0, :], accel_mps2))
        opti.subject_to(ca.vec(self.U[1:, :]) >= 0)
        opti.subject_to(opti.bounded(vmin_mps, self.X[1, :], vmax_mps))
        opti.minimize(cost)
        opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes"})
        self.opti = opti
        self.iterations = 0
        self.status = ""

    def solve(self, p: np.ndarray, w0: np.ndarray | None = None) -> np.ndarray | None:
        """Decision vector in the production layout, or None if IPOPT fails."""
        opti, lay = self.opti, self.layout
        opti.set_value(self.P, p)
        if w0 is not None:
            s, v, u = lay.split(w0)
            opti.set_initial(self.U, u.T)
            opti.set_initial(self.X, np.vstack([s, v]))
        try:
            sol = opti.solve()
        except RuntimeError:
            self.status = str(opti.stats().get("return_status", "failed"))
            return None
        st = sol.stats()
        self.iterations, self.status = int(st.get("iter_count", 0)), str(st.get("return_status", ""))
        x = np.asarray(sol.value(self.X)).reshape(NX, lay.n)
        u = np.asarray(sol.value(self.U)).reshape(NU, lay.n)
        return lay.pack(x[0], x[1], u.T)
