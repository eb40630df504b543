//! Physics checks of the atomistic core: finite differences, periodic images, minimisers.
#![allow(clippy::needless_range_loop)]

mod common;

use common::{mat, reference_glass};
use nalgebra::{Matrix3, Vector3};

use mstz::atomistic::minimise::{MinimiseSettings, MinimiserKind, StopReason};
use mstz::atomistic::relax::relax_fixed_cell;
use mstz::atomistic::system::{DEFAULT_SKIN, first_piola_kirchhoff};
use mstz::atomistic::{
    CutoffKind, LennardJones, Mixture, PairPotential, Request, System, Workspace,
};

fn all_potentials() -> Vec<LennardJones> {
    [
        CutoffKind::Smooth,
        CutoffKind::Shifted,
        CutoffKind::Truncated,
    ]
    .into_iter()
    .map(|k| LennardJones::new(Mixture::kob_andersen(), k))
    .collect()
}

fn energy(pot: &LennardJones, sys: &System) -> f64 {
    let mut ws = Workspace::new(pot.cutoff(), DEFAULT_SKIN);
    let mut f = vec![[0.0; 3]; sys.len()];
    ws.evaluate_system(pot, sys, &mut f, Request::ALL).energy
}

/// Independent brute-force energy and virial: every image in a large block, no lists.
fn brute_force(pot: &LennardJones, sys: &System) -> (f64, Matrix3<f64>) {
    let h = sys.cell.matrix();
    let w = sys.cell.perpendicular_widths();
    let m: Vec<i32> = w
        .iter()
        .map(|wk| (pot.cutoff() / wk).ceil() as i32 + 1)
        .collect();
    let mut e = 0.0;
    let mut vir = Matrix3::zeros();
    let n = sys.len();
    for i in 0..n {
        for j in 0..n {
            for a in -m[0]..=m[0] {
                for b in -m[1]..=m[1] {
                    for c in -m[2]..=m[2] {
                        if i == j && a == 0 && b == 0 && c == 0 {
                            continue;
                        }
                        let shift = h * Vector3::new(a as f64, b as f64, c as f64);
                        let d = Vector3::from(sys.positions[j]) - Vector3::from(sys.positions[i])
                            + shift;
                        let pair = pot.pair_index(sys.types[i] as usize, sys.types[j] as usize);
                        let (pe, fpair) = pot.energy_fpair(pair, d.norm_squared());
                        e += 0.5 * pe;
                        vir -= 0.5 * fpair * d * d.transpose();
                    }
                }
            }
        }
    }
    (e, vir)
}

#[test]
fn forces_are_minus_energy_gradient() {
    let mut sys = reference_glass();
    // a general F so the forces are O(1) and the cell is not orthogonal
    sys.deform(&mat([
        1.02, 0.05, 0.13, -0.03, 0.97, 0.02, 0.04, -0.06, 1.01,
    ]))
    .unwrap();
    for pot in all_potentials() {
        let mut ws = Workspace::new(pot.cutoff(), DEFAULT_SKIN);
        let mut f = vec![[0.0; 3]; sys.len()];
        ws.evaluate_system(&pot, &sys, &mut f, Request::ALL);
        let h = 1e-5;
        for &atom in &[0usize, 17, 123, 249] {
            for c in 0..3 {
                let mut p = sys.clone();
                p.positions[atom][c] += h;
                let mut m = sys.clone();
                m.positions[atom][c] -= h;
                let fd = -(energy(&pot, &p) - energy(&pot, &m)) / (2.0 * h);
                let an = f[atom][c];
                // the truncated potential's energy jumps at the cutoff; skip atoms that
                // straddle it in this displacement (the comparison is then meaningless)
                let tol = 1e-5 * an.abs().max(1.0);
                if pot.cutoff_kind() != CutoffKind::Truncated {
                    assert!(
                        (fd - an).abs() < tol,
                        "{:?} atom {atom} comp {c}: fd {fd} vs {an}",
                        pot.cutoff_kind()
                    );
                } else if (fd - an).abs() >= tol {
                    // a jump would be of order V(r_c)/h ≈ 1e2 or more
                    assert!(
                        (fd - an).abs() > 1.0,
                        "truncated: small mismatch {fd} vs {an}"
                    );
                }
            }
        }
    }
}

