"""Output folders (``sumo_rlcf.util.outputs``): a command never deletes or overwrites what it did not write.

The module's rules first (no SUMO), then the data-loss cases through ``python -m sumo_rlcf.run`` on a tiny
scenario: ``--out .`` and ``--out ..`` refused with nothing deleted, a re-run into a folder holding a user's file
refused, a re-run into its own output replacing exactly that, the temporary folder a sibling.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from sumo_helpers import REPO, leader_vtype, rl_vtype, save_linear_model, write_scenario

from sumo_rlcf.run import main as run_main
from sumo_rlcf.util import outputs
from sumo_rlcf.util.outputs import MARKER, Legacy, OutputDir, OutputError, OutputFile


def listing(root: Path) -> dict[str, bytes | None]:
    """Every file (with its bytes) and folder below ``root``."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for d in dirnames:
            out[os.path.relpath(os.path.join(dirpath, d), root)] = None
        for f in filenames:
            p = os.path.join(dirpath, f)
            out[os.path.relpath(p, root)] = Path(p).read_bytes()
    return out


def _write(folder: OutputDir, files: dict[str, str]) -> Path:
    with folder.writing() as tmp:
        for rel, text in files.items():
            (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
            (tmp / rel).write_text(text)
    return folder.path


# -- the rules -----------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("where", [".", "..", "../..", "/", "~", "REPO", "sub/../.."])
def test_places_no_command_writes_are_refused(tmp_path, monkeypatch, where):
    work = tmp_path / "d" / "e"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    path = {"~": str(Path.home()), "REPO": str(REPO)}.get(where, where)
    with pytest.raises(OutputError, match=r"is the (current|root|home|repository's root) folder|contains the"):
        OutputDir(path, "run")


def test_a_folder_with_foreign_files_is_refused_and_kept(tmp_path):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("precious")
    before = listing(tmp_path)
    with pytest.raises(OutputError, match=r"holds files that are not an output of sumo_rlcf.run \(such as notes.txt\)"):
        OutputDir(tmp_path / "mine", "run")
    assert listing(tmp_path) == before


def test_own_output_is_replaced_and_a_user_file_added_to_it_makes_it_foreign(tmp_path):
    out = _write(OutputDir(tmp_path / "o", "check"), {"a.json": "1", "sub/b.png": "2"})
    marker = json.loads((out / MARKER).read_text())
    assert marker == {"command": "check", "files": ["a.json", "sub/b.png"]}
    _write(OutputDir(out, "check"), {"c.json": "3"})  # replaced: nothing of the first output is left
    assert sorted(listing(out)) == [MARKER, "c.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]  # no temporary or moved-aside folder left
    (out / "user.txt").write_text("mine")
    with pytest.raises(OutputError, match="holds user.txt, which sumo_rlcf.check did not write"):
        OutputDir(out, "check")
    (out / "user.txt").unlink()
    with pytest.raises(OutputError, match="is the output of sumo_rlcf.check, not of sumo_rlcf.stress"):
        OutputDir(out, "stress")
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o777 & ~umask  # a folder as mkdir makes it, not a private temp folder


def test_an_empty_folder_may_be_used_but_a_corrupt_marker_is_refused(tmp_path):
    (tmp_path / "empty").mkdir()
    _write(OutputDir(tmp_path / "empty", "stress"), {"stress.json": "{}"})
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / MARKER).write_text("{not json")
    with pytest.raises(OutputError, match="is not readable"):
        OutputDir(tmp_path / "bad", "stress")


def test_legacy_output_is_own_only_while_it_holds_nothing_but_the_commands_files(tmp_path):
    legacy = Legacy("metrics.json", ("metrics.json", "*.png", "idm", "idm/metrics.json"))
    old = tmp_path / "old"
    (old / "idm").mkdir(parents=True)
    for rel in ("metrics.json", "platoon.png", "idm/metrics.json"):
        (old / rel).write_text("x")
    OutputDir(old, "run", legacy)  # accepted
    (old / "idm" / "notes.md").write_text("mine")
    with pytest.raises(OutputError, match="holds idm/notes.md"):
        OutputDir(old, "run", legacy)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "platoon.png").write_text("x")  # no metrics.json: not an old run output
    with pytest.raises(OutputError, match="not an output of sumo_rlcf.run"):
        OutputDir(tmp_path / "other", "run", legacy)


