"""The leader's gap as the plugin reads it where SUMO's ``getLeader`` does not say it: a leader closer than the
ego's minGap whose front is already in the junction while its back is still on the ego's lane (SUMO reports 0
there; read as a gap of minGap, it had RL cars creep into their leaders in SUMO's grid6 example)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from sumo_rlcf.sumo.adapter import Simulation, sumo_binary


def _args(folder: Path) -> list[str]:
    """A 100 m edge and a turn onto a second one; two 5 m cars with minGap 2.5 m, placed by the test."""
    (folder / "n.nod.xml").write_text('<nodes><node id="A" x="0" y="0"/><node id="B" x="100" y="0"/>'
                                      '<node id="C" x="100" y="100"/></nodes>')
    (folder / "n.edg.xml").write_text('<edges><edge id="AB" from="A" to="B" numLanes="1" speed="13.89"/>'
                                      '<edge id="BC" from="B" to="C" numLanes="1" speed="13.89"/></edges>')
    subprocess.run([sumo_binary("netconvert"), "--node-files", "n.nod.xml", "--edge-files", "n.edg.xml",
                    "--output-file", "n.net.xml"], cwd=folder, check=True, capture_output=True)
    (folder / "r.rou.xml").write_text(
        '<routes><vType id="t" length="5" minGap="2.5"/><route id="r" edges="AB BC"/>'
        '<vehicle id="L" type="t" route="r" depart="0" departPos="80" departSpeed="0"/>'
        '<vehicle id="F" type="t" route="r" depart="0" departPos="70" departSpeed="0" insertionChecks="none"/>'
        '</routes>')
    return ["-n", str(folder / "n.net.xml"), "-r", str(folder / "r.rou.xml"), "--step-length", "0.1",
            "--no-step-log", "true", "--collision.action", "none"]


@pytest.mark.parametrize("room_m", [-1.0, 0.8, 1.6, 2.3])
def test_a_leader_within_min_gap_entering_the_junction_is_measured_along_the_route(tmp_path, room_m):
    with Simulation(_args(tmp_path)) as sim:
        t = sim._t
        sim.step()
        internal = next(lane for lane in t.lane.getIDList() if lane.startswith(":"))
        t.vehicle.moveTo("L", internal, 2.0)  # front 2 m into the junction, back 3 m on AB
        t.vehicle.moveTo("F", "AB_0", t.lane.getLength("AB_0") - 3.0 - room_m)
        for v in ("L", "F"):
            t.vehicle.setSpeed(v, 0.0)
        sim.step()
        assert t.vehicle.getLaneID("L") == internal and t.vehicle.getLaneID("F") == "AB_0"
        raw = t.vehicle.getLeader("F", 200.0)
        ids, gaps = sim.leaders(["F"], np.array([2.5]), 200.0)
    assert raw == ("L", 0.0)  # SUMO's own reading: 0, whatever the true gap below minGap
    assert ids == ["L"] and gaps[0] == pytest.approx(room_m, abs=1e-6)