#[test]
fn first_piola_kirchhoff_is_energy_derivative_wrt_f() {
    let sys0 = reference_glass();
    let omega0 = sys0.cell.volume();
    let f0 = mat([1.03, 0.02, 0.11, -0.04, 0.98, 0.03, 0.05, -0.02, 0.99]);
    for pot in all_potentials().into_iter().take(2) {
        let mut sys = sys0.clone();
        sys.deform(&f0).unwrap();
        let mut ws = Workspace::new(pot.cutoff(), DEFAULT_SKIN);
        let mut f = vec![[0.0; 3]; sys.len()];
        let ev = ws.evaluate_system(&pot, &sys, &mut f, Request::ALL);
        let sigma = ev.cauchy_stress(&sys.cell);
        let p = first_piola_kirchhoff(&sigma, &f0).unwrap();
        let h = 1e-6;
        let scale = p.abs().max();
        for a in 0..3 {
            for b in 0..3 {
                let mut e_ab = Matrix3::zeros();
                e_ab[(a, b)] = h;
                let mut plus = sys0.clone();
                plus.deform(&(f0 + e_ab)).unwrap();
                let mut minus = sys0.clone();
                minus.deform(&(f0 - e_ab)).unwrap();
                let fd = (energy(&pot, &plus) - energy(&pot, &minus)) / (2.0 * h) / omega0;
                assert!(
                    (fd - p[(a, b)]).abs() < 1e-6 * scale,
                    "{:?} P[{a}{b}]: fd {fd} vs {}",
                    pot.cutoff_kind(),
                    p[(a, b)]
                );
            }
        }
    }
}

#[test]
fn periodic_images_are_all_found_in_thin_cells() {
    let cases = [
        (
            "sheared gamma=1",
            mat([1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]),
        ),
        (
            "compressed 30%",
            mat([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.7]),
        ),
        (
            "thinned to 0.35",
            mat([1.0, 0.0, 0.0, 0.0, 0.35, 0.0, 0.0, 0.0, 1.0]),
        ),
        (
            "general",
            mat([1.1, 0.7, -0.4, 0.1, 0.8, 0.6, 0.0, -0.2, 0.75]),
        ),
    ];
    let pot = LennardJones::kob_andersen_smooth();
    for (name, f) in cases {
        let mut sys = reference_glass();
        sys.deform(&f).unwrap();
        let w = sys.cell.perpendicular_widths();
        assert!(
            w.iter().any(|&x| x < 2.0 * (pot.cutoff() + DEFAULT_SKIN)),
            "{name}: widths {w:?} do not exercise the image search"
        );
        let mut ws = Workspace::new(pot.cutoff(), DEFAULT_SKIN);
        let mut forces = vec![[0.0; 3]; sys.len()];
        let ev = ws.evaluate_system(&pot, &sys, &mut forces, Request::ALL);
        let (e_ref, vir_ref) = brute_force(&pot, &sys);
        assert!(
            (ev.energy - e_ref).abs() < 1e-10 * e_ref.abs(),
            "{name}: energy {} vs brute force {e_ref}",
            ev.energy
        );
        assert!(
            (ev.virial - vir_ref).abs().max() < 1e-10 * vir_ref.abs().max(),
            "{name}: virial differs from brute force"
        );
        // Newton's third law across images: total force vanishes
        let total: Vector3<f64> = forces.iter().map(|f| Vector3::from(*f)).sum();
        let scale: f64 = forces.iter().map(|f| Vector3::from(*f).norm()).sum();
        assert!(
            total.norm() < 1e-13 * scale,
            "{name}: net force {total} (sum |f| {scale})"
        );
    }
}

#[test]
fn rigid_rotation_leaves_energy_and_rotates_stress() {
    let pot = LennardJones::kob_andersen_smooth();
    let mut sys = reference_glass();
    sys.deform(&mat([1.0, 0.0, 0.1, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]))
        .unwrap();
    let rot = nalgebra::Rotation3::from_euler_angles(0.3, -1.1, 2.0).into_inner();
    let mut rotated = sys.clone();
    rotated.deform(&rot).unwrap();
    let mut ws = Workspace::new(pot.cutoff(), DEFAULT_SKIN);
    let mut f = vec![[0.0; 3]; sys.len()];
    let a = ws.evaluate_system(&pot, &sys, &mut f, Request::ALL);
    let mut ws2 = Workspace::new(pot.cutoff(), DEFAULT_SKIN);
    let b = ws2.evaluate_system(&pot, &rotated, &mut f, Request::ALL);
    assert!((a.energy - b.energy).abs() < 1e-10 * a.energy.abs());
    let sa = rot * a.cauchy_stress(&sys.cell) * rot.transpose();
    let sb = b.cauchy_stress(&rotated.cell);
    assert!((sa - sb).abs().max() < 1e-10);
}

