//! The quasi-static solver against materials whose answers are known: a neo-Hookean solid
//! (patch test, quadratic convergence, cut increments), a softening band (continuation) and
//! linear materials with a stale tangent or approximate answers (predictors, refinement).

use super::*;
use crate::fe::box_mesh;
use crate::fe::mesh::Mesh;

/// Compressible neo-Hookean solid, `W = μ/2·(I₁ − 3) − μ·ln J + λ/2·(ln J)²`, with its
/// exact tangent; `limit` (if any) makes it fail at an increment of F larger than that from
/// its committed F, as a relaxation that cannot follow a large step would.
struct NeoHooke {
    lambda: f64,
    mu: f64,
    committed: Vec<Matrix3<f64>>,
    last: Vec<Matrix3<f64>>,
    limit: Option<f64>,
    trials: usize,
}

impl NeoHooke {
    fn new(elements: usize, limit: Option<f64>) -> Self {
        Self {
            lambda: 2.0e9,
            mu: 1.0e9,
            committed: vec![Matrix3::identity(); elements],
            last: vec![Matrix3::identity(); elements],
            limit,
            trials: 0,
        }
    }

    fn stress(&self, f: &Matrix3<f64>) -> Matrix3<f64> {
        let fit = f.try_inverse().unwrap().transpose();
        let lnj = f.determinant().ln();
        self.mu * (f - fit) + self.lambda * lnj * fit
    }

    fn tangent(&self, f: &Matrix3<f64>) -> Tangent {
        let fi = f.try_inverse().unwrap();
        let lnj = f.determinant().ln();
        let mut c = [[0.0; 9]; 9];
        for i in 0..3 {
            for jj in 0..3 {
                for k in 0..3 {
                    for l in 0..3 {
                        let mut v = self.lambda * fi[(jj, i)] * fi[(l, k)]
                            + (self.mu - self.lambda * lnj) * fi[(l, i)] * fi[(jj, k)];
                        if i == k && jj == l {
                            v += self.mu;
                        }
                        c[3 * i + jj][3 * k + l] = v;
                    }
                }
            }
        }
        c
    }

    fn at_rest(&self, elements: usize) -> (Vec<Matrix3<f64>>, Vec<Tangent>) {
        let i = Matrix3::identity();
        (
            vec![self.stress(&i); elements],
            vec![self.tangent(&i); elements],
        )
    }
}

/// The test material's failure: an increment of F past its limit.
#[derive(Debug)]
struct TooFar(f64);

impl std::fmt::Display for TooFar {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "increment {:.4} of F past the limit", self.0)
    }
}

impl Material for NeoHooke {
    type Error = TooFar;
    fn trial(&mut self, f: &[Matrix3<f64>]) -> Result<Response, TooFar> {
        self.trials += 1;
        if let Some(limit) = self.limit {
            let jump = f
                .iter()
                .zip(&self.committed)
                .map(|(a, b)| (a - b).abs().max())
                .fold(0.0, f64::max);
            if jump > limit {
                return Err(TooFar(jump));
            }
        }
        self.last = f.to_vec();
        Ok(Response {
            p: f.iter().map(|f| self.stress(f)).collect(),
            tangent: f.iter().map(|f| self.tangent(f)).collect(),
        })
    }

    fn commit(&mut self) {
        self.committed = self.last.clone();
    }
}

fn settings() -> NewtonSettings {
    NewtonSettings {
        tolerance: 1e-10,
        max_iterations: 12,
        line_search: true,
        min_fraction: 1.0 / 64.0,
        pseudo_transient: None,
    }
}

fn at_rest(model: &Model, material: &NeoHooke) -> Equilibrium {
    let (p, tangent) = material.at_rest(model.elements());
    Equilibrium {
        u: vec![Vector3::zeros(); model.nodes()],
        f: vec![Matrix3::identity(); model.elements()],
        p,
        tangent,
        load: 0.0,
        last: None,
    }
}

