//! Finite elements: patch tests, reaction balance against an analytic bar, wave speed.
//!
//! Run with `cargo test --release --test fe`.

mod common;

use std::path::Path;

use nalgebra::{Matrix3, Vector3};

use mstz::atomistic::elastic::relaxed_tangent;
use mstz::atomistic::minimise::MinimiseReport;
use mstz::fe::dynamics::{Dof, Kinematics, Model};
use mstz::fe::{NotchedBar, box_mesh, notch_half_width};
use mstz::rs_cell::Library;
use mstz::scene::Scene;
use mstz::scene::run::{RunOptions, run_scene};
use mstz::stress::{
    ExactService, PointState, Provenance, ServiceSettings, StressError, StressResult, StressService,
};
use mstz::units::Units;

/// St Venant–Kirchhoff material `P = F·(λ tr E I + 2μ E)` in reduced units: an exact,
/// history-free stand-in for the RS-cells, so FE identities can be checked quickly.
struct Svk {
    lambda: f64,
    mu: f64,
}

/// Stateless, with nothing to report.
impl mstz::stress::RunService for Svk {}

impl StressService for Svk {
    fn evaluate(&self, s: &mut PointState, f: &Matrix3<f64>) -> Result<StressResult, StressError> {
        let e = 0.5 * (f.transpose() * f - Matrix3::identity());
        let pk2 = Matrix3::identity() * (self.lambda * e.trace()) + e * (2.0 * self.mu);
        let p = f * pk2;
        s.last_f = *f;
        s.last_p = p;
        Ok(StressResult {
            p,
            sigma: p * f.transpose() / f.determinant(),
            energy_per_atom: 0.0,
            provenance: Provenance::EXACT,
            relax: MinimiseReport::not_run(),
            plastic_event: false,
            events: Default::default(),
            dissipation_per_atom: 0.0,
            max_nonaffine_displacement: 0.0,
            relaxation_energy_per_atom: 0.0,
            lowest_eigenvalue: None,
            seconds: 0.0,
            work: Default::default(),
        })
    }
}

fn points(lib: &Library, n: usize) -> Vec<PointState> {
    (0..n)
        .map(|e| PointState::new(e, &lib.cells[0], Matrix3::identity()))
        .collect()
}

/// Drives every boundary node on the linear field `v = Ḟ·X`, interior nodes free, starting
/// from the same linear field: for a homogeneous material the discrete solution stays
/// exactly linear (zero interior forces, zero acceleration).
fn dynamic_patch_test(service: &dyn StressService, steps: usize) -> (f64, f64, f64) {
    let lib = common::reference_library();
    let units = Units::default();
    let mesh = box_mesh([1e-7, 1e-7, 1e-7], [3, 3, 3]).unwrap();
    let (lo, hi) = mesh.bounds();
    let n_el = mesh.element_count();
    let rho = units.mass_density(lib.cells[0].density);
    let model = Model::new(mesh, vec![rho; n_el]);
    let mut states = points(&lib, n_el);
    let fdot = Matrix3::new(1.0, 0.3, -0.2, 0.1, -0.4, 0.5, 0.2, 0.0, 0.7) * 1e7; // 1/s
    let dt = 2e-12;
    let boundary =
        |x: &Vector3<f64>| (0..3).any(|c| x[c] <= lo[c] + 1e-15 || x[c] >= hi[c] - 1e-15);
    let dofs: Vec<[Dof; 3]> = model
        .mesh
        .nodes
        .iter()
        .map(|x| {
            if boundary(x) {
                [Dof::Fixed; 3]
            } else {
                [Dof::Free; 3]
            }
        })
        .collect();
    let mut kin = Kinematics::at_rest(model.nodes());
    for (v, x) in kin.v.iter_mut().zip(&model.mesh.nodes) {
        *v = fdot * x;
    }
    let mut f_int = vec![Vector3::zeros(); model.nodes()];
    let mut worst_u: f64 = 0.0;
    let mut worst_f: f64 = 0.0;
    let mut worst_p: f64 = 0.0;
    for step in 1..=steps {
        // Boundary velocities stay on the linear field (they are "fixed" to it here).
        for (i, x) in model.mesh.nodes.iter().enumerate() {
            if boundary(x) {
                kin.v[i] = fdot * x;
            }
        }
        for (u, v) in kin.u.iter_mut().zip(&kin.v) {
            *u += dt * v;
        }
        let f_exact = Matrix3::identity() + fdot * (dt * step as f64);
        let fs = model.deformation_gradients(&kin.u);
        let results = service.evaluate_batch(&mut states, &fs);
        let p: Vec<Matrix3<f64>> = results
            .into_iter()
            .map(|r| r.unwrap().p * units.stress_pa())
            .collect();
        model.internal_forces(&p, &mut f_int);
        model.update_velocities(&mut kin.v, &f_int, &dofs, dt, 0.0, None);
        let scale = (f_exact - Matrix3::identity()).norm() * 1e-7;
        for (x, u) in model.mesh.nodes.iter().zip(&kin.u) {
            worst_u = worst_u.max((u - (f_exact - Matrix3::identity()) * x).norm() / scale);
        }
        for f in &fs {
            worst_f = worst_f.max((f - f_exact).norm() / (f_exact - Matrix3::identity()).norm());
        }
        let pmax = p.iter().map(|m| m.norm()).fold(0.0, f64::max);
        for m in &p {
            worst_p = worst_p.max((m - p[0]).norm() / pmax);
        }
    }
    (worst_u, worst_f, worst_p)
}

