"""Issue 11 items 1 and 6: every write stays in the output folder; one run at a time; leftovers cleaned."""
import json
import os
import threading
from pathlib import Path

import pytest

from pipeline.infra import artifacts
from pipeline.infra.artifacts import confined, remove_stale_temps, write_text
from pipeline.infra.errors import ConfinementError, InputError, LockBusy
from pipeline.run.manifest import load_manifest, verify_artifacts
from pipeline.run.stages import run_lock


@pytest.fixture
def out(tmp_path):
    d = tmp_path / "out"
    d.mkdir()
    return d


def test_write_inside_the_output_folder_is_allowed(out):
    with confined(out, forbid=[out / "reference"]):
        assert write_text(out / "case1" / "a.txt", "x").read_text() == "x"


@pytest.mark.parametrize("dest", ["../escaped.txt", "case1/../../escaped.txt", "/tmp/lfc-absolute-escape.txt",
                                  "reference/case1/gains.csv", "reference"])
def test_write_outside_or_into_reference_is_refused(out, dest):
    target = out / dest if not dest.startswith("/") else dest
    with confined(out, forbid=[out / "reference"]), pytest.raises(ConfinementError):
        write_text(target, "x")
    assert not (out.parent / "escaped.txt").exists() and not os.path.exists("/tmp/lfc-absolute-escape.txt")
    assert not (out / "reference").exists()


