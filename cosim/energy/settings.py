"""Settings of the offline energy stage (Section III). Owned by cosim.energy; validated by cosim.settings.config.

Every field is a scenario key ``energy.<name>`` (sweepable by dotted path). Units are in the names or
the docs. Cross-field checks (soc_min < soc_initial < soc_max, ...) are done by
:func:`cosim.energy.settings.check` when the stage starts.
"""

from __future__ import annotations

from dataclasses import dataclass

from cosim.settings.schema import spec


@dataclass(frozen=True)
class EnergyConfig:
    # ---- battery window and powertrain (eqs. 8-12) ---------------------------------------------------
    soc_initial: float = spec(0.6, 0.4, 0.8, "SOC(0) [-]")
    soc_min: float = spec(0.4, 0.0, 1.0, "SOC_min of eq. 8 [-]")
    soc_max: float = spec(0.8, 0.0, 1.0, "SOC_max of eq. 8 [-]")
    powertrain_file: str = spec("", doc="powertrain data file (JSON, path relative to the working directory); "
                                "empty = the packaged cosim/data/hev_parallel.json")
    motor_efficiency: str = spec("map", doc="motor efficiency: the DPM/ADVISOR map, or Table II's constant 0.95",
                                 choices=("map", "table2"))
    throttle_points: int = spec(21, 2, 201, "action grid th = linspace(0, 1, n); th = 0 is engine off [-]")
    shift_min_engine_speed_radps: float = spec(150.0, 100.0, 400.0,
                                               "gear rule: highest gear whose engine speed is >= this [rad/s]")
    charge_weight: float = spec(1000.0, 0.0, 1.0e6, "chi of eq. 8 (rl_paper): cost = fuel rate [g/s] + "
                                "chi (SOC - SOC0)^2, per second [g/s]")
    # ---- engine on/off state (cosim.energy.engine) ----------------------------------------------------
    engine_cost: str = spec("start", doc="'start': every strategy and the DP pay engine_start_g per engine start and "
                            "keep the minimum on/off times; 'paper': the paper's cost (fuel and SOC only, starts "
                            "free; starts are still counted)", choices=("start", "paper"))
    engine_start_g: float = spec(1.2, 0.0, 50.0, "fuel of one (warm) engine start [g]: ~10 s of this engine's idle "
                                 "fuel (0.124 g/s at 100 rad/s); Argonne (Gaines, Rask & Keller, 'Which is greener: "
                                 "idle, or stop and restart?', TRB 2013): a warm restart uses less fuel than ~10 s "
                                 "of idling")
    engine_min_on_s: float = spec(0.0, 0.0, 60.0, "minimum time the engine stays on once started; 0 = none [s]")
    engine_min_off_s: float = spec(0.0, 0.0, 60.0, "minimum time the engine stays off once stopped; 0 = none [s]")
    # ---- power-demand transition matrix (eq. 13) -----------------------------------------------------
    p_dem_min_kw: float = spec(-40.0, -500.0, 0.0, "lower edge of the power-demand grid; below it -> first bin [kW]")
    p_dem_max_kw: float = spec(50.0, 1.0, 500.0, "upper edge of the power-demand grid; above it -> last bin [kW]")
    p_dem_bins: int = spec(36, 2, 400, "uniform power-demand bins between the edges [-]")
    speed_max_mps: float = spec(20.0, 1.0, 60.0, "upper edge of the speed grid of eq. 13; above it -> last bin [m/s]")
    speed_bins: int = spec(20, 1, 200, "uniform speed bins on [0, speed_max_mps] [-]")
    tpm_scope: str = spec("run", doc="one TPM (and Q table) pooled over the run's platoon, or one per vehicle "
                          "(the paper's N^i)", choices=("run", "vehicle"))
    # ---- Q-learning (Table I, eqs. 14-17) ------------------------------------------------------------
    discount: float = spec(0.96, 0.0, 0.9999, "tau of eqs. 14-17 [-]")
    q_iterations: int = spec(10000, 100, 10_000_000, "paper schedule: number of sampled transitions N_K [-]")
    q_epsilon0: float = spec(0.2, 0.0, 1.0, "paper schedule: epsilon = q_epsilon0 * q_epsilon_decay^k [-]")
    q_epsilon_decay: float = spec(0.99, 0.0, 1.0, "paper schedule: per-transition decay of epsilon [-]")
    q_restart_steps: int = spec(100, 1, 1_000_000, "paper schedule: restart from a random state every n transitions "
                                "(as pymdptoolbox, the toolbox the paper used) [-]")
    rl_soc_points: int = spec(41, 3, 401, "SOC grid of the Q table on [soc_min, soc_max] [-]")
    rl_speed_state: bool = spec(True, doc="rl design: the speed bin is part of the state (paper design: SOC and "
                                "demand)")
    rl_charge_weight: float = spec(30.0, 0.0, 1.0e6, "rl design and MPC-EMS: chi of the charge-sustaining term [g/s]")
    rl_equivalent_fuel: bool = spec(True, doc="rl design and MPC-EMS: add the fuel equivalent of each step's battery "
                                    "energy (at equivalence_efficiency) to the cost")
    rl_policy: str = spec("lookahead", doc="rl design: apply the learned table by a one-step lookahead on its value "
                          "at the real demand and SOC, or read Q of the cell directly", choices=("lookahead", "table"))
    rl_sweeps: int = spec(100, 1, 100000, "rl design: synchronous Q-learning sweeps, each updating every (s, a) once "
                          "with one next demand cell drawn from the TPM [-]")
    infeasible_penalty_g: float = spec(1000.0, 1.0, 1.0e9,
                                       "MDP cost of a step where only SOC-violating actions remain [g]")
    # ---- MPC-EMS (ref. [28]) -------------------------------------------------------------------------
    mpc_ems_horizon_steps: int = spec(10, 1, 200, "receding horizon of the MPC-EMS [steps]")
    mpc_ems_prediction: str = spec("tpm", doc="demand forecast: TPM conditional mean, perfect preview of the log, "
                                   "or the current demand held constant", choices=("tpm", "preview", "constant"))
    mpc_ems_soc_points: int = spec(101, 5, 2001, "tpm forecast: SOC points on [soc_min, soc_max] of the tabulated "
                                   "cost-to-go of horizon steps 1..H (preview/constant use 41 on a local band) [-]")
    # ---- deterministic DP (the optimum) --------------------------------------------------------------
    dp_soc_points: int = spec(201, 201, 20001, "SOC grid of the DP's first pass on [soc_min, soc_max] [-]")
    dp_refine_points: int = spec(101, 0, 20001, "SOC points of the DP's second pass on a band around the first "
                                 "pass's path; 0 = no second pass [-]")
    dp_refine_half_width: float = spec(0.02, 0.002, 0.2, "half-width of that band; each further pass uses a quarter "
                                       "of the previous half-width [-]")
    dp_refine_passes: int = spec(2, 0, 4, "band passes after the first pass [-]")
    dp_marginal_delta_soc: float = spec(0.01, 0.001, 0.1, "SOC correction: the DP is also solved for final targets "
                                        "SOC0 +- delta; their central difference prices SOC [-]")
    # ---- rule-based thermostat -----------------------------------------------------------------------
    rule_soc_low: float = spec(0.57, 0.0, 1.0, "thermostat: start charging below this SOC [-]")
    rule_soc_high: float = spec(0.63, 0.0, 1.0, "thermostat: stop charging above this SOC [-]")
    rule_ev_max_kw: float = spec(6.0, 0.0, 200.0, "thermostat: electric-only below this transmission-input power [kW]")
    rule_charge_kw: float = spec(8.0, 0.0, 200.0, "thermostat: extra engine power while charging [kW]")
    rule_ev_off_kw: float = spec(3.0, 0.0, 200.0, "thermostat: with engine_cost = 'start', a running engine stops "
                                 "only below this transmission-input power (hysteresis under rule_ev_max_kw) [kW]")
    # ---- pricing battery energy as fuel ---------------------------------------------------------------
    equivalence_efficiency: float = spec(0.26, 0.05, 1.0, "fuel-to-battery efficiency that prices open-circuit "
                                         "battery energy as fuel (engine 0.35 x generator 0.85 x charging 0.87): the "
                                         "rl/MPC-EMS cost term and the fixed-efficiency corrected fuel column [-]")


def check(cfg: EnergyConfig, source: str = "energy") -> None:
    """Cross-field checks; raises ValueError naming the keys."""
    if not cfg.soc_min < cfg.soc_initial < cfg.soc_max:
        raise ValueError(f"{source}: need soc_min < soc_initial < soc_max, got {cfg.soc_min}, {cfg.soc_initial}, "
                         f"{cfg.soc_max}")
    if cfg.p_dem_min_kw >= cfg.p_dem_max_kw:
        raise ValueError(f"{source}: need p_dem_min_kw < p_dem_max_kw")
    if not cfg.soc_min <= cfg.rule_soc_low < cfg.rule_soc_high <= cfg.soc_max:
        raise ValueError(f"{source}: need soc_min <= rule_soc_low < rule_soc_high <= soc_max")
