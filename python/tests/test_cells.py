"""Library, Cell, relaxation, tangent and AQS from Python, against the mstz command (the same
Rust code through another door) and against physics: P = J σ F^-T, the relaxed tangent
against finite differences of the relaxed stress, the non-affine correction's sign."""

import threading

import numpy as np
import pytest

import mstz
from conftest import point_json, run_mstz

SHEAR = np.array([[1.0, 0.0, 0.03], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
VOIGT = [(0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1)]


def voigt(s):
    return np.array([s[i, j] for i, j in VOIGT])


def deform_arg(F):
    return ",".join(repr(float(x)) for x in np.asarray(F).reshape(9))


@pytest.fixture(scope="module")
def lib(library_path):
    return mstz.Library.load(library_path)


def test_library_holds_its_cells(lib, library_path):
    assert len(lib) == 3
    assert lib.info["spec"]["cells"] == 3
    assert [c.library_id for c in lib] == [0, 1, 2]
    assert np.array_equal(lib[-1].positions, lib.cell(2).positions)
    with pytest.raises(IndexError):
        lib.cell(3)
    c = lib.cell(0)
    assert c.positions.shape == (len(c), 3) and len(c) == 250
    assert set(np.unique(c.types)) == {0, 1} and np.sum(c.types == 1) == 50
    assert c.volume == pytest.approx(np.linalg.det(c.h), rel=1e-12)
    assert c.cutoff == "smooth" and c.mixture["name"] == "kob-andersen"
    assert str(library_path) in repr(c)


def test_energy_and_stress_match_the_command(lib, library_path):
    got = lib.cell(1).energy_stress(SHEAR)
    ref = point_json("--cell", "library:1", "--library", library_path, "--deform", deform_arg(SHEAR))
    assert got["energy_per_atom"] == pytest.approx(ref["energy_per_atom"], rel=1e-14, abs=0)
    np.testing.assert_allclose(voigt(got["cauchy"]), ref["stress"], rtol=1e-12, atol=1e-14)
    assert got["max_force"] == pytest.approx(ref["max_force"], rel=1e-12)
    assert got["forces"].shape == (250, 3)
    assert np.abs(got["forces"].sum(axis=0)).max() < 1e-10  # Newton's third law


@pytest.mark.parametrize("minimiser", ["newton", "lbfgs", "fire"])
def test_relaxation_matches_the_command(lib, library_path, minimiser):
    got = lib.cell(0).relax(SHEAR, minimiser=minimiser, ftol=1e-9)
    ref = point_json("--cell", "library:0", "--library", library_path, "--deform", deform_arg(SHEAR),
                     "--relax", "--minimiser", minimiser, "--ftol", "1e-9")
    assert got["converged"] and ref["converged"]
    assert got["evaluations"] == ref["force_evals"] and got["stop"] == ref["stop"]
    assert got["energy_per_atom"] == pytest.approx(ref["energy_per_atom"], rel=1e-14, abs=0)
    np.testing.assert_allclose(voigt(got["cauchy"]), ref["stress"], rtol=1e-12, atol=1e-14)
    assert got["max_force"] <= 1e-9


def test_first_piola_kirchhoff_is_j_sigma_f_inverse_transpose(lib):
    F = np.array([[1.02, 0.01, 0.03], [0.0, 0.99, -0.02], [0.01, 0.0, 1.01]])
    r = lib.cell(0).relax(F)
    expected = np.linalg.det(F) * r["cauchy"] @ np.linalg.inv(F).T
    np.testing.assert_allclose(r["pk1"], expected, rtol=1e-12, atol=1e-15)
    relaxed = r["cell"]
    np.testing.assert_allclose(relaxed.h, F @ lib.cell(0).h, rtol=1e-14)
    again = relaxed.energy_stress()
    assert again["max_force"] <= 1e-10
    np.testing.assert_allclose(again["cauchy"], r["cauchy"], rtol=1e-12, atol=1e-15)


def test_relaxed_tangent_is_the_derivative_of_the_relaxed_stress(lib):
    cell = lib.cell(0)
    C = cell.tangent()
    born = cell.tangent(born=True).reshape(9, 9)
    h = 1e-5
    for k, l in [(0, 2), (0, 0), (1, 2)]:
        dF = np.zeros((3, 3))
        dF[k, l] = h
        p_plus = cell.relax(np.eye(3) + dF, ftol=1e-12)["pk1"]
        p_minus = cell.relax(np.eye(3) - dF, ftol=1e-12)["pk1"]
        numeric = (p_plus - p_minus) / (2 * h)
        # central differences err by O(h²): ~1e-8 relative here, against O(1) for Born
        np.testing.assert_allclose(C[:, :, k, l], numeric, rtol=0, atol=5e-5)
        assert np.abs(born.reshape(3, 3, 3, 3)[:, :, k, l] - numeric).max() > 1.0
    # the non-affine correction Ξᵀ H⁻¹ Ξ / Ω0 is positive semidefinite
    correction = born - C.reshape(9, 9)
    assert np.linalg.eigvalsh(0.5 * (correction + correction.T)).min() > -1e-8
    assert correction.trace() > 0


def test_aqs_matches_the_command(lib, library_path, tmp_path):
    calls = []
    got = mstz.aqs(lib.cell(2), path="shear-xz", max=0.02, step=2e-3, progress=lambda *a: calls.append(a))
    out = tmp_path / "aqs.csv"
    run_mstz("aqs", "--cell", "library:2", "--library", library_path, "--path", "shear-xz",
             "--max", 0.02, "--step", 2e-3, "--out", out)
    header = out.read_text().splitlines()[0].split(",")
    assert tuple(header) == mstz.AQS_COLUMNS == tuple(got)
    ref = np.loadtxt(out, delimiter=",", skiprows=1)
    for k, name in enumerate(header):
        np.testing.assert_allclose(got[name], ref[:, k], rtol=1e-12, atol=1e-14, err_msg=name)
    assert [c[0] for c in calls] == list(range(1, 12)) and all(c[1] == 11 for c in calls)
    np.testing.assert_allclose([c[2] for c in calls], got["strain"])


def test_cyclic_aqs_returns_to_zero_strain(lib):
    got = mstz.aqs(lib.cell(0), path="cyclic-xz", max=0.01, step=5e-3)
    np.testing.assert_allclose(got["strain"], [0, 5e-3, 1e-2, 5e-3, 0, -5e-3, -1e-2, -5e-3, 0], atol=1e-15)
    assert got["plastic_event"].dtype == bool and got["force_evals"].dtype.kind == "i"


def test_callback_errors_propagate(lib):
    seen = []

    def stop(done, total, strain):
        seen.append(done)
        if done == 3:
            raise KeyError("enough")

    with pytest.raises(KeyError, match="enough"):
        mstz.aqs(lib.cell(0), max=0.05, step=1e-3, progress=stop)
    assert seen == [1, 2, 3]


def test_relaxation_releases_the_gil(lib):
    cell = lib.cell(0)
    big = np.array([[1.0, 0.0, 0.12], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])

    def work():
        for _ in range(3):
            cell.relax(big, minimiser="fire", ftol=1e-10)

    t = threading.Thread(target=work)
    count = 0
    t.start()
    while t.is_alive():
        count += 1
    t.join()
    # with the GIL held for the whole relaxations this loop could not run while they do
    assert count > 10_000, count


def test_bad_input_raises_with_the_rust_message(lib, tmp_path):
    cell = lib.cell(0)
    with pytest.raises(ValueError, match="det F"):
        cell.relax(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="crushed"):
        cell.energy_stress(np.diag([0.5, 0.5, 0.5]))
    with pytest.raises(ValueError, match="not finite"):
        cell.relax([[1, 0, np.nan], [0, 1, 0], [0, 0, 1]])
    with pytest.raises(ValueError, match="3×3"):
        cell.relax(np.eye(2))
    with pytest.raises(ValueError, match="unknown minimiser 'bfgs'"):
        cell.relax(minimiser="bfgs")
    with pytest.raises(ValueError, match="ftol"):
        cell.relax(ftol=0.0)
    with pytest.raises(ValueError, match="unknown AQS path"):
        mstz.aqs(cell, path="shear")
    with pytest.raises(ValueError, match="step"):
        mstz.aqs(cell, step=-1e-3)
    with pytest.raises(FileNotFoundError, match="missing.mstzlib"):
        mstz.Library.load(tmp_path / "missing.mstzlib")
    junk = tmp_path / "junk.mstzlib"
    junk.write_bytes(b"not a library at all, just some bytes" * 10)
    with pytest.raises(ValueError, match="junk.mstzlib"):
        mstz.Library.load(junk)
    bad = tmp_path / "bad.data"
    bad.write_text("LAMMPS data\n\n250 atoms\n2 atom types\n0 1 xlo xhi\n")
    with pytest.raises(ValueError, match="bad.data"):
        mstz.Cell.from_lammps(bad)
    with pytest.raises(ValueError, match="types"):
        mstz.Cell.from_arrays(np.eye(3) * 5, [0, 2], [[0, 0, 0], [1, 1, 1]])


def test_lammps_round_trip_keeps_energy_and_rotates_stress(lib, tmp_path):
    cell = lib.cell(1)
    path = tmp_path / "cell.data"
    R = cell.write_lammps(path)
    back = mstz.Cell.from_lammps(path)
    a, b = cell.energy_stress(), back.energy_stress()
    assert b["energy_per_atom"] == pytest.approx(a["energy_per_atom"], rel=1e-12)
    np.testing.assert_allclose(b["cauchy"], R @ a["cauchy"] @ R.T, atol=1e-10)
    assert back.h[1, 0] == 0 and back.h[2, 0] == 0 and back.h[2, 1] == 0  # restricted triclinic


def test_arrays_round_trip(lib):
    cell = lib.cell(2)
    copy = mstz.Cell.from_arrays(cell.h, cell.types, cell.positions)
    assert copy.energy_stress()["energy_per_atom"] == cell.energy_stress()["energy_per_atom"]


def test_ase_round_trip(lib):
    pytest.importorskip("ase")
    cell = lib.cell(0)
    atoms = cell.to_ase()
    assert len(atoms) == 250 and all(atoms.pbc)
    back = mstz.Cell.from_ase(atoms)
    np.testing.assert_array_equal(back.types, cell.types)
    assert back.energy_stress()["energy_per_atom"] == pytest.approx(cell.energy_stress()["energy_per_atom"], rel=1e-14)
    del atoms.arrays["mstz_type"]
    assert np.array_equal(mstz.Cell.from_ase(atoms).types, cell.types)
