"""Figs. 9-12 from a run's offline energy stage (RUN_DIR/energy/steps.parquet): RL speed tracking, SOC
per strategy, the engine/battery power split, and engine operating points over the fuel map.

The energy log has one row per vehicle, step and strategy (``rl``, ``mpc_ems``, ``dp``, ``rule``):
time_s, vehicle_id, strategy, soc, p_dem_w, p_en_w, p_b_w, throttle, engine_speed_radps,
engine_torque_nm, fuel_rate_gps, engine_on. Vehicles are named by their ids in the data (``v0``, ...);
strategies by :mod:`cosim.energy.names`. The fuel map is drawn from the energy package's own component
tables (:func:`cosim.energy.components.load_components`), so the figure shows the model that was run.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from cosim.energy.names import label as strategy_label
from cosim.figures import style
from cosim.figures.figure import Figure
from cosim.figures.trajectories import pick_vehicles

PAPER_ENERGY_VEHICLES = (2, 7)            # 1-based, Figs. 9-12 and Table III
STRATEGY_ORDER = ("rl", "rl_paper", "mpc_ems", "dp", "rule")
SPLIT_STRATEGIES = ("rl", "mpc_ems")      # the paper's "two methods"
MEAN_WINDOW_S = 10.0                      # Fig. 11: bold lines are centred means over this window [s]


def has_energy(run_dir: Path) -> bool:
    return (Path(run_dir) / "energy" / "steps.parquet").is_file()


def read_energy(run_dir: Path) -> pd.DataFrame:
    return pd.read_parquet(Path(run_dir) / "energy" / "steps.parquet")


def _vehicles(steps: pd.DataFrame, n: int) -> list[str]:
    order = steps.drop_duplicates("vehicle_id")
    ids = sorted(order.vehicle_id, key=lambda v: int(str(v).lstrip("v")) if str(v).lstrip("v").isdigit() else 0)
    return [ids[i] for i in pick_vehicles(len(ids), PAPER_ENERGY_VEHICLES) if i < len(ids)][:n]


def _strategies(en: pd.DataFrame) -> list[str]:
    have = list(dict.fromkeys(en.strategy))
    return [s for s in STRATEGY_ORDER if s in have] + [s for s in have if s not in STRATEGY_ORDER]


def speed_tracking(run_dir: Path, vids: list[str], out_dir: Path, stem: str = "fig09_speed_tracking") -> list[Path]:
    """Fig. 9: the higher level's speed reference (the planner's command for the next step) and the
    speed the vehicle drove, for the selected vehicles."""
    steps = pd.read_parquet(Path(run_dir) / "steps.parquet",
                            columns=["time_s", "vehicle_id", "speed_mps", "command_mps", "target_speed_mps",
                                     "in_segment"])
    table = pd.read_csv(Path(run_dir) / "energy" / "energy.csv")
    rl = table[table.strategy == "rl"].set_index("vehicle_id")
    fig, axes = style.figure(2.6, len(vids), 1, sharex=True, squeeze=False)
    for ax, vid in zip(axes[:, 0], vids):
        g = steps[(steps.vehicle_id == vid) & steps.in_segment]
        t = g.time_s.to_numpy()
        # the command issued at t is the speed due at t + dt: draw it there
        dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.5
        ax.plot(t, g.target_speed_mps.to_numpy(), color="0.3", lw=0.6, ls=":", label="V2I target (eq. 3)")
        ax.plot(t + dt, g.command_mps.to_numpy(), color="k", lw=1.4, alpha=0.35, label="reference (MPC command)")
        ax.plot(t, g.speed_mps.to_numpy(), color=style.STRATEGY_COLORS["rl"], lw=0.7, label="driven speed")
        err = np.abs(g.speed_mps.to_numpy()[1:] - g.command_mps.to_numpy()[:-1])
        err = err[np.isfinite(err)]
        rms = float(np.sqrt(np.mean(err ** 2))) if err.size else float("nan")
        infeas = (f"; RL infeasible steps {int(rl.loc[vid, 'infeasible_steps'])}/{int(rl.loc[vid, 'steps'])}"
                  if vid in rl.index and "infeasible_steps" in rl.columns else "")
        ax.text(0.99, 0.97, f"RMS(driven - reference) {rms:.3f} m/s{infeas}", transform=ax.transAxes, ha="right",
                va="top", fontsize=6)
        ax.set_ylabel(f"vehicle {vid}\nv [m/s]")
        ax.set_ylim(-0.5, 23.5)
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].legend(loc="lower left", bbox_to_anchor=(0, 1.0), ncol=2, columnspacing=0.8)
    return style.save(fig, out_dir, stem)


def _caption(fig, text: str) -> None:
    """A caption line under the axes naming the run and the vehicles shown."""
    if text:
        fig.text(0.01, -0.01, text, ha="left", va="top", fontsize=6, color="0.25")


def soc_trajectories(en: pd.DataFrame, vids: list[str], out_dir: Path, stem: str = "fig10_soc",
                     caption: str = "") -> list[Path]:
    """Fig. 10: SOC of the selected vehicles under every strategy (``caption``: run and vehicles)."""
    fig, axes = style.figure(2.6, len(vids), 1, sharex=True, squeeze=False)
    for ax, vid in zip(axes[:, 0], vids):
        for s in _strategies(en):
            g = en[(en.vehicle_id == vid) & (en.strategy == s)]
            ax.plot(g.time_s.to_numpy(), g.soc.to_numpy(), color=style.color(s), lw=0.8, label=strategy_label(s))
        ax.set_ylabel(f"vehicle {vid}\nSOC [-]")
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].legend(loc="lower left", bbox_to_anchor=(0, 1.0), ncol=3, columnspacing=0.8)
    _caption(fig, caption)
    return style.save(fig, out_dir, stem)


def power_split(en: pd.DataFrame, vids: list[str], out_dir: Path, stem: str = "fig11_power_split",
                per_km_of: dict | None = None) -> list[Path]:
    """Fig. 11: wheel demand, engine power and battery power [kW] per selected vehicle and strategy, with
    each panel's engine starts (and starts per km from energy.csv, ``per_km_of``)."""
    strat = [s for s in SPLIT_STRATEGIES if s in set(en.strategy)] or _strategies(en)[:2]
    rows = [(v, s) for v in vids for s in strat]
    fig, axes = style.figure(0.95 * len(rows) + 0.45, len(rows), 1, sharex=True, squeeze=False)
    for ax, (vid, s) in zip(axes[:, 0], rows):
        g = en[(en.vehicle_id == vid) & (en.strategy == s)]
        t = g.time_s.to_numpy()
        n = max(1, int(round(MEAN_WINDOW_S / max(float(np.median(np.diff(t))) if len(t) > 1 else 0.5, 1e-3))))
        ax.plot(t, g.p_dem_w.to_numpy() / 1e3, color="0.55", lw=0.6, label="demand $P_{dem}$")
        for col, c, lab in (("p_en_w", "#E69F00", "engine $P_{en}$"), ("p_b_w", "#0072B2", "battery $P_b$")):
            y = g[col].to_numpy() / 1e3
            ax.plot(t, y, color=c, lw=0.35, alpha=0.35)
            ax.plot(t, pd.Series(y).rolling(n, center=True, min_periods=1).mean().to_numpy(), color=c, lw=1.0,
                    label=lab)
        ax.axhline(0, color="k", lw=0.4)
        on = g["engine_on"].to_numpy(bool) if "engine_on" in g.columns else g.throttle.to_numpy() > 0
        starts = int((on[1:] & ~on[:-1]).sum() + on[0]) if on.size else 0
        per_km = (per_km_of or {}).get((vid, s))
        ax.text(0.99, 0.96, f"engine starts {starts}" + (f" ({per_km:.2f}/km)" if per_km is not None else ""),
                transform=ax.transAxes, ha="right", va="top", fontsize=6)
        ax.set_ylabel(f"{vid}\n{strategy_label(s)}\n[kW]", fontsize=7)
    axes[-1, 0].set_xlabel(f"time [s]   (faint: per step; bold: {MEAN_WINDOW_S:g} s mean)")
    axes[0, 0].legend(loc="lower left", bbox_to_anchor=(0, 1.0), ncol=3)
    return style.save(fig, out_dir, stem)


