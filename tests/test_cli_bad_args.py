"""Every command x bad arguments: one ``error:`` line on stderr, exit status 2, nothing written, before any work.

In-process through each command's ``main(argv)`` (fast: every case is refused before anything runs), a few as
real programs; then Ctrl-C: one ``interrupted:`` line, exit status 130, nothing written.
"""

from __future__ import annotations

import importlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from sumo_helpers import REPO, leader_vtype, rl_vtype, save_linear_model, write_scenario
from test_outputs import listing

from sumo_rlcf.core.data import Platoon, write_canonical

DIR_COMMANDS = ["run", "sweep", "validate", "crossval", "calibrate", "check", "styled_check", "stress", "train",
                "benchmark"]
"""Commands whose ``--out`` is a folder (``pack``'s is a file)."""
MODULES = {c: f"sumo_rlcf.{c}" for c in [*DIR_COMMANDS, "pack"]} | {"sweep": "sumo_rlcf.sweep.__main__"}


def _platoon_csv(path: Path, dt: float = 0.1, seconds: float = 30.0) -> Path:
    t = np.arange(0.0, seconds, dt)
    lv = 12.0 + 2.0 * np.sin(2 * np.pi * t / 15.0)
    write_canonical(Platoon(path.stem, t, np.vstack([lv, lv]), np.full((1, t.size), 25.0), {}), path)
    return path


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """A folder W: the inputs every command needs, and the current folder W/d/e holding a file and a user's folder."""
    w = tmp_path_factory.mktemp("world")
    model = save_linear_model(w / "linear.safetensors")
    routes = rl_vtype(model) + leader_vtype("ou:seed=1,duration=20") + '<route id="r" edges="road"/>'
    routes += '<vehicle id="L" type="lead" route="r" depart="0" departPos="100" departSpeed="7"/>'
    routes += '<vehicle id="F" type="rl" route="r" depart="0" departPos="80" departSpeed="7"/>'
    scenario = write_scenario(w / "scenario", routes, end_s=2.0)
    sweep = w / "sweep.toml"
    sweep.write_text(f'name = "s"\n[run]\nscenario = "{scenario}"\nend = 1\n[axes]\nseed = [1, 2]\n')
    cwd = w / "d" / "e"
    (cwd / "foreign").mkdir(parents=True)
    (cwd / "foreign" / "notes.txt").write_text("a user's notes")
    (cwd / "afile.txt").write_text("a user's file")
    (w / "no_data").mkdir()
    return {
        "W": w,
        "cwd": cwd,
        "model": str(model),
        "scenario": str(scenario),
        "sweep": str(sweep),
        "data": str(_platoon_csv(w / "platoon.csv")),
        "data_1s": str(_platoon_csv(w / "platoon_1s.csv", dt=1.0, seconds=120.0)),
        "data_2rows": str(_platoon_csv(w / "two_rows.csv", seconds=0.2)),
        "config": str(REPO / "training" / "benchmark_follow.toml"),
        "no_data": str(w / "no_data"),
    }


def base_args(command: str, w: dict) -> list[str]:
    """A command line that passes every check before the one a case breaks (``--out`` last)."""
    return {
        "run": [w["scenario"]],
        "sweep": [w["sweep"], "--no-progress"],
        "validate": ["--policy", w["model"], "--quick", "--quiet", "--styles", ",,", "--data", w["no_data"]],
        "crossval": ["--data", w["data"], "--policy", w["model"]],
        "calibrate": ["--data", w["data"], "--model", "idm"],
        "check": [w["model"]],
        "styled_check": [],
        "stress": ["--quick"],
        "train": ["follow", "--config", w["config"]],
        "benchmark": ["--config", w["config"]],
        "pack": ["--free", "default", "--follow", w["model"], "--name", "x"],
    }[command]


