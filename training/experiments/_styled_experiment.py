"""What the styled-model experiment scripts share: their ``--model`` and ``--data`` options and what these load."""

from __future__ import annotations

import argparse

from sumo_rlcf import load_model
from sumo_rlcf.core.data import default_data_dir, ngsim_leaders


def styled_model_and_ngsim(ap: argparse.ArgumentParser, argv=None):
    """Parse ``argv`` with ``ap``'s options and ``--model`` / ``--data``: ``(args, model, ngsim)``, the styled model
    without its time-gap map (the scripts feed its policy themselves) and the NGSIM lead cars; ``SystemExit`` naming
    the directory when it holds none."""
    ap.add_argument("--model", default="styled", help="styled model (shipped name or path)")
    ap.add_argument("--data", help="measured data directory (default ../shared/data)")
    args = ap.parse_args(argv)
    model = load_model(args.model).without_time_gap_map()
    ngsim = ngsim_leaders(args.data)
    if not ngsim:
        raise SystemExit(f"no NGSIM chains under {args.data or default_data_dir()}")
    return args, model, ngsim
