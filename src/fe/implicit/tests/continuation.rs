//! Past a snap-back: a bar with a softening band, by Newton alone and with continuation.

use super::*;

/// The neo-Hookean solid with a softening band in its response to stretch along x: `P_xx`
/// gains `−a·(1 + tanh((e − e0)/w))`, `e = F_xx − 1` (the energy `−a·e − a·w·ln cosh((e −
/// e0)/w)`), so that uniaxial stress rises, falls by `2a` within a few `w` of `e0` and rises
/// again. With `a/w` past the modulus the fall is steeper than elastic unloading: a bar
/// whose weakest elements reach their `e0` first snaps back, and under displacement control
/// the next equilibrium is a jump away (the weak elements on the far branch, the rest
/// unloaded).
struct Softening {
    elastic: NeoHooke,
    a: f64,
    w: f64,
    e0: Vec<f64>,
}

impl Softening {
    fn stress(&self, e: usize, f: &Matrix3<f64>) -> Matrix3<f64> {
        let mut p = self.elastic.stress(f);
        p[(0, 0)] -= self.a * (1.0 + ((f[(0, 0)] - 1.0 - self.e0[e]) / self.w).tanh());
        p
    }

    fn tangent(&self, e: usize, f: &Matrix3<f64>) -> Tangent {
        let mut c = self.elastic.tangent(f);
        let sech = 1.0 / ((f[(0, 0)] - 1.0 - self.e0[e]) / self.w).cosh();
        c[0][0] -= self.a / self.w * sech * sech;
        c
    }
}

impl Material for Softening {
    type Error = TooFar;
    fn trial(&mut self, f: &[Matrix3<f64>]) -> Result<Response, TooFar> {
        self.elastic.trials += 1;
        Ok(Response {
            p: f.iter()
                .enumerate()
                .map(|(e, f)| self.stress(e, f))
                .collect(),
            tangent: f
                .iter()
                .enumerate()
                .map(|(e, f)| self.tangent(e, f))
                .collect(),
        })
    }

    fn commit(&mut self) {}
}

/// The elements of the bar with their centroid's x in (1, 1.5): the band that softens.
fn weak_band(model: &Model) -> Vec<bool> {
    (0..model.elements())
        .map(|e| {
            let x = model.mesh.tets[e]
                .iter()
                .map(|&v| model.mesh.nodes[v as usize].x)
                .sum::<f64>()
                / 4.0;
            (1.0..1.5).contains(&x)
        })
        .collect()
}

/// The bar at rest on the softening material.
fn at_rest_softening(model: &Model, m: &Softening) -> Equilibrium {
    let (i, n) = (Matrix3::identity(), model.elements());
    Equilibrium {
        u: vec![Vector3::zeros(); model.nodes()],
        f: vec![i; n],
        p: (0..n).map(|e| m.stress(e, &i)).collect(),
        tangent: (0..n).map(|e| m.tangent(e, &i)).collect(),
        load: 0.0,
        last: None,
    }
}

/// The equilibrium at the end, the pull after each load step and the increments taken by
/// continuation.
type Pulled = (Equilibrium, Vec<f64>, usize);

/// Pulled in 45 load steps of 1e-3 with or without continuation: the equilibrium, the pull
/// at `xmax` after each step and the increments continuation took; or the load step that
/// failed, with its failure.
fn pull(
    (model, dofs): (&Model, &[[Dof; 3]]),
    mut m: Softening,
    pt: Option<PseudoTransient>,
) -> Result<Pulled, (usize, StepFailure<TooFar>)> {
    let solver = QuasiStatic::new(
        dofs,
        NewtonSettings {
            tolerance: 1e-8,
            pseudo_transient: pt,
            ..settings()
        },
    );
    let mut eq = at_rest_softening(model, &m);
    let mut reference = 0.0;
    let mut curve = Vec::new();
    let mut stabilized = 0;
    for k in 1..=45 {
        match solver.advance(model, &mut eq, 1e-3 * k as f64, &mut m, &mut reference) {
            Ok(report) => stabilized += report.stabilized(),
            Err(failure) => return Err((k, failure)),
        }
        let mut forces = vec![Vector3::zeros(); model.nodes()];
        model.internal_forces(&eq.p, &mut forces);
        let xmax = model.mesh.set("xmax").unwrap();
        curve.push(xmax.iter().map(|&v| forces[v as usize].x).sum());
    }
    Ok((eq, curve, stabilized))
}

#[test]
fn pseudo_transient_continuation_takes_a_snap_back_that_newton_cannot() {
    let (model, dofs) = clamped_bar();
    let n = model.elements();
    // the elements of x in (1, 1.5) soften, the others stay on their first branch
    let weak = weak_band(&model);
    let material = || Softening {
        elastic: NeoHooke::new(n, None),
        a: 1e7,
        w: 1e-3,
        e0: weak.iter().map(|&w| if w { 0.009 } else { 0.05 }).collect(),
    };
    // Newton alone, cut to its smallest increment, finds no equilibrium past the snap-back
    let (k, failure) = pull((&model, &dofs), material(), None).unwrap_err();
    assert!(k > 20 && k < 45, "failed at load step {k}");
    assert!(
        matches!(
            failure.last,
            IncrementFailure::NotConverged { .. } | IncrementFailure::Singular
        ),
        "{:?}",
        failure.last
    );
    // with continuation the whole pull goes through, each step to an equilibrium
    let pt = PseudoTransient {
        max_steps: 300,
        shift: 1.0,
    };
    let (eq, curve, stabilized) = pull((&model, &dofs), material(), Some(pt)).unwrap();
    assert!(stabilized >= 1, "no increment needed continuation");
    // the force drops once, at the load step where Newton found nothing: the weak band took
    // its far branch and the rest unloaded
    let drops: Vec<usize> = (1..curve.len())
        .filter(|&i| curve[i] < curve[i - 1])
        .collect();
    assert_eq!(drops.len(), 1, "{curve:?}");
    let at = drops[0];
    assert_eq!(at + 1, k, "{curve:?}");
    assert!(curve[at] < 0.95 * curve[at - 1], "{curve:?}");
    // and stays there: at the end every weak element is stretched past every other by about
    // the band's 2a over the modulus (7.5e-3 uniaxially)
    let stretch = |weak_ones: bool| {
        let s = (0..n)
            .filter(|&e| weak[e] == weak_ones)
            .map(|e| eq.f[e][(0, 0)] - 1.0);
        if weak_ones {
            s.fold(f64::INFINITY, f64::min)
        } else {
            s.fold(0.0, f64::max)
        }
    };
    assert!(
        stretch(true) - stretch(false) > 4e-3,
        "{} vs {}",
        stretch(true),
        stretch(false)
    );
}
