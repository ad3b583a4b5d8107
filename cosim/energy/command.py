"""``cosim energy RUN_DIR [--baseline CCC_RUN_DIR] [--out DIR]``: the offline energy stage from the CLI.

Light module: heavy imports happen inside the handler.
"""

from __future__ import annotations

import sys
from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser("energy", help="offline energy stage on a run folder: RL, MPC-EMS, DP and rule "
                                             "lower levels; Tables III/IV with --baseline")
    p.add_argument("run_dir", help="a run folder (the mpc run for Tables III/IV)")
    p.add_argument("--baseline", metavar="CCC_RUN_DIR", help="the ccc run of the same scenario and seed: also "
                                                            "write Tables III and IV")
    p.add_argument("--out", metavar="DIR", help="where Tables III/IV go (default RUN_DIR/energy/tables)")
    p.set_defaults(func=_cmd_energy)


def _cmd_energy(args) -> int:
    from cosim.settings.config import ScenarioError

    try:
        return _run(args)
    except (ScenarioError, FileNotFoundError, ValueError, KeyError) as exc:
        print(f"cosim energy: error: {exc}", file=sys.stderr)
        return 2


def _run(args) -> int:
    from rich.markup import escape
    from rich.table import Table

    from cosim.commands.console import console
    from cosim.energy.stage import STRATEGIES, run_energy
    from cosim.energy.names import LABELS
    from cosim.energy.tables import write_tables

    con = console()
    run_dir = Path(args.run_dir)
    table = run_energy(run_dir)
    per = table.pivot(index="vehicle_id", columns="strategy", values="fuel_corrected_g")
    tab = Table(title=escape(f"{run_dir}: SOC-corrected fuel [g] per vehicle (DP = optimum)"))
    tab.add_column("vehicle")
    for s in STRATEGIES:
        tab.add_column(LABELS.get(s, s), justify="right")
    for vid, row in per.iterrows():
        tab.add_row(str(vid), *[f"{row[s]:.1f}" for s in STRATEGIES])
    con.print(tab)
    mean = table.groupby("strategy").agg(m_fuel=("fuel_g", "mean"), m_soc=("soc_final", "mean"),
                                         m_corr=("fuel_corrected_g", "mean"), m_gap=("gap_to_dp_pct", "mean"),
                                         m_gap_max=("gap_to_dp_pct", "max"), m_comp=("compute_s", "mean"),
                                         m_bad=("infeasible_steps", "sum"), m_ok=("dp_bound_ok", "all"),
                                         m_starts=("engine_starts_per_km", "mean"))
    summ = Table(title="means over vehicles")
    for head in ("strategy", "raw fuel [g]", "final SOC", "corrected [g]", "gap to DP [%]", "max gap [%]",
                 "starts/km", "compute [s]", "infeasible steps", "DP <= it"):
        summ.add_column(escape(head), justify="left" if head == "strategy" else "right")
    for s in STRATEGIES:
        r = mean.loc[s]
        summ.add_row(LABELS.get(s, s), f"{r.m_fuel:.1f}", f"{r.m_soc:.3f}", f"{r.m_corr:.1f}", f"{r.m_gap:.2f}",
                     f"{r.m_gap_max:.2f}", f"{r.m_starts:.2f}", f"{r.m_comp:.3f}", f"{int(r.m_bad)}",
                     "yes" if r.m_ok else "[red]NO[/]")
    con.print(summ)
    con.print(f"[dim]wrote {run_dir / 'energy'}[/]")
    if not bool(table["dp_bound_ok"].all()):
        con.print("[red]a strategy beat the DP optimum: that is a bug (see dp_bound_ok in energy.csv)[/]")
    if args.baseline:
        out = Path(args.out) if args.out else run_dir / "energy" / "tables"
        paths = write_tables(run_dir, Path(args.baseline), out)
        for p in ("table3_md", "ablation_md", "table4_md"):
            con.print(escape(paths[p].read_text()))
        con.print(f"[dim]wrote {', '.join(str(p) for p in paths.values())}[/]")
    return 0