BAD_NUMBERS = {
    "run": [["--end", "0"], ["--end", "-5"], ["--end", "nan"], ["--end", "inf"], ["--seed", "99999999999999999999"],
            ["--seed", "-1"], ["--scale", "inf"], ["--scale", "nan"], ["--scale", "0"],
            ["--trajectory-period", "inf"], ["--trajectory-period", "nan"], ["--trajectory-period", "0.15"],
            ["--trajectory-period", "-0.1"], ["--jobs", "0"], ["--rl-share", "nan"], ["--rl-share", "101"]],
    "sweep": [["--workers", "0"], ["--workers", "nan"], ["--retries", "-1"], ["--timeout", "nan"], ["--timeout", "inf"],
              ["--timeout", "0"], ["--repeat", "0"]],
    "crossval": [["--steps", "0"], ["--free-steps", "-1"], ["--starts", "0"], ["--seed", "-1"],
                 ["--seed", "99999999999999999999"], ["--smooth-frac", "nan"], ["--smooth-frac", "2"]],
    "calibrate": [["--generations", "-1"], ["--starts", "0"], ["--maxiter", "0"], ["--seed", "-1"],
                  ["--seed", "99999999999999999999"], ["--de-runs", "0"], ["--jobs", "0"], ["--jobs", "inf"]],
    "styled_check": [["--episodes", "0"], ["--seed", "-1"], ["--seed", "nan"]],
    "train": [["--seed", "-1"], ["--seed", "1e3"], ["--steps", "nan"]],
    "benchmark": [["--seed", "-1"], ["--steps", "inf"]],
    "pack": [["--follow-v-des", "nan", "25"], ["--follow-v-des", "20", "inf"], ["--follow-v-des", "25", "20"],
             ["--map-seed", "-1"], ["--map-t-above", "-1"], ["--map-t-below", "nan"]],
}
BAD_DIRS = [".", "..", "/", "~", "REPO", "afile.txt", "afile.txt/sub", "/proc/x", "foreign"]
BAD_FILES = [".", "..", "/", "afile.txt", "afile.txt/sub", "/proc/x", "foreign"]
CASES = (
    [(c, [*a, "--out", "new_out"]) for c, bad in BAD_NUMBERS.items() for a in bad]
    + [(c, ["--out", o]) for c in DIR_COMMANDS for o in BAD_DIRS]
    + [("pack", ["--out", o]) for o in BAD_FILES]
)


def _run_main(command: str, argv: list[str]) -> int:
    return importlib.import_module(MODULES[command]).main(argv)


def _one_error_line(capsys, rc: int) -> str:
    cap = capsys.readouterr()
    assert rc == 2, cap.err
    lines = cap.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), cap.err
    return lines[0]


@pytest.mark.parametrize("command, bad", CASES, ids=[f"{c} {' '.join(a)}" for c, a in CASES])
def test_a_bad_argument_is_one_error_line_and_writes_nothing(world, monkeypatch, capsys, command, bad):
    if "/proc/x" in bad and not Path("/proc/self").is_dir():
        pytest.skip("no /proc here")
    monkeypatch.chdir(world["cwd"])
    bad = [{"~": str(Path.home()), "REPO": str(REPO)}.get(a, a) for a in bad]
    before = listing(world["W"])
    rc = _run_main(command, [*base_args(command, world), *bad])
    _one_error_line(capsys, rc)
    assert listing(world["W"]) == before