def fuel_map(comp, n_w: int = 120, n_t: int = 100):
    """Brake-specific fuel consumption [g/kWh] of the engine model on a (speed, torque) grid, NaN above
    the full-load curve: (w_radps, t_nm, bsfc)."""
    w = np.linspace(max(comp.eng_idle_radps, comp.eng_speed_radps[0]), comp.eng_max_radps, n_w)
    t = np.linspace(2.0, float(comp.eng_max_torque_nm.max()) * 1.02, n_t)
    W, T = np.meshgrid(w, t)
    bsfc = comp.engine_fuel_gps(T, W) * 3600.0 / (T * W / 1e3)
    bsfc[T > comp.engine_max_torque_nm(W)] = np.nan
    return W, T, bsfc


def operating_points(en: pd.DataFrame, vids: list[str], comp, out_dir: Path,
                     stem: str = "fig12_engine_points", caption: str = "") -> list[Path]:
    """Fig. 12: engine operating points (engine on) of the selected vehicles over the BSFC map, one
    panel per strategy."""
    strat = _strategies(en)
    ncols = 2 if len(strat) > 1 else 1
    nrows = int(np.ceil(len(strat) / ncols))
    fig, axes = style.figure(1.55 * nrows + 0.5, nrows, ncols, sharex=True, sharey=True, squeeze=False)
    W, T, bsfc = fuel_map(comp)
    levels = np.array([210, 220, 230, 240, 250, 270, 300, 350, 450, 600])
    wl = np.linspace(W.min(), W.max(), 200)
    marks = {vids[0]: "o"} | ({vids[1]: "^"} if len(vids) > 1 else {})
    for k, s in enumerate(strat):
        ax = axes.flat[k]
        cs = ax.contour(W, T, bsfc, levels=levels, colors="0.55", linewidths=0.4)
        ax.clabel(cs, levels[::2], fontsize=5, fmt="%d", inline_spacing=1)
        ax.plot(wl, comp.engine_max_torque_nm(wl), color="k", lw=0.8)
        for vid in vids:
            g = en[(en.vehicle_id == vid) & (en.strategy == s) & (en.throttle > 0)]
            ax.scatter(g.engine_speed_radps, g.engine_torque_nm, s=3, marker=marks.get(vid, "o"), lw=0,
                       color=style.color(s), alpha=0.45, label=f"vehicle {vid}")
        ax.set_title(strategy_label(s), fontsize=7.5, pad=2)
        ax.grid(False)
        if k % ncols == 0:
            ax.set_ylabel("torque [Nm]")
        if k >= len(strat) - ncols:
            ax.set_xlabel("engine speed [rad/s]")
            ax.tick_params(labelbottom=True)
    for ax in axes.flat[len(strat):]:
        ax.set_visible(False)
    handles = [style.plt.Line2D([], [], ls="", marker=marks[v], color="0.3", ms=3, label=f"vehicle {v}")
               for v in vids]
    handles.append(style.plt.Line2D([], [], color="0.55", lw=0.6, label="BSFC [g/kWh]"))
    handles.append(style.plt.Line2D([], [], color="k", lw=0.8, label="full load"))
    axes[0, 0].legend(handles=handles, loc="lower left", bbox_to_anchor=(0, 1.12), ncol=4, columnspacing=0.8,
                      handletextpad=0.3, fontsize=6.5)
    _caption(fig, caption)
    return style.save(fig, out_dir, stem)


