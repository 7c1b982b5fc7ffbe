"""Issue 11 items 1 and 6: every write stays in the output folder; one run at a time; leftovers cleaned."""
import json
import os
import threading

import pytest

from pipeline import artifacts
from pipeline.artifacts import confined, remove_stale_temps, write_text
from pipeline.errors import ConfinementError, LockBusy
from pipeline.stages import load_manifest, run_lock, verify_artifacts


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


def test_stale_temp_files_are_removed_and_artifacts_kept(out):
    (out / "case1").mkdir()
    stale = [out / "case1" / f".timeseries.mcap{artifacts.TEMP_MARK}abcd1234.mcap",
             out / "case1" / ".timeseries.mcap.k2j3h4g5.mcap",          # the name before TEMP_MARK existed
             out / f".manifest.json{artifacts.TEMP_MARK}zz.tmp"]
    for p in stale:
        p.write_bytes(b"partial")
    keep = [out / "case1" / "gains.csv", out / ".lock", out / "reference" / ".x.12345678.tmp"]
    keep[2].parent.mkdir()
    for p in keep:
        p.write_text("keep")
    removed = remove_stale_temps(out, skip=[out / "reference"])
    assert sorted(removed) == sorted(stale)
    assert all(p.exists() for p in keep)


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