/// A 2×2×2 box of unit size with its interior node moved off centre and its face centres
/// moved within their faces, so that no two elements have the same shape.
fn distorted_box() -> Mesh {
    let mut mesh = box_mesh([1.0, 1.0, 1.0], [2, 2, 2]).unwrap();
    let (lo, hi) = mesh.bounds();
    for (k, x) in mesh.nodes.iter_mut().enumerate() {
        for c in 0..3 {
            let on_face = (x[c] - lo[c]).abs() < 1e-12 || (x[c] - hi[c]).abs() < 1e-12;
            if !on_face {
                x[c] += 0.13 * (((7 * k + 3 * c) % 5) as f64 / 4.0 - 0.5);
            }
        }
    }
    mesh
}

#[test]
fn element_stiffness_is_the_derivative_of_the_nodal_forces() {
    let mesh = distorted_box();
    let model = Model::new(mesh, vec![1.0; 48]);
    let nh = NeoHooke::new(48, None);
    let e = 5;
    let tet = model.mesh.tets[e];
    let g = &model.geometry[e];
    let mut u: Vec<Vector3<f64>> = (0..model.nodes())
        .map(|n| {
            Vector3::new(
                0.01 * (n % 3) as f64,
                -0.02 * (n % 2) as f64,
                0.005 * n as f64,
            )
        })
        .collect();
    let f = model.deformation_gradient(e, &u);
    let k = element_stiffness(g, &nh.tangent(&f));
    let forces = |u: &[Vector3<f64>]| -> [f64; 12] {
        let p = nh.stress(&model.deformation_gradient(e, u)) * g.volume;
        let mut out = [0.0; 12];
        for a in 0..4 {
            let fa = p * g.grad[a];
            out[3 * a..3 * a + 3].copy_from_slice(fa.as_slice());
        }
        out
    };
    let h = 1e-6;
    for b in 0..4 {
        for kk in 0..3 {
            let node = tet[b] as usize;
            u[node][kk] += h;
            let plus = forces(&u);
            u[node][kk] -= 2.0 * h;
            let minus = forces(&u);
            u[node][kk] += h;
            for row in 0..12 {
                let fd = (plus[row] - minus[row]) / (2.0 * h);
                let an = k[row][3 * b + kk];
                assert!(
                    (fd - an).abs() < 1e-5 * 1e9,
                    "K[{row}][{}]: {fd} vs {an}",
                    3 * b + kk
                );
            }
        }
    }
}

#[test]
fn patch_test_one_iteration_reproduces_a_homogeneous_deformation() {
    let mesh = distorted_box();
    let model = Model::new(mesh, vec![1.0; 48]);
    let f_target = Matrix3::new(1.04, 0.01, -0.02, 0.005, 0.97, 0.03, 0.0, 0.015, 1.02);
    let (lo, hi) = model.mesh.bounds();
    // every boundary node prescribed to (F − I)·X at load 1; the interior one is free
    let mut dofs = vec![[Dof::Free; 3]; model.nodes()];
    let mut interior = Vec::new();
    for (n, x) in model.mesh.nodes.iter().enumerate() {
        let boundary = (0..3).any(|c| (x[c] - lo[c]).abs() < 1e-12 || (x[c] - hi[c]).abs() < 1e-12);
        if boundary {
            let u = (f_target - Matrix3::identity()) * x;
            dofs[n] = [Dof::Driven(u.x), Dof::Driven(u.y), Dof::Driven(u.z)];
        } else {
            interior.push(n);
        }
    }
    assert!(!interior.is_empty());
    let mut nh = NeoHooke::new(48, None);
    let solver = QuasiStatic::new(&dofs, settings());
    let mut eq = at_rest(&model, &nh);
    let mut reference = 0.0;
    let report = solver
        .advance(&model, &mut eq, 1.0, &mut nh, &mut reference)
        .unwrap();
    assert_eq!(report.iterations(), 1, "{report:?}");
    assert_eq!(report.cuts, 0);
    for &n in &interior {
        let expected = (f_target - Matrix3::identity()) * model.mesh.nodes[n];
        assert!(
            (eq.u[n] - expected).norm() < 1e-12,
            "node {n}: {} vs {expected}",
            eq.u[n]
        );
    }
    for f in &eq.f {
        assert!((f - f_target).norm() < 1e-12);
    }
}

