"""Fixtures: the mstz command (``MSTZ_BIN``, else the repository's release build), a small
library quenched for the tests, and one short run of the cluster scene on it."""

import json
import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def mstz_bin() -> str:
    path = os.environ.get("MSTZ_BIN", str(ROOT / "target" / "release" / "mstz"))
    if not Path(path).exists():
        pytest.exit(f"no mstz command at {path}: build it with `cargo build --release` or set MSTZ_BIN")
    return path


def run_mstz(*args, cwd=ROOT) -> subprocess.CompletedProcess:
    """Runs the mstz command; a failure shows its stderr."""
    p = subprocess.run([mstz_bin(), *map(str, args)], cwd=cwd, capture_output=True, text=True)
    if p.returncode != 0:
        raise AssertionError(f"mstz {' '.join(map(str, args))} failed ({p.returncode}):\n{p.stderr}")
    return p


def point_json(*args) -> dict:
    return json.loads(run_mstz("point", "--json", *args).stdout)


@pytest.fixture(scope="session")
def library_path(tmp_path_factory) -> Path:
    """Three glasses, quenched fast (a few seconds)."""
    path = tmp_path_factory.mktemp("library") / "tests.mstzlib"
    run_mstz("library", "build", "--cells", 3, "--seed", 7, "--quench-rate", 0.05, "--out", path)
    return path


@pytest.fixture(scope="session")
def run_dir(tmp_path_factory, library_path) -> Path:
    """The cluster scene's cube sheared to 2 % and unloaded, with fields and snapshots."""
    out = tmp_path_factory.mktemp("run") / "shear"
    run_mstz(
        "run", "configs/cube-shear-clusters.toml", "--quiet", "--out", out,
        "--set", f"library={library_path}",
        "--set", "loading.program=[{strain=0.02},{stress_mpa=0.0}]",
        "--set", "output.fields_at=[0.01,0.02]",
        "--set", "diagnostics.at=[0.01,0.02]",
        "--set", "diagnostics.most_plastic=1",
    )
    return out
