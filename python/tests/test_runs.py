"""read_run on a run the mstz command made: tables, summary, field series and snapshots."""

import json

import numpy as np
import pytest

import mstz


def test_tables_and_summary(run_dir):
    run = mstz.read_run(run_dir)
    ss = run["stress_strain"]
    ref = np.genfromtxt(run_dir / "stress_strain.csv", delimiter=",", names=True)
    assert list(ss) == list(ref.dtype.names)
    for name in ss:
        np.testing.assert_array_equal(ss[name], ref[name])
    assert run["summary"] == json.loads((run_dir / "summary.json").read_text())
    assert run["summary"]["status"] == "completed"
    assert run["final_stress"] is not None and len(run["final_stress"]["element"]) == 48


def test_field_series(run_dir):
    run = mstz.read_run(run_dir)
    f = run["fields"]
    steps = f["step"]
    assert len(steps) >= 2 and np.all(np.diff(steps) > 0)
    assert f["points"].shape == (27, 3) and f["tets"].shape == (48, 4)
    F = f["cell_data"]["F"]
    assert F.shape == (len(steps), 48, 3, 3)
    assert np.all(np.linalg.det(F) > 0)
    assert f["point_data"]["displacement_m"].shape == (len(steps), 27, 3)
    ss = run["stress_strain"]
    for k, step in enumerate(steps):
        row = np.flatnonzero(ss["step"] == step)
        assert len(row) == 1
        assert f["nominal_strain"][k] == ss["nominal_strain"][row[0]]
    # the frames were recorded where asked, at 1 % and 2 % strain
    assert f["nominal_strain"][0] == pytest.approx(0.01, abs=2e-3)
    light = mstz.read_run(run_dir, fields=False)["fields"]
    assert "cell_data" not in light and light["files"] == f["files"]


def test_cluster_snapshots(run_dir):
    clusters = mstz.read_run(run_dir)["clusters"]
    assert clusters is not None and clusters["cells"]
    followed = clusters["cells"][0]
    assert followed["element"] == 0 and followed["types"].shape == (250,)
    frames = followed["frames"]
    # the reference, then each crossing of 1 % and 2 %: up, and down again as it unloads
    strains = [fr["nominal_strain"] for fr in frames]
    assert strains[0] == 0 and len(frames) == 5, strains
    np.testing.assert_allclose(strains[1:], [0.01, 0.02, 0.02, 0.01], atol=1e-3)
    np.testing.assert_array_equal(frames[0]["F"], np.eye(3))
    for fr in frames:
        assert fr["scaled"].shape == (250, 3)
        assert fr["scaled"].min() >= 0 and fr["scaled"].max() < 1


def test_a_damaged_run_is_refused_naming_the_file(run_dir, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(run_dir, copy)
    csv = copy / "stress_strain.csv"
    lines = csv.read_text().splitlines()
    lines[3] = lines[3].replace(",", ",x", 1)
    csv.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match=r"stress_strain.csv, line 4"):
        mstz.read_run(copy)
    shutil.copy(run_dir / "stress_strain.csv", csv)
    (copy / "summary.json").write_text('{"title": 3}')
    with pytest.raises(ValueError, match="summary.json"):
        mstz.read_run(copy)
    with pytest.raises(FileNotFoundError, match="stress_strain.csv"):
        mstz.read_run(tmp_path / "nothing-here")