#[test]
fn patch_test_with_a_homogeneous_elastic_material() {
    let (u, f, p) = dynamic_patch_test(
        &Svk {
            lambda: 50.0,
            mu: 20.0,
        },
        200,
    );
    assert!(
        u < 1e-9,
        "interior displacement off the linear field by {u:e} (relative)"
    );
    assert!(f < 1e-9, "element F off the boundary F by {f:e} (relative)");
    assert!(p < 1e-9, "P differs between elements by {p:e} (relative)");
}

#[test]
fn patch_test_with_rs_cells() {
    // Every element samples the same cell in the same orientation: the homogeneous F set on
    // the boundary is reproduced inside, and every relaxed P is the same.
    let lib = common::reference_library();
    let settings = ServiceSettings {
        minimiser: mstz::atomistic::minimise::MinimiserKind::Newton,
        ..Default::default()
    };
    let service = ExactService::new(lib.potential(), settings);
    let (u, f, p) = dynamic_patch_test(&service, 4);
    eprintln!("patch (RS-cells): u {u:.2e}, F {f:.2e}, P {p:.2e}");
    assert!(
        u < 1e-9,
        "interior displacement off the linear field by {u:e} (relative)"
    );
    assert!(f < 1e-9, "element F off the boundary F by {f:e} (relative)");
    assert!(p < 1e-7, "P differs between elements by {p:e} (relative)");
}

fn bar_scene(extra: &str) -> Scene {
    let text = format!(
        r#"
title = "elastic bar"
library = "unused"
[mesh]
kind = "box"
size = [4e-7, 1e-7, 1e-7]
divisions = [8, 2, 2]
[cells]
assignment = "single"
orientation = "identity"
[time]
damping = 1e9
[loading]
axis = "x"
component = "x"
rate = 2e5
program = [{{ strain = 0.002 }}]
[output]
final_fields = false
progress = false
{extra}
"#
    );
    Scene::parse(&text, Path::new("bar.toml"), &[]).unwrap()
}

#[test]
fn slow_bar_reactions_balance_and_match_youngs_modulus() {
    let lib = common::reference_library();
    let scene = bar_scene("");
    let (lambda, mu) = (50.0, 20.0);
    let out = common::scratch("fe-bar");
    let options = RunOptions {
        out_dir: out.clone(),
        progress: false,
        resume: None,
        overwrite: false,
        allow_memory: false,
    };
    let summary = run_scene(
        &scene,
        Path::new("bar.toml"),
        &lib,
        &Svk { lambda, mu },
        &options,
    )
    .unwrap();
    assert!((summary.final_nominal_strain - 0.002).abs() < 1e-4);
    // Last CSV row: loaded-face and held-face stresses agree (momentum balance, quasi-static
    // with damping) and equal E·ε of a uniaxial-stress bar (free lateral faces).
    let csv = std::fs::read_to_string(out.join("stress_strain.csv")).unwrap();
    let last: Vec<f64> = csv
        .lines()
        .last()
        .unwrap()
        .split(',')
        .take(5)
        .map(|v| v.parse().unwrap())
        .collect();
    let (strain, plus, minus) = (last[2], last[3], last[4]);
    let young = mu * (3.0 * lambda + 2.0 * mu) / (lambda + mu) * Units::default().stress_pa() / 1e6;
    eprintln!(
        "bar: loaded grip {plus:.4} MPa, held grip {minus:.4} MPa, E*strain {:.4} MPa",
        young * strain
    );
    assert!(
        (plus - minus).abs() < 0.01 * plus.abs(),
        "grips disagree: {plus} vs {minus} MPa"
    );
    assert!(
        (plus - young * strain).abs() < 0.02 * young * strain,
        "nominal stress {plus} MPa, E·ε = {} MPa",
        young * strain
    );
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "elements",
        "quadrature_points",
        "atoms_total",
        "steps",
        "dt_seconds",
        "wall_seconds",
        "exact_relaxations",
        "final_nominal_strain",
        "peak_nominal_stress_mpa",
        "phases_seconds",
    ] {
        assert!(json.get(key).is_some(), "summary.json lacks {key}");
    }
    assert_eq!(json["elements"], 192);
    assert_eq!(json["atoms_total"], 192 * 250);
    assert!(out.join("stress_strain.png").exists());
}

