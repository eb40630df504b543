//! Parity with LAMMPS (Debian package `lammps`, installed by scripts/test.sh): the same
//! configuration and potential must give the same energy and stress to 1e-9 relative, and
//! a minimisation from the same start must reach the same energy to 1e-8 per atom.

mod common;

use std::path::Path;

use common::{mat, reference_glass, rel_diff, run_lammps, scratch};
use nalgebra::Matrix3;

use mstz::atomistic::minimise::{MinimiseSettings, MinimiserKind, StopReason};
use mstz::atomistic::relax::relax_fixed_cell;
use mstz::atomistic::system::DEFAULT_SKIN;
use mstz::atomistic::{
    CutoffKind, LennardJones, Mixture, PairPotential, Request, System, Workspace,
};

fn evaluate(pot: &LennardJones, sys: &System) -> (f64, Matrix3<f64>) {
    let mut ws = Workspace::new(pot.cutoff(), DEFAULT_SKIN);
    let mut f = vec![[0.0; 3]; sys.len()];
    let ev = ws.evaluate_system(pot, sys, &mut f, Request::ALL);
    (ev.energy / sys.len() as f64, ev.cauchy_stress(&sys.cell))
}

fn configurations() -> Vec<(&'static str, System)> {
    let glass = reference_glass();
    let mut general = glass.clone();
    // strong general F: rotation, shear and stretch together
    general
        .deform(&mat([
            1.08, 0.21, -0.15, -0.12, 0.93, 0.18, 0.09, -0.07, 1.05,
        ]))
        .unwrap();
    let mut sheared = glass.clone();
    // widths below 2 r_c: minimum image would be wrong
    sheared
        .deform(&mat([1.0, 0.0, 0.9, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]))
        .unwrap();
    let mut compressed = glass.clone();
    compressed
        .deform(&mat([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.7]))
        .unwrap();
    vec![
        ("quenched glass", glass),
        ("general F", general),
        ("shear 0.9 (past minimum image)", sheared),
        ("compressed 30% (past minimum image)", compressed),
    ]
}

#[test]
fn energy_and_stress_match_lammps_for_every_cutoff_treatment() {
    for kind in [
        CutoffKind::Smooth,
        CutoffKind::Shifted,
        CutoffKind::Truncated,
    ] {
        let pot = LennardJones::new(Mixture::kob_andersen(), kind);
        for (k, (name, sys)) in configurations().into_iter().enumerate() {
            let w = sys.cell.perpendicular_widths();
            if name.contains("past minimum image") {
                assert!(w.iter().any(|&x| x < 2.0 * pot.cutoff()), "{name}: {w:?}");
            }
            let dir = scratch(&format!("parity-{}-{k}", kind.name()));
            let lmp = run_lammps(&sys, &pot, "run 0", &dir);
            let (e, sigma) = evaluate(&pot, &sys);
            let de = (e - lmp.energy_per_atom).abs() / e.abs();
            assert!(
                de < 1e-9,
                "{kind:?} {name}: energy {e} vs LAMMPS {}",
                lmp.energy_per_atom
            );
            // stress scale: the largest component, or 1 for the (nearly) stress-free glass
            let scale = sigma.abs().max().max(1.0);
            let ds = rel_diff(&sigma, &lmp.stress, scale);
            assert!(
                ds < 1e-9,
                "{kind:?} {name}: stress differs by {ds:e}\nmstz  {sigma}\nlammps {}",
                lmp.stress
            );
        }
    }
}

#[test]
fn paper_literal_mixture_matches_lammps() {
    let pot = LennardJones::new(Mixture::paper_literal(), CutoffKind::Smooth);
    let (_, sys) = configurations().swap_remove(1);
    let dir = scratch("parity-paper-literal");
    let lmp = run_lammps(&sys, &pot, "run 0", &dir);
    let (e, sigma) = evaluate(&pot, &sys);
    assert!((e - lmp.energy_per_atom).abs() < 1e-9 * e.abs());
    assert!(rel_diff(&sigma, &lmp.stress, sigma.abs().max()) < 1e-9);
}

#[test]
fn minimisation_reaches_the_lammps_minimum() {
    let pot = LennardJones::kob_andersen_smooth();
    let mut start = reference_glass();
    start
        .deform(&mat([1.0, 0.0, 2e-3, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]))
        .unwrap();
    let dir = scratch("parity-minimize");
    let lmp = run_lammps(
        &start,
        &pot,
        "min_style cg\nmin_modify norm max\nminimize 0 1e-10 100000 100000",
        &dir,
    );
    for kind in MinimiserKind::all() {
        let mut sys = start.clone();
        let mut ws = Workspace::new(pot.cutoff(), DEFAULT_SKIN);
        let settings = MinimiseSettings {
            ftol: 1e-10,
            ..Default::default()
        };
        let report = relax_fixed_cell(&pot, &mut sys, &mut ws, kind.build().as_mut(), &settings);
        assert_eq!(report.stop, StopReason::Converged, "{kind:?}");
        let e = report.final_energy / sys.len() as f64;
        assert!(
            (e - lmp.energy_per_atom).abs() < 1e-8,
            "{kind:?}: {e} vs LAMMPS {}",
            lmp.energy_per_atom
        );
        let (_, sigma) = evaluate(&pot, &sys);
        assert!(
            rel_diff(&sigma, &lmp.stress, sigma.abs().max()) < 1e-6,
            "{kind:?}: relaxed stress {sigma} vs LAMMPS {}",
            lmp.stress
        );
    }
}

