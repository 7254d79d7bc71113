"""Writers of the SUMO scenario files in ``scenarios/`` (one folder per scenario).

``python -m sumo_rlcf.scenarios`` rewrites the shipped scenarios 1, 2, 4, 5 and 6
(route files, configs, the section 5.1 leader profile) and the city scenarios
8-11 (``sumo_rlcf.sumo.city``: networks built by netconvert, drawn trips,
bus stops, loops); the files are plain SUMO XML, committed, and may be edited
by hand afterwards. ``python -m sumo_rlcf.scenarios city [NAME ...]`` rewrites
only the city scenarios (all, or the folders named).
``python -m sumo_rlcf.scenarios real-leader [--data DIR] [--source FILE]``
converts a measured leader-follower recording from ``../shared/data`` into
scenario 3's canonical CSV and departure states (never committed: the
repository ships no measured data).

The controlled vTypes carry ``rlcf.policy`` and, for SUMO's own use
(insertion checks, lane changes, ``--compare-idm``'s defaults), an IDM with
the model's Table 3 parameters; their maxSpeed is a physical cap above
v_des, since the model brings its own desired speed.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sumo_rlcf.sumo.city import CITY
from sumo_rlcf.sumo.generate import DATA, DEFAULT_SOURCE, SCENARIOS, SHIPPED, real_leader, write


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m sumo_rlcf.scenarios", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd")
    sub.add_parser("build", help="rewrite the shipped scenarios 1, 2, 4, 5, 6 and 8-11 (default)")
    city = sub.add_parser("city", help="rewrite the city scenarios 8-11 (networks, demand, stops, loops)")
    city.add_argument("names", nargs="*", help="scenario folders, e.g. 8_signal_grid (default: all)")
    rl = sub.add_parser("real-leader", help="convert a measured recording into scenario 3's input")
    rl.add_argument("--data", type=Path, default=DATA, help=f"measured data folder (default {DATA})")
    rl.add_argument(
        "--source",
        default=DEFAULT_SOURCE,
        help=f"file inside --data (default {DEFAULT_SOURCE}); "
        "OpenACC (Time,Speed1,Speed2,IVS1) or an NGSIM chain (ngsim_i80/*.csv)",
    )
    args = ap.parse_args(argv)
    if args.cmd == "real-leader":
        src = args.data / args.source
        if not src.is_file():
            raise SystemExit(
                f"error: {src} does not exist: measured data is not shipped; see scenarios/3_real_leader/README.md"
            )
        try:
            files, duration = real_leader(src)
        except ValueError as exc:
            raise SystemExit(f"error: {exc}") from None
        for p in write(files, SCENARIOS / "3_real_leader"):
            print(p)
        end = "" if args.source == DEFAULT_SOURCE else f" --end {duration:.1f}"
        print(
            f"recording of {duration:.1f} s; run: python -m sumo_rlcf.run scenarios/3_real_leader/real_leader.sumocfg{end}"
        )
        return

    if args.cmd == "city":
        unknown = sorted(set(args.names) - set(CITY))
        if unknown:
            raise SystemExit(f"error: unknown city scenario(s) {unknown}; known: {', '.join(CITY)}")
        makers = {name: make for name, make in CITY.items() if not args.names or name in args.names}
    else:
        makers = {**SHIPPED, **CITY}
    for name, make in makers.items():
        for p in write(make(), SCENARIOS / name):
            print(p)


if __name__ == "__main__":
    main()