#[test]
fn minimisers_agree_after_a_small_shear() {
    let pot = LennardJones::kob_andersen_smooth();
    let mut start = reference_glass();
    start
        .deform(&mat([1.0, 0.0, 1e-3, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]))
        .unwrap();
    let settings = MinimiseSettings {
        ftol: 1e-10,
        ..Default::default()
    };
    let mut results = Vec::new();
    for kind in MinimiserKind::all() {
        let mut sys = start.clone();
        let mut ws = Workspace::new(pot.cutoff(), DEFAULT_SKIN);
        let mut m = kind.build();
        let report = relax_fixed_cell(&pot, &mut sys, &mut ws, m.as_mut(), &settings);
        assert_eq!(report.stop, StopReason::Converged, "{kind:?}: {report:?}");
        assert!(report.max_force <= 1e-10);
        assert!(report.final_energy < report.initial_energy);
        results.push((kind, report.final_energy / sys.len() as f64));
    }
    let e0 = results[0].1;
    for (kind, e) in &results {
        assert!((e - e0).abs() < 1e-10, "{kind:?}: {e} vs cg {e0}");
    }
}

#[test]
fn nonconvergence_is_reported() {
    let pot = LennardJones::kob_andersen_smooth();
    let mut sys = reference_glass();
    sys.deform(&mat([1.0, 0.0, 0.05, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]))
        .unwrap();
    let settings = MinimiseSettings {
        ftol: 1e-10,
        max_iterations: 5,
        ..Default::default()
    };
    for kind in MinimiserKind::all() {
        let mut s = sys.clone();
        let mut ws = Workspace::new(pot.cutoff(), DEFAULT_SKIN);
        let report = relax_fixed_cell(&pot, &mut s, &mut ws, kind.build().as_mut(), &settings);
        assert_eq!(report.stop, StopReason::MaxIterations, "{kind:?}");
        assert!(report.max_force > 1e-10);
    }
}

#[test]
fn workspace_hessian_is_the_force_derivative_with_a_reused_list() {
    use mstz::atomistic::elastic::lifted_hessian;
    let mut sys = reference_glass();
    sys.deform(&mat([1.01, 0.03, 0.0, -0.02, 0.99, 0.01, 0.0, 0.02, 1.0]))
        .unwrap();
    let pot = LennardJones::new(Mixture::kob_andersen(), CutoffKind::Smooth);
    let mut ws = Workspace::new(pot.cutoff(), DEFAULT_SKIN);
    let mut f = vec![[0.0; 3]; sys.len()];
    // build the list, then move the atoms a little: the Hessian must use the kept list
    ws.evaluate_system(&pot, &sys, &mut f, Request::ALL);
    for (i, r) in sys.positions.iter_mut().enumerate() {
        r[i % 3] += 0.02 * ((i % 7) as f64 / 7.0 - 0.5);
    }
    let evaluations = ws.evaluations;
    let h = ws.lifted_hessian(&pot, &sys.cell, &sys.types, &sys.positions);
    assert_eq!(
        ws.evaluations, evaluations,
        "a Hessian is not a force evaluation"
    );
    let fresh = lifted_hessian(&pot, &sys.cell, &sys.types, &sys.positions);
    let scale = fresh.amax();
    assert!(
        (&h - &fresh).amax() <= 1e-12 * scale,
        "kept-list Hessian differs from a fresh one by {}",
        (&h - &fresh).amax()
    );
    // columns against central differences of the forces (the lift adds λ/N per block)
    let n = sys.len();
    let lambda = fresh.diagonal().mean().abs().max(1.0) / n as f64;
    let step = 1e-6;
    for &(atom, c) in &[(0usize, 0usize), (77, 1), (249, 2)] {
        let mut p = sys.clone();
        p.positions[atom][c] += step;
        let mut m = sys.clone();
        m.positions[atom][c] -= step;
        let (mut fp, mut fm) = (vec![[0.0; 3]; n], vec![[0.0; 3]; n]);
        ws.evaluate_system(&pot, &p, &mut fp, Request::ALL);
        ws.evaluate_system(&pot, &m, &mut fm, Request::ALL);
        for b in 0..n {
            for q in 0..3 {
                let fd = -(fp[b][q] - fm[b][q]) / (2.0 * step);
                let lift = if q == c { lambda } else { 0.0 };
                let an = h[(3 * b + q, 3 * atom + c)] - lift;
                assert!(
                    (fd - an).abs() < 1e-5 * scale,
                    "H[{b}.{q}, {atom}.{c}] = {an}, finite difference {fd}"
                );
            }
        }
    }
}