/// The LAMMPS dumps of the cluster report (`clusters/dumps/`) are read by LAMMPS's own
/// `read_dump` as the same configuration: a general cell (rotated into LAMMPS's restricted
/// triclinic frame by the writer) with unwrapped positions, some atoms several boxes away,
/// gives the same energy and pressure as mstz's evaluation of the original.
#[test]
fn lammps_reads_our_dumps_as_the_same_configuration() {
    use mstz::io::lammps_dump::{DumpFrame, write_dump};
    use nalgebra::Vector3;
    let pot = LennardJones::new(Mixture::kob_andersen(), CutoffKind::Smooth);
    let base = reference_glass();
    let mut sys = base.clone();
    sys.deform(&mat([
        1.08, 0.21, -0.15, -0.12, 0.93, 0.18, 0.09, -0.07, 1.05,
    ]))
    .unwrap();
    let h = *sys.cell.matrix();
    let positions: Vec<Vector3<f64>> = sys
        .positions
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let shift = Vector3::new((i % 3) as f64 - 1.0, (i % 5) as f64 - 2.0, (i % 2) as f64);
            Vector3::from(*p) + h * shift
        })
        .collect();
    let dir = scratch("dump-parity");
    let dump = dir.join("frame.dump");
    let d2 = vec![0.0; sys.len()];
    write_dump(
        &dump,
        &DumpFrame {
            timestep: 7,
            h,
            types: &sys.types,
            positions: &positions,
            columns: &[("d2min", d2)],
        },
    )
    .unwrap();
    // LAMMPS starts from the undeformed glass and replaces box and positions from the dump.
    let lmp = run_lammps(
        &base,
        &pot,
        &format!("read_dump {} 7 x y z box yes", dump.display()),
        &dir,
    );
    let (e, s) = evaluate(&pot, &sys);
    let de = (lmp.energy_per_atom - e).abs() / e.abs();
    assert!(de < 1e-10, "energy {e} vs LAMMPS {}", lmp.energy_per_atom);
    let (p_mstz, p_lmp) = (-s.trace() / 3.0, -lmp.stress.trace() / 3.0);
    assert!(
        (p_mstz - p_lmp).abs() < 1e-9 * s.abs().max(),
        "pressure {p_mstz} vs LAMMPS {p_lmp}"
    );
}

/// scripts/quench-glass.lmp quenches a glass with mstz's potential (fast, for the test) and
/// writes a data file `mstz library import` takes: the imported cell, relaxed by mstz at the
/// file's cell, has LAMMPS's energy of its inherent structure.
#[test]
fn a_glass_quenched_by_the_shipped_lammps_input_imports_with_its_energy() {
    let dir = scratch("quench-glass");
    let data = dir.join("glass.data");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/quench-glass.lmp");
    let out = std::process::Command::new(common::lammps_binary())
        .args(["-in", script.to_str().unwrap(), "-log", "none", "-nocite"])
        .args(["-var", "seed", "7", "-var", "rate", "0.1"])
        .args(["-var", "out", data.to_str().unwrap()])
        .current_dir(&dir)
        .output()
        .expect("LAMMPS runs");
    let log = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "LAMMPS failed:\n{log}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lammps: f64 = log
        .lines()
        .find_map(|l| l.strip_prefix("QUENCHED "))
        .unwrap_or_else(|| panic!("no QUENCHED line:\n{log}"))
        .trim()
        .parse()
        .expect("an energy");
    let lib = dir.join("glass.mstzlib");
    let (ok, _, err) = common::mstz(&[
        "library",
        "import",
        data.to_str().unwrap(),
        "--out",
        lib.to_str().unwrap(),
    ]);
    assert!(ok, "import failed: {err}");
    let (ok, listing, err) = common::mstz(&[
        "library",
        "list",
        "--library",
        lib.to_str().unwrap(),
        "--json",
    ]);
    assert!(ok, "{err}");
    let listing: serde_json::Value = serde_json::from_str(&listing).expect("JSON");
    let mstz = listing["cells"][0]["energy_per_atom"]
        .as_f64()
        .expect("an energy");
    // a glass, not a gas or a crystal's energy
    assert!(lammps < -6.0 && lammps > -7.5, "LAMMPS {lammps}");
    assert!(
        (mstz - lammps).abs() < 1e-8,
        "mstz {mstz} against LAMMPS {lammps} per atom"
    );
}
