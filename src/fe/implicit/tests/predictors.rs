//! The secant predictor and the refinement of approximate answers, on linear materials.

use super::*;

/// A linear material, `P = C:(F − I)`, that reports a tangent 1.3 times too stiff in `xx`-`xx`
/// (as a point keeps a stale one).
struct StaleLinear {
    c: Tangent,
}

/// `C:(F − I)`.
fn linear_stress(c: &Tangent, f: &Matrix3<f64>) -> Matrix3<f64> {
    let e = f - Matrix3::identity();
    Matrix3::from_fn(|i, j| {
        (0..9)
            .map(|kl| c[3 * i + j][kl] * e[(kl / 3, kl % 3)])
            .sum()
    })
}

impl Material for StaleLinear {
    type Error = TooFar;
    fn trial(&mut self, f: &[Matrix3<f64>]) -> Result<Response, TooFar> {
        let mut stale = self.c;
        stale[0][0] *= 1.3;
        Ok(Response {
            p: f.iter().map(|f| linear_stress(&self.c, f)).collect(),
            tangent: vec![stale; f.len()],
        })
    }

    fn commit(&mut self) {}
}

#[test]
fn the_secant_predictor_follows_a_linear_path_whatever_the_tangent() {
    let (model, dofs) = clamped_bar();
    let n = model.elements();
    let mut material = StaleLinear {
        c: NeoHooke::new(n, None).tangent(&Matrix3::identity()),
    };
    let solver = QuasiStatic::new(
        &dofs,
        NewtonSettings {
            tolerance: 1e-9,
            ..settings()
        },
    );
    let first = material.trial(&vec![Matrix3::identity(); n]).unwrap();
    let mut eq = Equilibrium {
        u: vec![Vector3::zeros(); model.nodes()],
        f: vec![Matrix3::identity(); n],
        p: first.p,
        tangent: first.tangent,
        load: 0.0,
        last: None,
    };
    let mut reference = 0.0;
    // the first increment has only the (stale) tangent predictor: linear convergence
    let a = solver
        .advance(&model, &mut eq, 0.01, &mut material, &mut reference)
        .unwrap();
    assert!(a.iterations() >= 8, "{a:?}");
    assert!(eq.last.is_some());
    // the next, of another size, lands on the linear path at once, up to the error the
    // last increment left (within the tolerance, scaled by the sizes' ratio)
    let b = solver
        .advance(&model, &mut eq, 0.025, &mut material, &mut reference)
        .unwrap();
    assert!(b.increments[0].residuals[0] < 3e-8, "{b:?}");
    assert!(3 * b.iterations() <= a.iterations(), "{b:?} vs {a:?}");
    // and a reversal goes back to the tangent predictor
    let c = solver
        .advance(&model, &mut eq, 0.02, &mut material, &mut reference)
        .unwrap();
    assert!(c.iterations() >= 3, "{c:?}");
}

/// A linear material answered approximately, as a cache serves: every trial's stresses carry
/// an error of `noise` (Pa) that changes from trial to trial, until [`Material::refine`] (if
/// `refinable`) makes the answers exact up to the next commit.
struct Approximate {
    c: Tangent,
    noise: f64,
    refinable: bool,
    exact: bool,
    trials: u64,
    refinements: usize,
}

impl Material for Approximate {
    type Error = TooFar;
    fn trial(&mut self, f: &[Matrix3<f64>]) -> Result<Response, TooFar> {
        self.trials += 1;
        let noise = if self.exact { 0.0 } else { self.noise };
        let p = f
            .iter()
            .enumerate()
            .map(|(e, f)| {
                // a sign pattern that changes with the trial and the element
                let h = (self.trials * 2_654_435_761 + e as u64 * 40_503) % 1_000;
                linear_stress(&self.c, f) + Matrix3::identity() * noise * (h as f64 / 500.0 - 1.0)
            })
            .collect();
        Ok(Response {
            p,
            tangent: vec![self.c; f.len()],
        })
    }

    fn commit(&mut self) {
        self.exact = false;
    }

    fn refine(&mut self) -> bool {
        if !self.refinable || self.exact {
            return false;
        }
        self.exact = true;
        self.refinements += 1;
        true
    }
}

#[test]
fn newton_asks_for_exact_answers_where_approximate_ones_stall_it() {
    let (model, dofs) = clamped_bar();
    let n = model.elements();
    let c = NeoHooke::new(n, None).tangent(&Matrix3::identity());
    // answers off by 1e-3 of the stress at the load (~3e7 Pa): the residual cannot fall
    // below about that, 1e5 times the tolerance
    let material = |refinable| Approximate {
        c,
        noise: 3e4,
        refinable,
        exact: false,
        trials: 0,
        refinements: 0,
    };
    let solver = QuasiStatic::new(
        &dofs,
        NewtonSettings {
            tolerance: 1e-8,
            ..settings()
        },
    );
    let rest = Equilibrium {
        u: vec![Vector3::zeros(); model.nodes()],
        f: vec![Matrix3::identity(); n],
        p: vec![Matrix3::zeros(); n],
        tangent: vec![c; n],
        load: 0.0,
        last: None,
    };
    let mut reference = 0.0;
    let mut stalled = material(false);
    let failed = solver.advance(
        &model,
        &mut rest.clone(),
        0.01,
        &mut stalled,
        &mut reference,
    );
    match failed {
        Err(StepFailure {
            last: IncrementFailure::NotConverged { residual, .. },
            ..
        }) => assert!(residual > 1e-6, "{residual}"),
        other => panic!("converged on approximate answers: {other:?}"),
    }
    // refined, each increment converges (on exact answers) with no cut
    let mut refined = material(true);
    let mut eq = rest.clone();
    for (k, load) in [0.01, 0.02].into_iter().enumerate() {
        let report = solver
            .advance(&model, &mut eq, load, &mut refined, &mut reference)
            .unwrap();
        assert_eq!((report.cuts, refined.refinements), (0, k + 1), "{report:?}");
        assert!(report.residual() <= 1e-8, "{report:?}");
    }
    // the same as the exact material's equilibrium
    let mut reference = 0.0;
    let mut eq_exact = rest;
    let mut exact = Approximate {
        noise: 0.0,
        ..material(false)
    };
    solver
        .advance(&model, &mut eq_exact, 0.02, &mut exact, &mut reference)
        .unwrap();
    let gap =
        eq.u.iter()
            .zip(&eq_exact.u)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
    assert!(gap < 1e-9, "{gap}");
}