def test_symlinked_folder_and_symlinked_file_are_refused(out, tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    (out / "case1").symlink_to(outside)
    with confined(out), pytest.raises(ConfinementError, match="outside the output folder"):
        write_text(out / "case1" / "gains.csv", "x")
    (out / "link.txt").symlink_to(outside / "target.txt")
    with confined(out), pytest.raises(ConfinementError, match="symlink"):
        write_text(out / "link.txt", "x")
    assert list(outside.iterdir()) == []


def test_nul_byte_in_path_is_refused(out):
    with confined(out), pytest.raises(ConfinementError):
        write_text(str(out / "a\x00b.txt"), "x")


def _killed_mid_write(out, dest):
    """A temporary file as a run killed inside ``atomic_path`` leaves it (journalled, never renamed)."""
    with confined(out, journal=True):
        tmp = Path(artifacts._new_temp(artifacts.check_write(dest), ".tmp"))
    tmp.write_bytes(b"partial")
    return tmp


def test_stale_temp_files_are_removed_and_artifacts_kept(out):
    (out / "case1").mkdir()
    stale = [_killed_mid_write(out, out / "case1" / "timeseries.mcap"), _killed_mid_write(out, out / "manifest.json")]
    keep = [out / "case1" / "gains.csv", out / ".lock", out / "reference" / ".x.12345678.tmp"]
    keep[2].parent.mkdir()
    for p in keep:
        p.write_text("keep")
    removed = remove_stale_temps(out, skip=[out / "reference"])
    assert sorted(removed) == sorted(stale)
    assert all(p.exists() for p in keep)
    assert not (out / artifacts.TEMP_JOURNAL).exists()           # a new journal for the next run


def test_the_sweep_removes_only_what_the_journal_records(out):
    """Issue 21: user files that merely look like temporaries stay; so does anything the journal names
    outside the output folder or under a name this package never gives a temporary file."""
    (out / "case1").mkdir()
    (out / "mydata").mkdir()
    users = [out / "case1" / ".notes.abcdefgh.tmp", out / ".draft.tmp-mine", out / "mydata" / ".cache.12345678.mcap",
             out / f".report.md{artifacts.TEMP_MARK}deadbeef.tmp"]          # our naming, but not journalled
    for p in users:
        p.write_text("mine")
    outside = out.parent / f".victim{artifacts.TEMP_MARK}x.tmp"
    outside.write_text("not yours")
    (out / artifacts.TEMP_JOURNAL).write_text(f"../{outside.name}\n{outside}\ncase1/gains.csv\n")
    (out / "case1" / "gains.csv").write_text("keep")
    stale = _killed_mid_write(out, out / "case1" / "metrics.csv")
    assert remove_stale_temps(out, skip=[out / "reference"]) == [stale]
    assert all(p.exists() for p in users) and outside.exists() and (out / "case1" / "gains.csv").exists()


def test_a_run_journals_its_temporaries_and_closes_the_journal(out):
    with confined(out, journal=True):
        write_text(out / "a.txt", "x")
    journal = (out / artifacts.TEMP_JOURNAL).read_text().splitlines()
    assert len(journal) == 1 and journal[0].startswith(f".a.txt{artifacts.TEMP_MARK}")
    assert remove_stale_temps(out) == []                          # renamed into place: nothing to remove
    assert sorted(p.name for p in out.iterdir()) == ["a.txt"]


def test_symlinked_lock_is_refused_and_its_target_untouched(out, tmp_path):
    """Issue 21: `ln -s /tmp/victim out/.lock` left the victim holding a pid (dry runs too)."""
    victim = tmp_path / "victim"
    victim.write_text("precious\n")
    (out / ".lock").symlink_to(victim)
    with pytest.raises(InputError, match="symlink"):
        with run_lock(out, wait=0, log=lambda s: None):
            pass
    assert victim.read_text() == "precious\n"


def test_memo_folder_left_by_a_killed_run_is_removed_by_the_next(out):
    import tempfile
    d = Path(tempfile.mkdtemp(prefix=artifacts.MEMO_PREFIX))
    (d / "x.npz").write_bytes(b"1")
    mine = Path(tempfile.mkdtemp(prefix="lfc-someone-else-"))
    (out / artifacts.TEMP_JOURNAL).write_text(f"dir:{d.resolve()}\ndir:{mine.resolve()}\ndir:/etc\n")
    assert remove_stale_temps(out) == [d.resolve()]
    assert not d.exists() and mine.exists() and Path("/etc").exists()
    mine.rmdir()


def test_second_run_gets_a_clear_lock_error(out):
    with run_lock(out, wait=0, log=lambda s: None):
        with pytest.raises(LockBusy, match="another run") as exc:
            with run_lock(out, wait=0, log=lambda s: None):
                pass
    assert isinstance(exc.value, OSError)
    with run_lock(out, wait=0, log=lambda s: None):          # released: the next run gets it
        pass


def test_second_run_waits_with_a_message_then_proceeds(out):
    got, msgs = threading.Event(), []
    release = threading.Event()

    def holder():
        with run_lock(out, log=lambda s: None):
            got.set()
            release.wait(5)

    th = threading.Thread(target=holder)
    th.start()
    got.wait(5)
    threading.Timer(0.5, release.set).start()
    with run_lock(out, wait=10, log=msgs.append):
        pass
    th.join()
    assert msgs and "waiting" in msgs[0]


@pytest.mark.parametrize("text", ['{"version": 1}', "not json", '[1, 2]', '{"version": 1, "stages": {"a": 3}}',
                                  '{"version": 1, "stages": {"a": {"key": "k", "inputs": {}, "outputs": '
                                  '{"../../x": {"sha256": "' + "0" * 64 + '", "size": 1}}}}}'])
def test_corrupt_or_wrong_shape_manifest_is_moved_aside(out, text):
    (out / "manifest.json").write_text(text)
    msgs = []
    m = load_manifest(out / "manifest.json", msgs.append)
    assert m == {"version": 1, "stages": {}}
    aside = list(out.glob("manifest.json.corrupt-*"))
    assert len(aside) == 1 and aside[0].read_text() == text and not (out / "manifest.json").exists()
    assert "moved aside" in msgs[0]


def test_artifact_sha_mismatch_drops_only_its_stage(out):
    a, b = out / "a.txt", out / "b.txt"
    a.write_text("a")
    b.write_text("b")
    m = {"version": 1, "stages": {
        "A": {"key": "k", "inputs": {}, "outputs": {"a.txt": {"sha256": artifacts.sha256(a), "size": 1}}},
        "B": {"key": "k", "inputs": {}, "outputs": {"b.txt": {"sha256": artifacts.sha256(b), "size": 1}}}}}
    m["artifacts"] = {"a.txt": {**m["stages"]["A"]["outputs"]["a.txt"], "stage": "A"},
                      "b.txt": {**m["stages"]["B"]["outputs"]["b.txt"], "stage": "B"}}
    assert verify_artifacts(json.loads(json.dumps(m)), out, lambda s: None) == []
    b.write_text("c")                                     # same size, other bytes
    msgs = []
    assert verify_artifacts(m, out, msgs.append) == ["B"]
    assert set(m["stages"]) == {"A"} and "sha256" in msgs[0]