#[test]
fn single_precision_lower_hessian_is_the_double_one() {
    use mstz::atomistic::elastic::lifted_hessian;
    let mut sys = reference_glass();
    sys.deform(&mat([1.02, 0.01, 0.0, 0.0, 0.99, -0.03, 0.01, 0.0, 1.0]))
        .unwrap();
    let pot = LennardJones::new(Mixture::kob_andersen(), CutoffKind::Smooth);
    let mut ws = Workspace::new(pot.cutoff(), DEFAULT_SKIN);
    let lower = ws.lifted_hessian_lower_f32(&pot, &sys.cell, &sys.types, &sys.positions);
    let full = lifted_hessian(&pot, &sys.cell, &sys.types, &sys.positions);
    let scale = full.amax();
    let dim = full.nrows();
    assert_eq!((lower.nrows(), lower.ncols()), (dim, dim));
    let mut worst: f64 = 0.0;
    for j in 0..dim {
        for i in 0..dim {
            let v = lower[(i, j)] as f64;
            if i >= j {
                worst = worst.max((v - full[(i, j)]).abs());
            } else {
                assert_eq!(v, 0.0, "upper triangle entry ({i}, {j}) written");
            }
        }
    }
    assert!(
        worst <= 1e-6 * scale,
        "single-precision lower triangle differs by {worst} (scale {scale})"
    );
}

#[test]
fn stale_newton_beats_lbfgs_from_a_stale_factor() {
    use mstz::atomistic::minimise::{Lbfgs, StaleNewton};
    // A factor made at one strain and reused 1 % of shear later, as a point's kept factor is
    // after a served gap (far enough that the Hessian on the way may be indefinite): the
    // preconditioned steps must reach a minimum in fewer evaluations than L-BFGS.
    let pot = LennardJones::new(Mixture::kob_andersen(), CutoffKind::Smooth);
    let settings = MinimiseSettings {
        ftol: 1e-9,
        ..Default::default()
    };
    let mut sys = reference_glass();
    sys.deform(&mat([1.0, 0.0, 0.0, 0.0, 1.005, 0.0, 0.0, 0.0, 1.0]))
        .unwrap();
    let mut ws = Workspace::new(pot.cutoff(), DEFAULT_SKIN);
    let mut first = StaleNewton::default();
    let r = relax_fixed_cell(&pot, &mut sys, &mut ws, &mut first, &settings);
    assert!(r.stop.is_converged(), "{r:?}");
    let factor = first.into_factor().expect("a factor at the minimum");
    for shear in [3e-3, 1e-2] {
        let mut start = sys.clone();
        start
            .deform(&mat([1.0, shear, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]))
            .unwrap();
        let mut a = start.clone();
        let mut newton = StaleNewton::with_factor(Some(factor.clone()));
        let rn = relax_fixed_cell(&pot, &mut a, &mut ws, &mut newton, &settings);
        let mut b = start.clone();
        let rl = relax_fixed_cell(&pot, &mut b, &mut ws, &mut Lbfgs::default(), &settings);
        assert!(rn.stop.is_converged(), "shear {shear}: {rn:?}");
        assert!(rl.stop.is_converged(), "shear {shear}: {rl:?}");
        assert!(
            rn.evaluations < rl.evaluations,
            "shear {shear}: newton {} evaluations, lbfgs {}",
            rn.evaluations,
            rl.evaluations
        );
    }
}

