"""mstz.run: a scene started from Python is the command line's run, Ctrl-C stops it at a
checkpoint and resume=True finishes it."""

import os
import signal
import threading
import time

import pytest

import mstz
from conftest import ROOT, run_mstz

SCENE = ROOT / "configs/cube-uniaxial.toml"


def small(library_path, strain=0.004):
    return {
        "library": str(library_path),
        "mesh.divisions": [1, 1, 2],
        "loading.program": [{"strain": strain}],
        "output.final_fields": False,
        "output.fields_at": [],
    }


def test_a_run_from_python_is_the_command_line_run(library_path, tmp_path):
    sets = small(library_path)
    run = mstz.run(SCENE, set=sets, out=tmp_path / "py", threads=1)
    assert run["summary"]["status"] == "completed"
    assert run["dir"] == str(tmp_path / "py")
    args = [a for k, v in sets.items() for a in ("--set", f"{k}={mstz._toml(v)}")]
    run_mstz("run", SCENE, "--quiet", "--threads", 1, "--out", tmp_path / "cli", *args)
    mine = (tmp_path / "py" / "stress_strain.csv").read_bytes()
    theirs = (tmp_path / "cli" / "stress_strain.csv").read_bytes()
    assert mine == theirs


def test_a_bad_scene_is_refused_by_name(tmp_path):
    with pytest.raises(FileNotFoundError, match="no-such-scene.toml"):
        mstz.run(tmp_path / "no-such-scene.toml")
    with pytest.raises(ValueError, match="mesh.divisions"):
        mstz.run(SCENE, set={"mesh.divisions": [0, 1, 1]}, out=tmp_path / "bad")


def test_ctrl_c_stops_at_a_checkpoint_and_resume_finishes(library_path, tmp_path):
    out = tmp_path / "interrupted"
    sets = small(library_path, strain=0.2)
    sets["checkpoint.every_steps"] = 1

    def ctrl_c_after_the_first_checkpoint():
        while not (out / "checkpoint.mstzckpt").exists():
            time.sleep(0.01)
        os.kill(os.getpid(), signal.SIGINT)

    # (a shell that starts a job in the background ignores SIGINT for it, and Python keeps an
    # ignored SIGINT ignored: Ctrl-C's own handler, for the test)
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    watcher = threading.Thread(target=ctrl_c_after_the_first_checkpoint, daemon=True)
    watcher.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            mstz.run(SCENE, set=sets, out=out, threads=1)
    finally:
        watcher.join(timeout=5)
        signal.signal(signal.SIGINT, before)
    summary = mstz.read_run(out, fields=False)["summary"]
    assert summary["status"] == "interrupted", summary
    done = mstz.run(SCENE, out=out, resume=True, threads=1, fields=False)
    assert done["summary"]["status"] == "completed"
    assert done["summary"]["final_nominal_strain"] == pytest.approx(0.2, abs=2e-3)
