"""``python -m sumo_rlcf.pack --free FREE --follow FOLLOW --name NAME --out MODEL.safetensors``.

Pairs a free-driving and a car-following policy into one model file, runs the
quality gate on the arbitrated model and records its verdict in the metadata.
``--out`` is checked before anything runs: an existing file is replaced only
when it is a model file pack wrote (a sumo_rlcf model with a gate verdict in
its metadata), through a temporary file beside it (``sumo_rlcf.util.outputs``).
"""

from __future__ import annotations

import sys
from pathlib import Path

from sumo_rlcf.training.pack import is_packed_model, pack
from sumo_rlcf.util import cli
from sumo_rlcf.util.outputs import OutputFile

COMMAND = "pack"


@cli.entry
def main(argv: list[str] | None = None) -> int:
    ap = cli.Parser(prog="python -m sumo_rlcf.pack", description=__doc__)
    ap.add_argument("--free", required=True, help="free policy file (or a model file / shipped name to take its free half)")
    ap.add_argument("--follow", required=True, type=Path,
                    help="car-following policy file, or a training run directory: its best checkpoint under this free policy")
    ap.add_argument("--name", required=True, help="model name recorded in the metadata")
    ap.add_argument("--out", required=True, type=Path, help="model file to write")
    ap.add_argument("--no-time-gap-map", action="store_true",
                    help="styled pairs: feed the requested T to the policy unchanged instead of fitting the time-gap map "
                         "(sumo_rlcf.model.time_gap_map: the T input that keeps the requested time gap)")
    ap.add_argument("--follow-v-des", type=cli.number(gt=0, what="a speed in m/s"), nargs=2, metavar=("LO", "HI"),
                    help="styled pairs: feed the car-following policy v_des clipped into [LO, HI] m/s (default: "
                         "sumo_rlcf.eval.time_gap_fit.FOLLOW_V_DES_BAND, 20 25)")
    ap.add_argument("--map-seed", type=cli.integer(ge=0, le=2**32 - 1, what="a seed"), help="styled pairs: seed of the smooth leaders the time-gap map is "
                    "measured behind (default sumo_rlcf.eval.time_gap_fit.MAP_SEED)")
    ap.add_argument("--map-t-above", type=cli.integer(ge=0), metavar="N",
                    help="styled pairs: T-input nodes of the time-gap map above the trained T range, at the spacing of "
                         "its nodes within it (default sumo_rlcf.eval.time_gap_fit.MAP_T_ABOVE, 3: up to 3.02 s; 0: the "
                         "trained range only)")
    ap.add_argument("--map-t-below", type=cli.integer(ge=0), metavar="N",
                    help="styled pairs: T-input nodes below the T range the policy takes requests in, same spacing "
                         "(default: those within the range T was drawn from in training, [style.draw], and that "
                         "range's lower end; none for a policy trained without one)")
    ap.add_argument("--map-leaders", choices=["shifted", "scaled"],
                    help="styled pairs: how the time-gap map's smooth leaders meet each driver (default "
                         "sumo_rlcf.eval.time_gap_fit.MAP_LEADERS, shifted: at their own accelerations, shifted up by 0, "
                         "5 and 10 m/s while at or below 0.9 v_des, the shipped map; scaled: speeds times v_des / 15, "
                         "the first styled model's)")
    ap.add_argument("--own-v-des", action="store_true",
                    help="styled pairs: feed the car-following policy each driver's own v_des")
    args = ap.parse_args(argv)

    try:
        out = OutputFile(args.out, COMMAND, is_packed_model, what="a model file pack wrote")
        if args.own_v_des and args.follow_v_des:
            raise ValueError("--own-v-des and --follow-v-des exclude each other")
        if args.follow_v_des and args.follow_v_des[0] > args.follow_v_des[1]:
            raise ValueError(f"--follow-v-des LO HI: LO {args.follow_v_des[0]:g} is above HI {args.follow_v_des[1]:g}")
        band = None if args.own_v_des else (tuple(args.follow_v_des) if args.follow_v_des else "default")
        if args.no_time_gap_map and (args.map_t_above is not None or args.map_t_below is not None or args.map_seed is not None
                                     or args.map_leaders):
            raise ValueError("--map-t-above, --map-t-below, --map-seed and --map-leaders set the time-gap map, which "
                             "--no-time-gap-map turns off")
        with out.writing() as tmp:
            _, gate = pack(args.free, args.follow, args.name, tmp, not args.no_time_gap_map, band, args.map_seed,
                           args.map_t_above, args.map_t_below, args.map_leaders)
    except ValueError as exc:
        return cli.error(str(exc))
    except KeyboardInterrupt:
        return cli.interrupted(f"packing {args.name} (python -m sumo_rlcf.pack)", cli.kept(args.out))
    print(gate.summary())
    print(f"wrote {args.out}")
    return 0 if gate.passed else 1


if __name__ == "__main__":
    sys.exit(main())
