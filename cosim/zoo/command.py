"""``cosim zoo``: the IntersectionZoo benchmark's commands (``import`` here; ``bench`` and ``score`` below).

``cosim zoo import [DATASET_DIR] --out DIR`` writes ``DIR/<id>/a<k>/`` (one approach, as the
benchmark's evaluation runs it) and ``DIR/<id>/all/`` (every approach at once) per intersection, each a
cosim scenario (:mod:`cosim.zoo.importer`). Every input is read and checked before anything is written,
so bad input (one line, exit 2) leaves nothing behind. ``DIR`` must be absent, empty, or hold only what
an earlier import wrote.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from cosim.settings.config import ScenarioError
from cosim.outdir import check_output_folder, is_tmp

DEFAULT_PENETRATION = 1 / 3       # the benchmark's published share of connected vehicles
DEFAULT_CITY = "salt-lake-city"


def _city_arg(value: str | None) -> Path:
    from cosim.zoo.dataset import find_data_root, missing_data_reason

    if value:
        return Path(value)
    root = find_data_root()
    if root is None:
        raise ScenarioError(f"DATASET_DIR not given and {missing_data_reason()}")
    return root / "dataset" / DEFAULT_CITY


def _ids_arg(value: str | None, known: list[str], city: Path) -> list[str]:
    if not value:
        return known
    ids = [v.strip() for v in value.split(",") if v.strip()]
    missing = [i for i in ids if i not in known]
    if missing or not ids:
        shown = ", ".join(known[:8]) + (", ..." if len(known) > 8 else "")
        raise ScenarioError(f"--intersections {value}: {', '.join(missing) or 'empty'} not in {city} "
                            f"(ids there: {shown})")
    return ids


def _approach_arg(value: str | None) -> list[int | None] | None:
    """None = every approach and all; else the one choice."""
    if value is None:
        return None
    if value == "all":
        return [None]
    if not value.isdigit():
        raise ScenarioError(f"--approach {value}: allowed an approach index 0..n-1 or all")
    return [int(value)]


def check_import_root(out: Path) -> None:
    """Raise unless ``out`` is absent, empty or holds only intersection folders of scenario folders that
    ``cosim zoo import`` wrote."""
    from cosim.zoo.importer import is_import_dir

    def ours(p: Path) -> bool:
        return is_tmp(p) or (p.is_dir() and all(is_tmp(q) or is_import_dir(q) for q in p.iterdir()))

    check_output_folder(out, ours, "intersections written by cosim zoo import")


def _cmd_import(args) -> int:
    from rich.table import Table

    from cosim.commands.console import console, escape
    from cosim.zoo import dataset as ds
    from cosim.zoo.importer import approach_label, check_draw, plan, write_scenario
    from cosim.zoo.resources import read_resources

    city = ds.check_city(_city_arg(args.dataset_dir))
    ids = _ids_arg(args.intersections, ds.intersections(city), city)
    choice = _approach_arg(args.approach)
    check_draw(args.seed, args.penetration)
    out = Path(args.out)
    check_import_root(out)
    res = read_resources(ds.resources_dir_of(city, Path(args.resources) if args.resources else None))
    jobs = []
    for i in ids:                                   # read and check everything before writing anything
        net = ds.read_net(ds.intersection_dir(city, i))
        which = choice or [*range(len(net.approaches)), None]
        for k in which:
            if k is not None and not 0 <= k < len(net.approaches):
                raise ScenarioError(f"{net.folder}: --approach {k}: allowed 0..{len(net.approaches) - 1} or all "
                                    f"(approaches {', '.join(net.approaches)})")
        jobs.append((i, net, which))
    tab = Table(title=escape(f"cosim zoo import · {city.name} · seed {args.seed} · penetration "
                             f"{args.penetration:.4g} → {out}"))
    for head in ("intersection", "approach", "vehicles < 1000 s", "connected", "after 1000 s"):
        tab.add_column(head, justify="right")
    files = vehicles = 0
    for i, net, which in jobs:
        for k in which:
            _, demand, meta = plan(city, i, k, seed=args.seed, penetration=args.penetration, net=net,
                                   resources=res, aligned=args.aligned_inflows)
            write_scenario(net, demand, meta, out / i / approach_label(k))
            name = "all" if k is None else f"a{k} ({net.approaches[k]})"
            tab.add_row(i, name, str(meta["vehicles_before_end"]), str(meta["connected_before_end"]),
                        str(meta["vehicles"] - meta["vehicles_before_end"]))
            files += 1
            vehicles += meta["vehicles_before_end"] if k is not None else 0
    con = console()
    if files <= 60:
        con.print(tab)
    con.print(f"{len(jobs)} intersections, {files} scenarios ({vehicles} vehicles before 1000 s in the "
              f"per-approach files) in {escape(str(out))}; run one with `cosim run {escape(str(out))}/<id>/a0/"
              f"scenario.toml -c sumo|glosa|mpc`", highlight=False)
    return 0


def register(subparsers) -> None:
    z = subparsers.add_parser("zoo", help="IntersectionZoo's intersections as cosim scenarios (import; "
                                          "bench and score)")
    zsub = z.add_subparsers(dest="zoo_command", required=True)
    imp = zsub.add_parser("import", help="write one cosim scenario per intersection and approach with "
                                         "IntersectionZoo's demand rule")
    imp.add_argument("dataset_dir", nargs="?", metavar="DATASET_DIR",
                     help="an IntersectionZoo city folder (.../dataset/salt-lake-city); default: "
                          f"$COSIM_ZOO_DIR or ../shared/intersectionzoo, dataset/{DEFAULT_CITY}")
    imp.add_argument("--out", "-o", required=True, help="folder to write DIR/<id>/a<k>/ and DIR/<id>/all/ into")
    imp.add_argument("--seed", type=int, default=1, help="the generator's seed (numpy and random; default 1)")
    imp.add_argument("--penetration", type=float, default=DEFAULT_PENETRATION,
                     help="share of connected (vType rl) vehicles drawn per vehicle, 0..1 (default 1/3)")
    imp.add_argument("--intersections", metavar="ID,...", help="only these intersection ids (default all)")
    imp.add_argument("--approach", metavar="K|all", help="only approach index K, or only the all-approaches "
                                                         "variant (default: every approach and all)")
    imp.add_argument("--resources", metavar="DIR", help="IntersectionZoo's resources/ folder (default: two "
                                                        "levels above DATASET_DIR)")
    imp.add_argument("--aligned-inflows", action="store_true",
                     help="give each approach its own leg's inflows.txt line (IntersectionZoo pairs the lines "
                          "with the approaches in order, which shifts them where a leg is exit-only)")
    imp.set_defaults(func=_cmd_import)
    # ---- Z2: `zoo bench` and `zoo score` sub-commands (cosim/zoo/bench_cmd.py) ----
    from cosim.zoo.bench_cmd import register_bench

    register_bench(zsub)