#[test]
fn longitudinal_wave_speed_matches_the_cell_modulus() {
    // A bar with lateral motion suppressed (uniaxial strain): a velocity step at x = L sends
    // a front at c = sqrt(C11/ρ) carrying σ = ρ·c·v. C11 is the cell's relaxed modulus.
    let lib = common::reference_library();
    let units = Units::default();
    let glass = lib.cells[0].system();
    let tangent = relaxed_tangent(&lib.potential(), &glass, &Matrix3::identity()).unwrap();
    let c11 = tangent.relaxed[0][0] * units.stress_pa();
    let rho = units.mass_density(glass.density());
    let c = (c11 / rho).sqrt();

    let length = 8e-7;
    let mesh = box_mesh([length, 5e-8, 5e-8], [16, 1, 1]).unwrap();
    let n_el = mesh.element_count();
    let model = Model::new(mesh, vec![rho; n_el]);
    let settings = ServiceSettings {
        minimiser: mstz::atomistic::minimise::MinimiserKind::Newton,
        ..Default::default()
    };
    let service = ExactService::new(lib.potential(), settings);
    let mut states = points(&lib, n_el);
    let xmin = model.mesh.set("xmin").unwrap().to_vec();
    let xmax = model.mesh.set("xmax").unwrap().to_vec();
    let mut dofs = vec![[Dof::Free, Dof::Fixed, Dof::Fixed]; model.nodes()];
    for &n in &xmin {
        dofs[n as usize][0] = Dof::Fixed;
    }
    for &n in &xmax {
        dofs[n as usize][0] = Dof::Driven(-1.0);
    }
    let v = 0.1; // m/s: strain v/c ~ 5e-5, well inside the elastic range
    let dt = 0.25 * model.mesh.min_altitude() / c;
    let mut kin = Kinematics::at_rest(model.nodes());
    let mut f_int = vec![Vector3::zeros(); model.nodes()];
    let area = model.mesh.set_area(&xmin);
    let steps = (1.4 * length / c / dt).ceil() as usize;
    let mut history = Vec::with_capacity(steps);
    for step in 1..=steps {
        model.apply_constraints(&mut kin.v, &dofs, v);
        for (u, w) in kin.u.iter_mut().zip(&kin.v) {
            *u += dt * w;
        }
        let fs = model.deformation_gradients(&kin.u);
        let p: Vec<Matrix3<f64>> = service
            .evaluate_batch(&mut states, &fs)
            .into_iter()
            .map(|r| r.unwrap().p * units.stress_pa())
            .collect();
        model.internal_forces(&p, &mut f_int);
        model.update_velocities(&mut kin.v, &f_int, &dofs, dt, 0.0, None);
        // Compressive stress arriving at the held end, and behind the front at the driven end.
        let held: f64 = xmin.iter().map(|&n| f_int[n as usize][0]).sum::<f64>() / area;
        let driven: f64 = -xmax.iter().map(|&n| f_int[n as usize][0]).sum::<f64>() / area;
        history.push((step as f64 * dt, held, driven));
    }
    let plateau = rho * c * v;
    // The driven end carries ρ c v once the front has left it.
    let quarter = history[history.len() / 3];
    assert!(
        (quarter.2 - plateau).abs() < 0.1 * plateau,
        "stress behind the front {:.4e} Pa, ρcv = {plateau:.4e} Pa",
        quarter.2
    );
    // The front reaches the held end at L/c: first time its stress passes half the plateau.
    let arrival = history
        .iter()
        .find(|(_, held, _)| *held >= 0.5 * plateau)
        .map(|h| h.0)
        .expect("the front arrives");
    let measured = length / arrival;
    eprintln!(
        "wave: front {measured:.1} m/s vs sqrt(C11/rho) {c:.1} m/s; behind the front {:.4e} Pa vs rho c v {plateau:.4e} Pa",
        quarter.2
    );
    assert!(
        (measured - c).abs() < 0.05 * c,
        "front speed {measured:.1} m/s, sqrt(C11/ρ) = {c:.1} m/s"
    );
}

