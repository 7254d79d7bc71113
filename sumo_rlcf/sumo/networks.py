"""The road networks of the scenarios: plain-XML sources and the netconvert-built ``.net.xml``.

``python -m sumo_rlcf.sumo.networks`` writes ``networks/<name>/<name>.{nod,edg[,con]}.xml``
and builds ``networks/<name>/<name>.net.xml`` from them with SUMO's netconvert
(from the ``eclipse-sumo`` pip package); ``--net-only`` keeps hand-edited
sources and only rebuilds the networks. Edge lengths are set explicitly and
junction-internal lanes are off, so lane positions add up exactly (a 230 m
ring is 230 m of lane).

==============  ====================================================================
straight        one lane, 40 km, 30 m/s limit (scenarios 1-3: scripted leader + platoon)
straight2       two lanes, 3 km, 30 m/s (tests: cut-ins, leader changes)
ring            one lane, 230 m circumference in 4 arcs (scenario 4, Sugiyama)
ring_1000       one lane, 24 km circumference (the 1000-vehicle benchmark)
bottleneck      2 lanes x 2 km, then 1 lane x 1.5 km: the left lane ends (scenario 5)
==============  ====================================================================
"""

from __future__ import annotations

import argparse
import math
import subprocess
from pathlib import Path

from sumo_rlcf.sumo.adapter import SumoError, sumo_binary

ROOT = Path(__file__).resolve().parents[2] / "networks"
NETCONVERT_OPTIONS = [
    "--no-internal-links",
    "true",
    "--no-turnarounds",
    "true",
    "--offset.disable-normalization",
    "true",
]
LIMIT_MPS = 30.0


def _ring_edges(prefix: str, circumference_m: float, n_arcs: int = 4) -> tuple[list[str], list[str]]:
    r = circumference_m / (2 * math.pi)
    nodes, edges = [], []
    for i in range(n_arcs):
        phi = 2 * math.pi * i / n_arcs
        nodes.append(
            f'<node id="{prefix}{i}" x="{r * math.cos(phi):.3f}" y="{r * math.sin(phi):.3f}" type="priority"/>'
        )
    for i in range(n_arcs):
        j = (i + 1) % n_arcs
        pts = [2 * math.pi * (i + f / 8) / n_arcs for f in range(9)]
        shape = " ".join(f"{r * math.cos(p):.3f},{r * math.sin(p):.3f}" for p in pts)
        edges.append(
            f'<edge id="{prefix}{i}" from="{prefix}{i}" to="{prefix}{j}" numLanes="1" speed="{LIMIT_MPS}" '
            f'length="{circumference_m / n_arcs:.6g}" shape="{shape}"/>'
        )
    return nodes, edges


def sources() -> dict[str, dict[str, str]]:
    """Plain-XML sources per network: ``{name: {suffix: text}}``."""

    def doc(root: str, items: list[str]) -> str:
        return f"<{root}>\n" + "".join(f"    {x}\n" for x in items) + f"</{root}>\n"

    out: dict[str, dict[str, str]] = {}
    out["straight"] = {
        "nod": doc("nodes", ['<node id="A" x="0" y="0"/>', '<node id="B" x="40000" y="0"/>']),
        "edg": doc("edges", [f'<edge id="road" from="A" to="B" numLanes="1" speed="{LIMIT_MPS}" length="40000"/>']),
    }
    out["straight2"] = {
        "nod": doc("nodes", ['<node id="A" x="0" y="0"/>', '<node id="B" x="3000" y="0"/>']),
        "edg": doc("edges", [f'<edge id="road" from="A" to="B" numLanes="2" speed="{LIMIT_MPS}" length="3000"/>']),
    }
    nodes, edges = _ring_edges("ring", 230.0)
    out["ring"] = {"nod": doc("nodes", nodes), "edg": doc("edges", edges)}
    nodes, edges = _ring_edges("ring", 24000.0)
    out["ring_1000"] = {"nod": doc("nodes", nodes), "edg": doc("edges", edges)}
    out["bottleneck"] = {
        "nod": doc(
            "nodes",
            [
                '<node id="in" x="0" y="0"/>',
                '<node id="drop" x="2000" y="0" type="priority"/>',
                '<node id="out" x="3500" y="0"/>',
            ],
        ),
        "edg": doc(
            "edges",
            [
                f'<edge id="up" from="in" to="drop" numLanes="2" speed="{LIMIT_MPS}" length="2000"/>',
                f'<edge id="down" from="drop" to="out" numLanes="1" speed="{LIMIT_MPS}" length="1500"/>',
            ],
        ),
        # only the right lane continues: the left lane ends at the drop, its vehicles must merge before
        "con": doc("connections", ['<connection from="up" to="down" fromLane="0" toLane="0"/>']),
    }
    return out


def build(root: Path = ROOT, write_sources: bool = True, names: list[str] | None = None) -> list[Path]:
    """(Re)write the sources and run netconvert; returns the built ``.net.xml`` paths."""
    netconvert = sumo_binary("netconvert")
    built = []
    for name, files in sources().items():
        if names and name not in names:
            continue
        folder = root / name
        folder.mkdir(parents=True, exist_ok=True)
        if write_sources:
            for suffix, text in files.items():
                (folder / f"{name}.{suffix}.xml").write_text(text)
        net = folder / f"{name}.net.xml"
        cmd = [netconvert, "--node-files", f"{name}.nod.xml", "--edge-files", f"{name}.edg.xml"]
        if (folder / f"{name}.con.xml").is_file():
            cmd += ["--connection-files", f"{name}.con.xml"]
        cmd += [*NETCONVERT_OPTIONS, "--output-file", net.name]
        res = subprocess.run(cmd, cwd=folder, capture_output=True, text=True, check=False)
        if res.returncode != 0:
            raise SumoError(f"netconvert failed for {name}: {res.stderr.strip() or res.stdout.strip()}")
        built.append(net)
    return built


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m sumo_rlcf.sumo.networks", description=__doc__.split("\n")[0])
    ap.add_argument("names", nargs="*", help="networks to build (default: all)")
    ap.add_argument("--net-only", action="store_true", help="keep the plain-XML sources, only run netconvert")
    ap.add_argument("--root", type=Path, default=ROOT, help="networks folder (default: the repository's networks/)")
    args = ap.parse_args(argv)
    for net in build(args.root, not args.net_only, args.names or None):
        print(net)


if __name__ == "__main__":
    main()