def _starts_per_km(run_dir: Path) -> dict:
    """(vehicle, strategy) -> engine starts per km from energy.csv (empty for an energy.csv without it)."""
    path = Path(run_dir) / "energy" / "energy.csv"
    if not path.is_file():
        return {}
    t = pd.read_csv(path)
    if "engine_starts_per_km" not in t.columns:
        return {}
    return {(str(r.vehicle_id), str(r.strategy)): float(r.engine_starts_per_km) for r in t.itertuples()}


def make_energy_figures(sc, run_dir: Path, out_dir: Path, notes: list[str]) -> list[Figure]:
    en = read_energy(run_dir)
    need = {"time_s", "vehicle_id", "strategy", "soc", "p_dem_w", "p_en_w", "p_b_w", "throttle",
            "engine_speed_radps", "engine_torque_nm"}
    missing = sorted(need - set(en.columns))
    if missing:
        notes.append(f"Figs. 9-12: {run_dir}/energy/steps.parquet lacks columns {', '.join(missing)}")
        return []
    vids = _vehicles(en, 2)
    nums = " and ".join(str(v) for v in vids)
    strat = ", ".join(strategy_label(s) for s in _strategies(en))
    shown = f"run {Path(run_dir).name}, vehicles {nums}"
    figs = [Figure("fig09_speed_tracking", "Fig. 9", f"Speed tracking of vehicles {nums} ({Path(run_dir).name}): "
                   f"the higher level's command for each step against the speed driven in SUMO. The energy "
                   f"stage (RL included) then supplies this trace's power demand exactly, so tracking is set by "
                   f"the speed loop.", speed_tracking(run_dir, vids, out_dir)),
            Figure("fig10_soc", "Fig. 10", f"SOC of vehicles {nums} ({Path(run_dir).name}) under each strategy "
                   f"({strat}).", soc_trajectories(en, vids, out_dir, caption=shown)),
            Figure("fig11_power_split", "Fig. 11", f"Power split of vehicles {nums} ({Path(run_dir).name}): wheel "
                   f"demand, engine and battery power per strategy, with each panel's engine starts.",
                   power_split(en, vids, out_dir, per_km_of=_starts_per_km(run_dir)))]
    try:
        from cosim.energy.components import load_components

        comp = load_components(getattr(sc.energy, "powertrain_file", "") or None,
                               getattr(sc.energy, "motor_efficiency", "map"))
    except (ImportError, ValueError) as exc:
        notes.append(f"Fig. 12: cannot load the engine map from cosim.energy.components ({exc})")
        return figs
    figs.append(Figure("fig12_engine_points", "Fig. 12", f"Engine operating points (engine on) of vehicles "
                       f"{nums} ({Path(run_dir).name}) over the engine's BSFC map, one panel per strategy.",
                       operating_points(en, vids, comp, out_dir, caption=shown)))
    return figs