/// Every minimiser at the edges of the states a run allows (det F down to 0.2, large tilts):
/// no runaway, no pair lost (the list's energy at the end is the brute-force one), never
/// uphill, and the minimisers' energies close to one another (different minima of one
/// glass differ by a few hundredths of ε per atom; FIRE's half step back once flung the atoms
/// apart, to −0.04 ε per atom at shear 3 where the others end near −6.4).
#[test]
fn every_minimiser_stays_sane_at_the_bounds_of_f() {
    let cases = [
        (
            "det F = 0.2, isotropic",
            mat([0.5848, 0.0, 0.0, 0.0, 0.5848, 0.0, 0.0, 0.0, 0.5848]),
        ),
        (
            "det F = 0.2, uniaxial",
            mat([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.2]),
        ),
        (
            "shear 3",
            mat([1.0, 0.0, 3.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]),
        ),
        (
            "shear 2 and stretch",
            mat([1.4, 2.0, 0.0, 0.0, 0.9, -1.5, 0.0, 0.0, 1.1]),
        ),
    ];
    let pot = LennardJones::kob_andersen_smooth();
    let settings = MinimiseSettings {
        ftol: 1e-8,
        max_iterations: 3000,
        max_evaluations: 6000,
        ..Default::default()
    };
    for (name, f) in cases {
        let mut start = reference_glass();
        start.deform(&f).unwrap();
        let mut energies = Vec::new();
        for kind in MinimiserKind::all() {
            let mut sys = start.clone();
            let mut ws = Workspace::new(pot.cutoff(), DEFAULT_SKIN);
            let report =
                relax_fixed_cell(&pot, &mut sys, &mut ws, kind.build().as_mut(), &settings);
            assert!(!report.stop.is_broken(), "{name}, {kind:?}: {report:?}");
            let e = energy(&pot, &sys);
            let (e_ref, _) = brute_force(&pot, &sys);
            assert!(
                e.is_finite() && (e - e_ref).abs() <= 1e-10 * e_ref.abs().max(1.0),
                "{name}, {kind:?}: list energy {e} against brute force {e_ref}"
            );
            assert!(
                e <= report.initial_energy * (1.0 + 1e-12 * report.initial_energy.signum()),
                "{name}, {kind:?}: uphill from {} to {e}",
                report.initial_energy
            );
            energies.push((kind, e / sys.len() as f64));
        }
        let lowest = energies.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
        for (kind, e) in &energies {
            // (at 5× compression none converges in the budget: 5 % apart there)
            assert!(
                e - lowest < 0.2 + 0.05 * lowest.abs(),
                "{name}, {kind:?}: {e} ε per atom, the lowest minimiser {lowest}"
            );
        }
    }
}

/// A triclinic box tilted by whole box lengths is the same lattice (LAMMPS flips such a box):
/// read back, its energy is the unflipped one's, where the raw cell's widths had nearly
/// vanished.
#[test]
fn a_data_file_tilted_by_whole_box_lengths_is_the_same_glass() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/ka250_glass.data");
    let pot = LennardJones::kob_andersen_smooth();
    let plain = mstz::io::lammps_data::read_data_file(&path, 2).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let h = plain.cell.matrix();
    let (lx, ly) = (h[(0, 0)], h[(1, 1)]);
    let (xy, xz, yz) = (h[(0, 1)], h[(0, 2)], h[(1, 2)]);
    // c + 3b − 40a and b + 7a: the same lattice, skewed by tens of box lengths
    let (xy2, xz2, yz2) = (xy + 7.0 * lx, xz + 3.0 * xy - 40.0 * lx, yz + 3.0 * ly);
    let tilted = text
        .lines()
        .map(|l| match l.ends_with("xy xz yz") {
            true => format!("{xy2:e} {xz2:e} {yz2:e} xy xz yz"),
            false => l.to_string(),
        })
        .collect::<Vec<_>>()
        .join("\n");
    let dir = common::scratch("tilted-data");
    let tilted_path = dir.join("tilted.data");
    std::fs::write(&tilted_path, tilted).unwrap();
    let reduced = mstz::io::lammps_data::read_data_file(&tilted_path, 2).unwrap();
    let (e0, e1) = (energy(&pot, &plain), energy(&pot, &reduced));
    assert!((e0 - e1).abs() < 1e-9 * e0.abs(), "{e0} against {e1}");
    assert!((reduced.cell.volume() - plain.cell.volume()).abs() < 1e-9 * plain.cell.volume());
}
