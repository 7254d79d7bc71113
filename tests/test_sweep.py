"""``python -m sumo_rlcf.sweep``: the local pool and Ray give the same table, failures are retried and recorded,
an interrupted sweep resumes without rerunning finished cells, bad sweep files stop before anything runs.

Cells are kept tiny (a platoon of five for 4 s, about 1.5 s of process start-up each) for 2 shared cores.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from sumo_helpers import REPO

from sumo_rlcf.sweep.__main__ import main
from sumo_rlcf.sweep.engine import JOURNAL, Record, load_journal, mark_best, table_rows
from sumo_rlcf.sweep.spec import load_sweep
from sumo_rlcf.sweep.table import WALL_COLUMNS

PLATOON = REPO / "scenarios/6_sweeps/platoon_ou.sumocfg"


def _sweep(folder: Path, body: str, name: str = "sweep.toml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(body)
    return path


GRID = f"""
name = "grid"
retries = 1
[run]
scenario = "{PLATOON}"
end = 4
[axes]
rl_share = [40, 100]
seed = [1, 2]
[[plot]]
x = "rl_share"
y = "mean_speed"
"""


def _table(out: Path) -> list[dict]:
    with (out / "results.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def _without_wall(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in WALL_COLUMNS} for r in rows]


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    """The grid on the local pool, 2 workers (shared by the tests that only read it)."""
    folder = tmp_path_factory.mktemp("local")
    path = _sweep(folder, GRID)
    out = folder / "out"
    assert main([str(path), "--out", str(out), "--workers", "2", "--no-progress"]) == 0
    return path, out


def test_local_pool_writes_one_tidy_table(local_run):
    path, out = local_run
    rows = _table(out)
    assert [(r["rl_share"], r["seed"]) for r in rows] == [("40", "1"), ("40", "2"), ("100", "1"), ("100", "2")]
    for r in rows:
        assert r["status"] == "ok" and r["attempts"] == "1" and r["mode"] == "rl" and float(r["cell_wall_s"]) > 0
        assert r["collisions"] == "0" and float(r["mean_speed"]) > 0 and r["string_stability_ratio"]
        assert (out / r["out"] / "metrics.json").is_file()
        m = json.loads((out / r["out"] / "metrics.json").read_text())
        assert float(r["rl_share.realized_pct"]) == m["rl_share"]["realized_pct"]
        assert float(r["min_gap"]) == m["min_gap"] and int(r["steps"]) == m["steps"] == 40
    assert rows[0]["mean_speed"] != rows[1]["mean_speed"]  # the seed draws another OU leader
    assert (out / "plots/mean_speed_vs_rl_share.png").stat().st_size > 10_000
    assert (out / "sweep.toml").read_text() == path.read_text()
    try:
        import pyarrow.parquet as pq
    except ImportError:  # Parquet only where pyarrow is installed
        assert not (out / "results.parquet").exists()
        return
    t = pq.read_table(out / "results.parquet").to_pylist()
    assert [r["seed"] for r in t] == [1, 2, 1, 2] and t[0]["mean_speed"] == float(rows[0]["mean_speed"])


def test_ray_gives_the_same_table(local_run, tmp_path):
    pytest.importorskip("ray", reason="Ray is the optional [cluster] extra: pip install 'sumo_rlcf[cluster]'")
    path, local_out = local_run
    out = tmp_path / "ray"
    assert main([str(path), "--out", str(out), "--ray", "local", "--workers", "2", "--no-progress"]) == 0
    assert _without_wall(_table(out)) == _without_wall(_table(local_out))


def test_a_failing_cell_is_retried_then_recorded(tmp_path, capsys):
    bad = tmp_path / "bad"
    bad.mkdir()
    for f in ("platoon_ou.sumocfg", "platoon_ou.rou.xml"):
        text = (PLATOON.parent / f).read_text().replace("../../networks", str(REPO / "networks"))
        (bad / f).write_text(text.replace('edges="road"', 'edges="nowhere"'))  # only SUMO sees it, at run time
    path = _sweep(
        tmp_path,
        f'retries = 1\n[run]\nend = 4\n[axes]\nscenario = ["{PLATOON}", "bad/platoon_ou.sumocfg"]\n',
    )
    out = tmp_path / "out"
    assert main([str(path), "--out", str(out), "--workers", "2", "--no-progress"]) == 1
    printed = capsys.readouterr().out
    ok, failed = _table(out)
    assert ok["status"] == "ok" and ok["attempts"] == "1" and ok["mean_speed"]
    assert failed["status"] == "failed" and failed["attempts"] == "2" and "nowhere" in failed["error"]
    assert failed["mean_speed"] == "" and f"FAILED {failed['cell']} after 2 attempt(s)" in printed
    assert sorted(p.name for p in (out / "logs").glob(f"{failed['cell']}*")) == [
        f"{failed['cell']}.attempt1.log",
        f"{failed['cell']}.attempt2.log",
    ]
    assert not (out / failed["out"]).exists() and not list((out / "cells").glob(".*partial*"))


def test_a_cell_that_times_out_is_recorded(tmp_path):
    path = _sweep(tmp_path, f'retries = 0\ntimeout_s = 0.3\n[run]\nscenario = "{PLATOON}"\nend = 4\n')
    out = tmp_path / "out"
    t0 = time.perf_counter()
    assert main([str(path), "--out", str(out), "--no-progress"]) == 1
    assert time.perf_counter() - t0 < 15
    (row,) = _table(out)
    assert row["status"] == "failed" and row["error"] == "timed out after 0.3 s"
    assert not list((out / "cells").glob(".*partial*"))


def test_an_interruption_right_after_a_journal_write_keeps_the_cell_in_the_table(tmp_path, monkeypatch):
    """Ctrl-C just after a cell's journal line was written (the window the subprocess test below can hit):
    the table must still hold that cell, as the journal does."""
    import sumo_rlcf.sweep.engine as engine

    path = _sweep(tmp_path, GRID.replace("seed = [1, 2]", "seed = [1]"))
    out = tmp_path / "out"
    real_append = engine._append

    def append_then_interrupt(out_dir, rec):
        real_append(out_dir, rec)
        raise KeyboardInterrupt

    monkeypatch.setattr(engine, "_append", append_then_interrupt)
    assert main([str(path), "--out", str(out), "--workers", "1", "--no-progress"]) == 130
    done, _ = load_journal(out)
    assert len(done) == 1 and [r["cell"] for r in _table(out)] == [r.cell for r in done.values()]


def test_an_interrupted_sweep_resumes_without_rerunning_finished_cells(tmp_path):
    path = _sweep(tmp_path, GRID)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "sumo_rlcf.sweep", str(path), "--out", str(out), "--workers", "1", "--no-progress"]
    # a shell without job control starts background commands with SIGINT ignored, and Python keeps an ignored
    # SIGINT ignored: give the sweep the default disposition, as a terminal's Ctrl-C would find it
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (out / JOURNAL).is_file():
        time.sleep(0.1)
    assert proc.poll() is None, "the sweep ended before it could be interrupted"
    proc.send_signal(signal.SIGINT)  # Ctrl-C while the second cell runs
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "--resume" in err
    done, _ = load_journal(out)
    assert 1 <= len(done) < 4
    assert len(_table(out)) == len(done)  # the table holds what finished
    first_logs = {p.name: p.stat().st_mtime_ns for p in (out / "logs").glob("*.log") if _cell(p) in _slugs(done)}
    # no --resume: refused, nothing touched
    assert main([str(path), "--out", str(out), "--no-progress"]) == 2
    assert main([str(path), "--out", str(out), "--resume", "--workers", "2", "--no-progress"]) == 0
    records, _ = load_journal(out)
    lines = (out / JOURNAL).read_text().splitlines()
    assert len(records) == 4 and len(lines) == 4  # every cell recorded once: finished ones were not run again
    assert {p: (out / "logs" / p).stat().st_mtime_ns for p in first_logs} == first_logs
    assert [r["status"] for r in _table(out)] == ["ok"] * 4
    # extending the sweep by a seed runs only the new cells
    _sweep(tmp_path, GRID.replace("seed = [1, 2]", "seed = [1, 2, 3]"))
    assert main([str(path), "--out", str(out), "--resume", "--workers", "2", "--no-progress"]) == 0
    assert len((out / JOURNAL).read_text().splitlines()) == 6 and len(_table(out)) == 6


def test_resume_reruns_a_cell_whose_model_changed(tmp_path, capsys):
    models = REPO / "sumo_rlcf/models"
    shutil.copy(models / "default.safetensors", tmp_path / "m.safetensors")
    path = _sweep(tmp_path, f'[run]\nscenario = "{PLATOON}"\npolicy = "m.safetensors"\nend = 4\n')
    out = tmp_path / "out"
    args = [str(path), "--out", str(out), "--resume", "--no-progress"]
    assert main(args) == 0
    assert main(args) == 0 and "1 from an earlier run" in capsys.readouterr().out  # nothing changed: nothing run
    shutil.copy(models / "T2.0.safetensors", tmp_path / "m.safetensors")
    assert main(args) == 0
    captured = capsys.readouterr()
    assert "1 run now" in captured.out and "input files (scenario, model or config) changed" in captured.err
    assert len((out / JOURNAL).read_text().splitlines()) == 2


def _cell(log: Path) -> str:
    return log.name.split(".attempt")[0]


def _slugs(records) -> set[str]:
    return {r.cell for r in records.values()}


@pytest.mark.parametrize(
    ("body", "expect"),
    [
        ("[run]\nscenario = 3\n", "[run] scenario: 3 is not a non-empty string"),
        ("[axes]\nrl_sahre = [0, 50]\n", "unknown option(s) ['rl_sahre']"),
        ("[run]\nscenario = 'x.sumocfg'\n[axes]\nrl_share = [0, 150]\n", "rl_share: 150 is not in [0, 100]"),
        ("[run]\nscenario = 'x.sumocfg'\n[axes]\nseed = [1, 1]\n", "seed repeats the value(s) 1"),
        ("[run]\nscenario = 'x.sumocfg'\n[axes]\nseed = []\n", "seed must be a non-empty list"),
        ("[run]\nseed = 1\n[axes]\nseed = [1, 2]\n", "both fixed in [run] and crossed in [axes]"),
        ("[axes]\nseed = [1]\n", "needs 'scenario'"),
        ("[run]\nscenario = 'missing.sumocfg'\n", "scenario missing.sumocfg"),
        (f"[run]\nscenario = '{PLATOON}'\npolicy = 'no_such_model'\n", "unknown policy 'no_such_model'"),
        (f"[run]\nscenario = '{PLATOON}'\n[[plot]]\nx = 'speed'\ny = 'min_gap'\n", "x 'speed' is not an option"),
        ("retries = -1\n", "retries must be a whole number"),
        ("kind = 'ring'\n", "kind 'ring' is not one of"),
        ("[run\nscenario = 'x'\n", "not valid TOML"),
        ("kind = 'train'\n[run]\ntrain = 'follow'\nconfig = 'nope.toml'\n", "config nope.toml"),
    ],
)
def test_bad_sweep_files_stop_before_anything_runs(tmp_path, capsys, body, expect):
    path = _sweep(tmp_path, body)
    out = tmp_path / "out"
    assert main([str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err, err
    assert expect in err, err
    assert not out.exists()


def test_bad_command_line(tmp_path, capsys, local_run):
    path, done = local_run
    for args, expect in [
        (["--workers", "0"], "argument --workers: expected an integer >= 1"),
        (["--timeout", "-1"], "argument --timeout: expected a number of seconds > 0"),
        (["--benchmark", "--repeat", "0"], "argument --repeat: expected an integer >= 1"),
        (["--out", str(done)], "holds a sweep already"),
        (["--out", str(REPO / "scenarios")], "is not a sweep's output"),
    ]:
        assert main([str(path), *args]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("error: ") and expect in err and "\n" not in err, err
    assert main([str(tmp_path / "none.toml")]) == 2 and "does not exist" in capsys.readouterr().err


TINY_TRAINING = """
kind = "follow"
total_steps = 400
n_envs = 2
learning_starts = 100
updates_per_step = 1.0
eval_every = 200
eval_episodes = 10
[algo]
batch_size = 32
buffer_size = 1000
actor_hidden = [8]
critic_hidden = [8]
exploration = "gaussian"
"""


def test_training_sweep_gates_every_seed(tmp_path):
    pytest.importorskip("torch", reason="training needs torch (the [train] extra)")
    (tmp_path / "tiny.toml").write_text(TINY_TRAINING)
    path = _sweep(
        tmp_path,
        'kind = "train"\n[run]\ntrain = "follow"\nconfig = "tiny.toml"\nfree_policy = "default"\n[axes]\nseed = [1, 2]\n',
        "train_sweep.toml",
    )
    out = tmp_path / "out"
    assert main([str(path), "--out", str(out), "--workers", "2", "--no-progress"]) == 0
    rows = _table(out)
    assert [r["seed"] for r in rows] == ["1", "2"] and all(r["status"] == "ok" for r in rows)
    for r in rows:
        log = json.loads((out / r["out"] / "train_log.json").read_text())
        assert r["gate.passed"] == str(log["best_gate"]["passed"]).lower()
        assert float(r["gate.score"]) == log["best_gate"]["figures"]["score"] and int(r["steps"]) == 400
        assert r["best"] == ("true" if r["gate.passed"] == "true" else "false")
    assert (out / "plots/training.png").stat().st_size > 10_000


def test_the_best_passing_run_of_each_group_is_kept(tmp_path):
    """Ranking by the gate's own key (passed, checks, advisories, score), per group of seeds."""
    path = _sweep(
        tmp_path,
        'kind = "train"\n[run]\ntrain = "follow"\nconfig = "c.toml"\n[axes]\nsteps = [100, 200]\nseed = [1, 2, 3]\n',
    )
    sweep = load_sweep(path)
    cells = sweep.cells()
    out = tmp_path / "out"
    scores = {(100, 1): 5.0, (100, 2): 9.0, (100, 3): 7.0, (200, 1): 1.0, (200, 2): 2.0, (200, 3): 8.0}
    passed = {(200, 3): False}
    records = {}
    for c in cells:
        k = (c.options["steps"], c.options["seed"])
        (out / "cells" / c.slug).mkdir(parents=True)
        (out / "cells" / c.slug / "policy.safetensors").write_bytes(f"policy {k}".encode())
        row = {"gate.passed": passed.get(k, True), "gate.check.a": True, "gate.score": scores[k]}
        records[c.key] = Record(c.key, c.slug, "ok", 1, None, 1.0, [row])
    rows = table_rows(sweep, cells, records)
    mark_best(sweep, cells, records, rows, out)
    assert [(r["steps"], r["seed"]) for r in rows if r["best"]] == [(100, 2), (200, 2)]
    kept = sorted(p.relative_to(out).as_posix() for p in (out / "best").rglob("policy.safetensors"))
    assert len(kept) == 2
    assert {(out / k).read_text() for k in kept} == {"policy (100, 2)", "policy (200, 2)"}


@pytest.fixture(autouse=True)
def _no_stray_processes():
    """Every command a test started has ended (cells run in their own process groups)."""
    before = _children()
    yield
    deadline = time.monotonic() + 10
    while _children() - before and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not (_children() - before), "cell processes left running"


def _children() -> set[int]:
    me = str(os.getpid())
    out = set()
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                fields = (p / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if fields[1] == me and fields[0] != "Z":
                out.add(int(p.name))
    return out


def test_dry_run_lists_cells_and_writes_nothing(tmp_path, capsys):
    path = _sweep(tmp_path, GRID)
    assert main([str(path), "--dry-run", "--out", str(tmp_path / "out")]) == 0
    text = capsys.readouterr().out
    assert "grid: 4 sumo cells" in text and "rl_share40-seed1-" in text
    assert not (tmp_path / "out").exists()