def test_the_temporary_folder_is_a_hidden_sibling_and_a_failure_leaves_the_earlier_output(tmp_path):
    out = _write(OutputDir(tmp_path / "res", "train"), {"old.txt": "old"})
    before = listing(tmp_path)
    folder = OutputDir(out, "train")
    with pytest.raises(RuntimeError), folder.writing() as tmp:
        assert tmp.parent == out.parent and tmp.name.startswith(".res.tmp-") and not tmp.is_relative_to(out)
        (tmp / "new.txt").write_text("half")
        raise RuntimeError("the command failed")
    assert listing(tmp_path) == before


def test_parents_made_for_a_failed_output_are_removed(tmp_path):
    folder = OutputDir(tmp_path / "a" / "b" / "c", "run")
    with pytest.raises(KeyboardInterrupt), folder.writing():
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []
    assert folder.kept() == f"nothing written to {tmp_path / 'a' / 'b' / 'c'}"


def test_paths_through_a_file_or_where_nothing_can_be_made_are_refused(tmp_path):
    (tmp_path / "afile.txt").write_text("x")
    with pytest.raises(OutputError, match=r"afile.txt is a file, not a folder"):
        OutputDir(tmp_path / "afile.txt" / "sub", "run")
    with pytest.raises(OutputError, match=r"afile.txt is a file, not a folder"):
        OutputDir(tmp_path / "afile.txt", "run")
    if Path("/proc/self").is_dir():
        with pytest.raises(OutputError, match=r"nothing can be created in /proc"):
            OutputDir("/proc/x", "run")
    (tmp_path / "link").symlink_to(tmp_path)
    with pytest.raises(OutputError, match="is a symbolic link"):
        OutputDir(tmp_path / "link", "run")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile.txt", "link"]


def test_a_destination_that_became_foreign_keeps_the_results_in_the_temporary_folder(tmp_path):
    folder = OutputDir(tmp_path / "o", "run")
    with pytest.raises(OutputError, match="the results are in"), folder.writing() as tmp:
        (tmp / "metrics.json").write_text("{}")
        (tmp_path / "o").mkdir()
        (tmp_path / "o" / "theirs.txt").write_text("someone else's")
    assert (tmp / "metrics.json").is_file() and (tmp_path / "o" / "theirs.txt").read_text() == "someone else's"


def test_leftovers_of_a_killed_command_are_cleared_and_a_moved_aside_output_is_put_back(tmp_path):
    dead = 2**22 + 12345  # beyond the default pid_max: no such process
    assert not outputs._alive(dead)
    aside = tmp_path / f".o.old-{dead}-abcd"
    aside.mkdir()
    (aside / "metrics.json").write_text("earlier")
    stale = tmp_path / f".o.tmp-{dead}-ef01"
    stale.mkdir()
    (stale / "half.csv").write_text("half")
    folder = OutputDir(tmp_path / "o", "run")
    folder.stage()
    assert (tmp_path / "o" / "metrics.json").read_text() == "earlier"  # put back: its replacement never arrived
    assert not stale.exists()
    folder.discard()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]


def test_single_file_outputs(tmp_path):
    theirs = tmp_path / "model.safetensors"
    theirs.write_text("a user's file")
    with pytest.raises(OutputError, match="exists and is not a model file pack wrote"):
        OutputFile(theirs, "pack", lambda p: False, what="a model file pack wrote")
    with pytest.raises(OutputError, match="is a folder"):
        OutputFile(tmp_path, "pack")
    own = OutputFile(theirs, "pack", lambda p: True)
    with own.writing() as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(".model.safetensors.tmp-")
        tmp.write_text("new")
    assert theirs.read_text() == "new" and sorted(p.name for p in tmp_path.iterdir()) == ["model.safetensors"]
    umask = os.umask(0)
    os.umask(umask)
    assert theirs.stat().st_mode & 0o777 == 0o666 & ~umask


# -- python -m sumo_rlcf.run ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def scenario(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("scenario")
    policy = save_linear_model(folder / "linear.safetensors", k_gap=30.0, k_dv=15.0)
    routes = rl_vtype(policy) + leader_vtype("ou:seed=1,duration=20") + '<route id="r" edges="road"/>'
    routes += '<vehicle id="L" type="lead" route="r" depart="0" departPos="100" departSpeed="7"/>'
    routes += '<vehicle id="F" type="rl" route="r" depart="0" departPos="80" departSpeed="7"/>'
    return write_scenario(folder, routes, end_s=2.0)


