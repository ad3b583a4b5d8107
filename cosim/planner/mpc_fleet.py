"""All connected vehicles of a step planned together (``mpc.backend = "batch"``, the default).

Per step, :meth:`BatchFleet.make_steps`:

1. prepares every vehicle as :class:`cosim.planner.mpc.MPCController` does (reference from SPaT,
   leader prediction, parameter vector, shifted warm start), with the SPaT-derived light programs
   shared by all vehicles of the step (:mod:`cosim.planner.spat_shared`);
2. solves all K problems in one call of the batched interior-point method
   (:class:`cosim.planner.mpc_batch.CBatch`: the same NLP, exact to ~1e-6 m/s, no per-call
   Python or ``stats()``; CasADi/fatrop is not involved);
3. finishes every vehicle exactly like the reference path (first-move safety check, plan for the
   follower, fallback). A vehicle whose batched solve did not converge is re-solved by the
   per-vehicle fatrop path before any fallback, and its status says so.

Steps 1-3 keep their per-vehicle Python where it decides and do the rest over the batch
(``fast_glue``, :mod:`cosim.planner.batch_glue`: the finite check, the solution's views and the plan's
absolute positions as (K, n) array operations, the batch stacked in one ``np.array`` call);
:meth:`BatchFleet.make_steps_reference` is the code as it was, and tests/test_batch_glue.py checks
that both give the same commands and controller state on real steps.

Between 1 and 2 the stacked parameters get the start relief
(:func:`cosim.planner.mpc_problem.relieve_start`, vectorised over the batch: ~2 us per vehicle): a
vehicle standing where SUMO let it stop, inside the NLP's hard gap or braking condition or past its
stop-line bound, has a feasible problem instead of a 60-iteration miss, a fatrop re-solve and a
fallback.

The NLP's speed and acceleration bounds are each vehicle's own (the observation's v_min and speed
limit, the vType's max decel and accel) and go to the solver as per-vehicle data beside the parameter
vector, so every vehicle of a step with the same horizon is solved in one call, whatever its lane's
limit and speed factor. Each vehicle's problem, iterations and stopping test are its own, so a plan
does not depend on which vehicles share its batch (``split_by_bounds`` = True restores the old one
batch per (v_min, v_max), for the tests that show this: tests/test_batch_keys.py).

Per-vehicle status and iterations come from the batch; the batch's wall time is split over its
vehicles in proportion to their iterations (each vehicle's ``solve_ms``).

Why this is the default (bench/bench_mpc_scaling.py, same run, CPU per connected vehicle-step of the
whole controller): 0.58 / 0.55 / 0.58 ms against fatrop's 1.69 / 2.02 / 2.61 ms at 8 / 50 / 200
vehicles (2.9x / 3.7x / 4.5x). One fatrop call costs ~0.2 ms of interface plus ~0.09 ms per iteration
(~7 iterations on corridor8, ~17 in a dense 200-vehicle platoon); the batched method costs ~15 us per
iteration and vehicle in C. Worker processes are not used (not measured): one step of 200 vehicles
plans in ~0.12 s of CPU in one process, the controllers' state would have to live in the workers and
every step's observations and commands cross over, and the second core is shared with SUMO and
other runs.
"""

from __future__ import annotations

import time

import numpy as np

from cosim.sim.observation import Command
from cosim.planner import batch_glue
from cosim.planner.context import ControllerContext
from cosim.planner.mpc import MPCController
from cosim.planner.mpc_batch import BatchIPM
from cosim.planner.mpc_batch_c import CBatch
from cosim.planner.mpc_problem import relieve_start