/// A bar clamped at both ends and pulled 8 %: the field is not homogeneous, so Newton needs
/// several iterations; with the exact tangent they converge quadratically.
fn clamped_bar() -> (Model, Vec<[Dof; 3]>) {
    let mesh = box_mesh([3.0, 1.0, 1.0], [6, 2, 2]).unwrap();
    let n = mesh.tets.len();
    let model = Model::new(mesh, vec![1.0; n]);
    let mut dofs = vec![[Dof::Free; 3]; model.nodes()];
    for &node in model.mesh.set("xmin").unwrap() {
        dofs[node as usize] = [Dof::Fixed; 3];
    }
    for &node in model.mesh.set("xmax").unwrap() {
        dofs[node as usize] = [Dof::Driven(1.0), Dof::Fixed, Dof::Fixed];
    }
    (model, dofs)
}

#[test]
fn newton_converges_quadratically_with_the_exact_tangent() {
    let (model, dofs) = clamped_bar();
    let mut nh = NeoHooke::new(model.elements(), None);
    let solver = QuasiStatic::new(
        &dofs,
        NewtonSettings {
            tolerance: 1e-13,
            line_search: false,
            ..settings()
        },
    );
    let eq = at_rest(&model, &nh);
    let mut reference = 0.0;
    let (_, report) = solver
        .increment(&model, &eq, 0.24, &mut nh, &mut reference)
        .unwrap();
    let r = &report.residuals;
    assert!(r.len() >= 3, "{r:?}");
    // from where the residual is small, each iteration squares it (up to a constant)
    let mut squared = 0;
    for w in r.windows(2) {
        // (down to the round-off floor of the forces, about 1e-14 of the reactions)
        if w[0] < 1e-2 && w[0] > 1e-11 {
            assert!(w[1] < 10.0 * w[0] * w[0] + 1e-13, "not quadratic: {r:?}");
            squared += 1;
        }
    }
    assert!(squared >= 1, "{r:?}");
}

#[test]
fn a_failing_increment_is_cut_and_the_result_is_the_uncut_one() {
    let (model, dofs) = clamped_bar();
    let solver = QuasiStatic::new(&dofs, settings());
    let mut reference = 0.0;
    // reference: ten small increments
    let mut plain = NeoHooke::new(model.elements(), None);
    let mut eq_plain = at_rest(&model, &plain);
    for k in 1..=10 {
        solver
            .advance(
                &model,
                &mut eq_plain,
                0.024 * k as f64,
                &mut plain,
                &mut reference,
            )
            .unwrap();
    }
    // one step of the whole load, on a material that fails past ΔF = 0.03
    let mut limited = NeoHooke::new(model.elements(), Some(0.03));
    let mut eq = at_rest(&model, &limited);
    let report = solver
        .advance(&model, &mut eq, 0.24, &mut limited, &mut reference)
        .unwrap();
    assert!(report.cuts >= 2, "{report:?}");
    assert!(report.increments.len() >= 3, "{report:?}");
    assert_eq!(eq.load, 0.24);
    for (a, b) in eq.u.iter().zip(&eq_plain.u) {
        assert!((a - b).norm() < 1e-9 * 0.24, "{a} vs {b}");
    }
    // and one that fails past any step the cuts allow stops, naming the load reached
    let mut brittle = NeoHooke::new(model.elements(), Some(1e-4));
    let mut eq = at_rest(&model, &brittle);
    let failure = solver
        .advance(&model, &mut eq, 0.24, &mut brittle, &mut reference)
        .unwrap_err();
    assert_eq!(failure.reached, 0.0);
    assert!(failure.smallest <= 0.24 / 64.0 * 1.0000001, "{failure:?}");
    assert!(matches!(failure.last, IncrementFailure::Material(_)));
    assert_eq!(eq.load, 0.0, "nothing of a failed step is committed");
}

mod continuation;
mod predictors;