def _refused(capsys, argv: list[str], expect: str) -> None:
    assert run_main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and expect in err, err


@pytest.mark.parametrize("holding", [None, "notes.txt", "metrics.json"])
def test_run_out_dot_is_refused_and_deletes_nothing(tmp_path, monkeypatch, capsys, scenario, holding):
    if holding:
        (tmp_path / holding).write_text("a user's file")
    monkeypatch.chdir(tmp_path)
    before = listing(tmp_path)
    _refused(capsys, [str(scenario), "--out", "."], "--out . is the current folder")
    assert listing(tmp_path) == before


def test_run_out_dotdot_from_a_subfolder_is_refused_and_deletes_nothing(tmp_path, monkeypatch, capsys, scenario):
    d = tmp_path / "d"
    (d / "e").mkdir(parents=True)
    (d / "metrics.json").write_text("{}")
    (d / "e" / "work.txt").write_text("mine")
    monkeypatch.chdir(d / "e")
    before = listing(tmp_path)
    _refused(capsys, [str(scenario), "--out", ".."], "--out .. contains the current folder")
    assert listing(tmp_path) == before


def test_run_into_a_folder_with_a_user_file_is_refused(tmp_path, capsys, scenario):
    out = tmp_path / "out"
    assert run_main([str(scenario), "--out", str(out)]) == 0
    capsys.readouterr()
    (out / "my_notes.txt").write_text("mine")
    before = listing(tmp_path)
    _refused(capsys, [str(scenario), "--out", str(out)], "holds my_notes.txt, which sumo_rlcf.run did not write")
    assert listing(tmp_path) == before


def test_run_replaces_its_own_output_and_touches_nothing_else(tmp_path, capsys, scenario, monkeypatch):
    from sumo_rlcf.sumo import batch

    (tmp_path / "neighbour.txt").write_text("beside the output")
    out = tmp_path / "out"
    assert run_main([str(scenario), "--out", str(out), "--compare-idm"]) == 0
    first = listing(out)
    assert "idm/metrics.json" in first and json.loads(first[MARKER])["command"] == "run"
    staged = []
    real_commit = OutputDir.commit

    def commit(self):
        staged.append(self.tmp)
        return real_commit(self)

    monkeypatch.setattr(batch.OutputDir, "commit", commit)
    assert run_main([str(scenario), "--out", str(out), "--trajectory-period", "0"]) == 0
    (tmp,) = staged
    assert tmp.parent == out.parent and tmp.name.startswith(".out.tmp-")  # a sibling, never inside --out
    second = listing(out)
    assert "idm" not in second and "trajectories.csv" not in second  # the earlier output is gone entirely
    assert set(json.loads(second[MARKER])["files"]) == set(second) - {MARKER}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["neighbour.txt", "out"]
    assert (tmp_path / "neighbour.txt").read_text() == "beside the output"


def test_run_replaces_an_output_of_an_earlier_version_holding_only_its_files(tmp_path, capsys, scenario):
    out = tmp_path / "out"
    out.mkdir()
    (out / "metrics.json").write_text("{}")
    (out / "platoon.png").write_bytes(b"png")
    assert run_main([str(scenario), "--out", str(out)]) == 0
    assert (out / MARKER).is_file() and (out / "metrics.json").read_text() != "{}"


def test_several_scenarios_refuse_a_foreign_summary(tmp_path, capsys, scenario):
    other = scenario.with_name("other.sumocfg")
    other.write_text(scenario.read_text())
    out = tmp_path / "many"
    out.mkdir()
    (out / "summary.json").write_text("my own summary")
    _refused(capsys, [str(scenario), str(other), "--out", str(out)], "summary.json exists and is not")
    assert sorted(p.name for p in out.iterdir()) == ["summary.json"]
    (out / "summary.json").unlink()
    (out / "theirs").mkdir()  # other folders beside the scenarios' are left alone
    assert run_main([str(scenario), str(other), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["other", "summary.json", "test", "theirs"]
    assert run_main([str(scenario), str(other), "--out", str(out)]) == 0  # its own summary is replaced