class BatchFleet:
    """The ``make_steps`` / ``remove`` fleet of :class:`cosim.planner.per_vehicle.PerVehicleFleet`,
    with one batched solve per step and horizon."""

    split_by_bounds = False     # True: one batch per (v_min, v_max) as before issue 29 item 1 (tests only)
    # the step's glue over the batch (issue 29 item 3: cosim.planner.batch_glue), or False: the
    # reference make_steps_reference, as before (tests/test_batch_glue.py compares the two)
    fast_glue = True

    def __init__(self, ctx: ControllerContext, rescue: bool = True):
        self.ctx, self.rescue = ctx, rescue
        self.controllers: dict[str, MPCController] = {}
        self.solvers: dict[int, object] = {}        # by horizon (one C library per layout)
        self.batch_sizes: list[int] = []

    def _solver(self, ctl: MPCController):
        solver = self.solvers.get(ctl.layout.n)
        if solver is None:
            try:
                solver = CBatch(ctl.layout, cache_dir=self.ctx.mpc.cache_dir)
            except (RuntimeError, OSError):          # no C compiler: the same method in numpy
                solver = BatchIPM(ctl.layout)
            self.solvers[ctl.layout.n] = solver
        return solver

    def _key(self, ctl: MPCController) -> tuple:
        """The batch of a vehicle: its horizon (the NLP's structure), and its speed bounds if split."""
        return (ctl.layout.n, ctl.vmin, ctl.vmax) if self.split_by_bounds else (ctl.layout.n,)

    def make_steps(self, observations: dict) -> dict:
        """Commands for every vehicle of ``observations`` (vehicle id -> Observation), same keys."""
        if not self.fast_glue:
            return self.make_steps_reference(observations)
        out: dict[str, Command] = {}
        groups: dict = {}
        ctls, split = self.controllers, self.split_by_bounds
        for vid, obs in observations.items():
            ctl = ctls.get(vid)
            if ctl is None:
                ctl = ctls[vid] = MPCController(self.ctx, obs.index)
            prep = ctl.prepare(obs)
            if isinstance(prep, str):
                out[vid] = ctl.finish(obs, None, None, None, prep, 0, False, 0.0)
                continue
            key = (ctl.layout.n, ctl.vmin, ctl.vmax) if split else ctl.layout.n     # _key, the same batches
            batch = groups.get(key)
            if batch is None:
                batch = groups[key] = []
            batch.append((vid, obs, ctl, prep))
        for batch in groups.values():
            self._solve_batch(batch, out)
        return {vid: out[vid] for vid in observations}

    def _solve_batch(self, batch: list, out: dict) -> None:
        """One batch of :meth:`make_steps` (vehicles of one key): stacked, relieved, solved in one
        call and finished into ``out``, as :meth:`make_steps_reference` does, with the per-vehicle part
        of ``finish`` that is not data-dependent computed over the batch (:func:`batch_glue.batch_views`)."""
        ctl0 = batch[0][2]
        lay = ctl0.layout
        solver = self._solver(ctl0)
        P = np.array([item[2].p for item in batch])
        W0 = np.array([item[3][2] for item in batch])
        limits = np.array([(c.vmin, c.vmax, c.decel, c.accel) for _, _, c, _ in batch])
        # a start no trajectory keeps inside the hard rows gets the least relief (mpc_problem.relieve_start),
        # in the vehicle's own parameters too: a fatrop rescue solves the same problem
        for i in np.flatnonzero(relieve_start(P, lay, limits[:, 0])):
            batch[i][2].p[:] = P[i]
        t0 = time.perf_counter()
        try:
            W, ok, iters, status = solver.solve(P, W0, limits)
        except Exception as exc:                 # never crash the loop: every vehicle re-solves alone
            W, ok = np.full_like(W0, np.nan), np.zeros(len(batch), dtype=bool)
            iters, status = np.zeros(len(batch), dtype=int), [f"error: {type(exc).__name__}"] * len(batch)
        total_ms = (time.perf_counter() - t0) * 1e3
        share = (iters + 1) / float(np.sum(iters + 1))
        ms = total_ms * share
        self.batch_sizes.append(len(batch))
        finite, S, V, X = batch_glue.batch_views(W, lay.n, [item[1].position_m for item in batch])
        oks, its = np.asarray(ok, dtype=bool).tolist(), np.asarray(iters).tolist()
        for i, (vid, obs, ctl, prep) in enumerate(batch):
            if oks[i] and finite[i]:
                out[vid] = batch_glue.finish_solved(ctl, obs, prep[0], prep[1], W[i], S[i], V[i], X[i], status[i],
                                                    its[i], ms[i])
            elif oks[i] or not self.rescue:
                out[vid] = ctl.finish(obs, prep[0], prep[1], W[i], status[i], its[i], oks[i], ms[i])
            else:                                # rescue: the reference solver for this vehicle
                out[vid] = ctl.solve_prepared(obs, prep, f"batch {status[i]} -> ", its[i], ms[i])

    def make_steps_reference(self, observations: dict) -> dict:
        """:meth:`make_steps` as it was before issue 29's batch glue (``fast_glue`` False): the batch
        stacked from per-vehicle lists and every vehicle finished from its own solution."""
        out: dict[str, Command] = {}
        todo = []
        for vid, obs in observations.items():
            ctl = self.controllers.get(vid)
            if ctl is None:
                ctl = self.controllers[vid] = MPCController(self.ctx, obs.index)
            prep = ctl.prepare(obs)
            if isinstance(prep, str):
                out[vid] = ctl.finish(obs, None, None, None, prep, 0, False, 0.0)
            else:
                todo.append((vid, obs, ctl, prep))
        groups: dict[tuple, list] = {}
        for item in todo:                            # one batch per horizon: the NLP's structure
            groups.setdefault(self._key(item[2]), []).append(item)
        for batch in groups.values():
            solver = self._solver(batch[0][2])
            P = np.stack([c.p for _, _, c, _ in batch])
            W0 = np.stack([prep[2] for _, _, _, prep in batch])
            limits = np.array([(c.vmin, c.vmax, c.decel, c.accel) for _, _, c, _ in batch])
            # a start no trajectory keeps inside the hard rows gets the least relief (mpc_problem.relieve_start),
            # in the vehicle's own parameters too: a fatrop rescue solves the same problem
            for i in np.flatnonzero(relieve_start(P, batch[0][2].layout, limits[:, 0])):
                batch[i][2].p[:] = P[i]
            t0 = time.perf_counter()
            try:
                W, ok, iters, status = solver.solve(P, W0, limits)
            except Exception as exc:                 # never crash the loop: every vehicle re-solves alone
                W, ok = np.full_like(W0, np.nan), np.zeros(len(batch), dtype=bool)
                iters, status = np.zeros(len(batch), dtype=int), [f"error: {type(exc).__name__}"] * len(batch)
            total_ms = (time.perf_counter() - t0) * 1e3
            share = (iters + 1) / float(np.sum(iters + 1))
            self.batch_sizes.append(len(batch))
            for i, (vid, obs, ctl, (ref, lead, w0)) in enumerate(batch):
                if ok[i] or not self.rescue:
                    out[vid] = ctl.finish(obs, ref, lead, W[i], status[i], int(iters[i]), bool(ok[i]),
                                          total_ms * share[i])
                else:                                # rescue: the reference solver for this vehicle
                    out[vid] = ctl.solve_prepared(obs, (ref, lead, w0), f"batch {status[i]} -> ", int(iters[i]),
                                                  total_ms * share[i])
        return {vid: out[vid] for vid in observations}

    def remove(self, vehicle_id: str) -> None:
        """Forget a vehicle that has left the network."""
        self.controllers.pop(vehicle_id, None)