def test_gui_without_a_display(world, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.chdir(world["cwd"])
    before = listing(world["W"])
    line = _one_error_line(capsys, _run_main("run", [world["scenario"], "--gui", "--out", "o"]))
    assert line == "error: --gui needs a display; DISPLAY is not set"
    assert listing(world["W"]) == before


@pytest.mark.parametrize("command", ["calibrate", "crossval"])
@pytest.mark.parametrize("data, expect", [("data_1s", "time step 1 s, but the models step 0.1 s"),
                                          ("data_2rows", "a calibration needs at least 10 s")])
def test_data_a_calibration_cannot_use_is_refused_before_fitting(world, monkeypatch, capsys, command, data, expect):
    fits = {"calibrate": "sumo_rlcf.calibrate", "crossval": "sumo_rlcf.training.crossval"}[command]
    monkeypatch.setattr(importlib.import_module(fits), "calibrate_idm", lambda *a, **k: pytest.fail("fitted before checking the data"))
    monkeypatch.chdir(world["cwd"])
    before = listing(world["W"])
    args = ["--data", world[data], "--out", "o"] + (["--model", "idm"] if command == "calibrate" else ["--policy", "styled"])
    line = _one_error_line(capsys, _run_main(command, args))
    assert world[data] in line and expect in line
    assert listing(world["W"]) == before


def test_the_messages_say_what_is_wrong(world, monkeypatch, capsys):
    monkeypatch.chdir(world["cwd"])
    expect = {
        ("run", "--end", "nan"): "error: argument --end: expected a simulation time in seconds > 0, got 'nan'",
        ("run", "--seed", "99999999999999999999"): "argument --seed: expected a seed from 0 to 2147483647",
        ("run", "--trajectory-period", "0.15"): "error: --trajectory-period 0.15 s is not a multiple of the "
        "simulation's 0.1 s step: use 0.1 or 0.2",
        ("run", "--out", "."): "error: --out . is the current folder",
        ("run", "--out", ".."): "error: --out .. contains the current folder",
        ("run", "--out", "foreign"): "error: --out foreign holds files that are not an output of sumo_rlcf.run "
        "(such as notes.txt)",
        ("calibrate", "--out", "afile.txt"): "error: --out afile.txt is a file, not a folder",
        ("pack", "--out", "afile.txt"): "error: --out afile.txt exists and is not a model file pack wrote",
        ("run", "--out", "afile.txt/sub"): "error: --out afile.txt/sub: ",
    }
    for (command, flag, value), text in expect.items():
        _run_main(command, [*base_args(command, world), flag, value] + ([] if flag == "--out" else ["--out", "o"]))
        line = capsys.readouterr().err.strip()
        assert text in line, line


@pytest.mark.parametrize("argv", [
    ["sumo_rlcf.run", "{scenario}", "--end", "nan"],
    ["sumo_rlcf.run", "{scenario}", "--out", "."],
    ["sumo_rlcf.calibrate", "--data", "{data}", "--out", "afile.txt"],
    ["sumo_rlcf.pack", "--free", "default", "--follow", "{model}", "--name", "x", "--out", "afile.txt"],
    ["sumo_rlcf.sweep", "{sweep}", "--workers", "0"],
    ["sumo_rlcf.sumo.benchmark", "--scenario", "nope.sumocfg"],
    ["sumo_rlcf.sumo.benchmark", "--end", "-5"],
])
def test_as_a_program(world, argv):
    before = listing(world["W"])
    cmd = [sys.executable, "-m", *(a.format(**world) for a in argv)]
    res = subprocess.run(cmd, cwd=world["cwd"], capture_output=True, text=True, timeout=120, check=False)
    assert res.returncode == 2 and res.stdout == "", res.stderr
    assert len(res.stderr.splitlines()) == 1 and res.stderr.startswith("error: "), res.stderr
    assert listing(world["W"]) == before


# -- Ctrl-C --------------------------------------------------------------------------------------------------------
def _interrupt(*a, **k):
    raise KeyboardInterrupt


INTERRUPTED_WORK = {
    "calibrate": ("sumo_rlcf.calibrate", "calibrate_idm"),
    "crossval": ("sumo_rlcf.training.crossval", "calibrate_idm"),
    "validate": ("sumo_rlcf.eval.validate", "_run"),
    "check": ("sumo_rlcf.check", "full_gate"),
    "styled_check": ("sumo_rlcf.eval.styled_check", "ou_collisions"),
    "stress": ("sumo_rlcf.stress", "run_stress"),
    "train": ("sumo_rlcf.train", "run_training"),
    "pack": ("sumo_rlcf.pack", "pack"),
}


@pytest.mark.parametrize("command", sorted(INTERRUPTED_WORK))
def test_ctrl_c_is_one_line_saying_what_was_kept(world, monkeypatch, capsys, command):
    module, name = INTERRUPTED_WORK[command]
    monkeypatch.setattr(importlib.import_module(module), name, _interrupt)
    monkeypatch.chdir(world["cwd"])
    before = listing(world["W"])
    out = "new.safetensors" if command == "pack" else "new_out"
    rc = _run_main(command, [*base_args(command, world), "--out", out])
    err = capsys.readouterr().err
    last = err.splitlines()[-1]  # after the command's own progress lines, if any: no traceback
    assert rc == 130 and "Traceback" not in err and sum(ln.startswith("interrupted: ") for ln in err.splitlines()) == 1
    assert last.startswith("interrupted: ") and last.endswith(f"; nothing written to {out}"), err
    assert listing(world["W"]) == before


def test_ctrl_c_during_a_run_keeps_the_earlier_output(world, tmp_path):
    """A real Ctrl-C (SIGINT to the process group, as a terminal sends it) while SUMO runs in the workers."""
    out = tmp_path / "out"
    base = [sys.executable, "-m", "sumo_rlcf.run", world["scenario"], "--out", str(out)]
    subprocess.run([*base, "--end", "1"], capture_output=True, timeout=120, check=True)
    before = listing(tmp_path)
    proc = subprocess.Popen([*base, "--end", "100000", "--compare-idm", "--jobs", "2"], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not list(tmp_path.glob(".out.tmp-*/sumo.log")):
        time.sleep(0.1)
    time.sleep(1.0)
    assert proc.poll() is None, "the run ended before it could be interrupted"
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err == f"interrupted: the simulation of test (python -m sumo_rlcf.run); {out} kept as it was\n"
    assert listing(tmp_path) == before


def test_ctrl_c_before_the_work_started_is_the_same_one_line(world, monkeypatch, capsys):
    import sumo_rlcf.run

    monkeypatch.setattr(sumo_rlcf.run, "run_scenarios", _interrupt)  # as if while the scenario loads
    monkeypatch.chdir(world["cwd"])
    assert sumo_rlcf.run.main([world["scenario"], "--out", "o"]) == 130
    assert capsys.readouterr().err == (
        "interrupted: python -m sumo_rlcf.run; nothing written (earlier outputs are as they were)\n"
    )