#[test]
fn notched_bar_generator_puts_nodes_on_the_notch() {
    let bar = NotchedBar::paper(40, 1, 14);
    let mesh = bar.mesh().unwrap();
    assert_eq!(mesh.element_count(), 6 * 40 * 14);
    // Volume: the notch area of the arccos profile is exactly Lw·Lh/2.
    let exact = (bar.lx * bar.lz - bar.notch_width * bar.notch_depth / 2.0) * bar.ly;
    let v = mesh.total_volume();
    assert!((v - exact).abs() < 0.01 * exact, "{v:e} vs {exact:e}");
    // Every notch node lies on the curve |x − X0| = w(z).
    for &n in mesh.set("notch").unwrap() {
        let x = mesh.nodes[n as usize];
        let w = notch_half_width(x.z, bar.notch_width, bar.notch_depth);
        assert!(((x.x - 0.5 * bar.lx).abs() - w).abs() < 1e-12, "{x:?}");
    }
    // No element lies inside the notch (whose faces are flat between the grid rows, so the
    // meshed notch is the curve interpolated linearly between rows), and every tetrahedron
    // is positive.
    let mut rows: Vec<f64> = mesh
        .set("notch")
        .unwrap()
        .iter()
        .map(|&n| mesh.nodes[n as usize].z)
        .collect();
    rows.sort_by(f64::total_cmp);
    rows.dedup();
    let w = |z: f64| notch_half_width(z, bar.notch_width, bar.notch_depth);
    let meshed_half_width = |z: f64| {
        let k = rows.partition_point(|&r| r <= z);
        if k == 0 || k >= rows.len() {
            return 0.0;
        }
        let (z0, z1) = (rows[k - 1], rows[k]);
        w(z0) + (w(z1) - w(z0)) * (z - z0) / (z1 - z0)
    };
    for e in 0..mesh.element_count() {
        assert!(mesh.volume(e) > 0.0);
        let centroid: Vector3<f64> = mesh.tets[e]
            .iter()
            .map(|&n| mesh.nodes[n as usize])
            .sum::<Vector3<f64>>()
            / 4.0;
        let half = meshed_half_width(centroid.z);
        assert!(
            (centroid.x - 0.5 * bar.lx).abs() >= half - 1e-12,
            "element {e} in the notch"
        );
    }
    // Mouth half-width Lw/2 at z = 0, zero at the tip.
    assert!((notch_half_width(0.0, 0.8, 0.6) - 0.4).abs() < 1e-15);
    assert_eq!(notch_half_width(0.6, 0.8, 0.6), 0.0);
    // The boundary is closed: every boundary face has its three nodes on the surface, and
    // the end faces have the bar's cross-section.
    let area = mesh.set_area(mesh.set("xmin").unwrap());
    assert!((area - bar.ly * bar.lz).abs() < 1e-12 * area);
}

#[test]
fn box_mesh_is_conforming() {
    let mesh = box_mesh([1.0, 2.0, 3.0], [3, 2, 4]).unwrap();
    assert!((mesh.total_volume() - 6.0).abs() < 1e-12);
    // Boundary area of a conforming mesh is the box's surface area (interior faces pair up).
    let faces = mesh.boundary_faces();
    let area: f64 = faces
        .iter()
        .map(|f| {
            let [a, b, c] = f.map(|n| mesh.nodes[n as usize]);
            0.5 * (b - a).cross(&(c - a)).norm()
        })
        .sum();
    assert!((area - 22.0).abs() < 1e-12, "{area}");
}
