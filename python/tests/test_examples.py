"""The example scripts of docs/python.md run and draw their figures."""

import os
import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def run_example(name, *args):
    env = dict(os.environ, MPLBACKEND="Agg")
    p = subprocess.run([sys.executable, str(EXAMPLES / name), *map(str, args)], capture_output=True, text=True, env=env)
    assert p.returncode == 0, p.stderr
    return p.stdout


def test_hysteresis_example(run_dir, tmp_path):
    out = tmp_path / "loop.png"
    assert "wrote" in run_example("hysteresis.py", run_dir, out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_aqs_example(library_path, tmp_path):
    out = tmp_path / "aqs.png"
    printed = run_example("aqs_curve.py", library_path, 1, out)
    assert "peak" in printed and out.stat().st_size > 10_000
