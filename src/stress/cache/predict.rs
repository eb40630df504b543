//! The predictors: how a stored entry extends its stress to a nearby strain (linear or
//! path-quadratic, [`Predictor`]), the curvature of a point's path from its last three exact
//! states, and the curvature probe that measures a library cell's zero-strain curvature for
//! entries that have no path into them yet (docs/cache.md).
//!
//! To add a predictor: a variant of [`Predictor`] (stress/result.rs) and its arm in
//! [`Entry::predict`]; what it needs stored goes in [`Entry`] (stress/cache/store.rs).

use nalgebra::Matrix3;

use super::frame::cell_frame_pk2;
use super::store::Entry;
use crate::atomistic::voigt::{M6, V6, from_mandel};
use crate::rs_cell::GlassCell;
use crate::stress::exact::{ExactService, Guess, LowestMode};
use crate::stress::point::PointState;
use crate::stress::result::Predictor;

/// Shortest stretch of a path (strain distance) over which a curvature is estimated: below
/// it the relaxations' own noise (force tolerance 1e-8) would dominate a second difference.
pub(super) const MIN_CURVATURE_STEP: f64 = 1e-4;

/// Straightness a path must have (cosine between its last two stretches) for a curvature.
const MIN_CURVATURE_COSINE: f64 = 0.95;

/// Strain step of the finite differences that measure a cell's zero-strain curvature: small
/// enough to stay in the quenched basin, large enough that the relaxations' noise (force
/// tolerance 1e-10) is 1e-4 of the second difference.
const CURVATURE_PROBE: f64 = 1e-3;

pub(super) fn m6_from(v: &[f64]) -> M6 {
    M6::from_column_slice(v)
}

impl Entry {
    /// The entry's prediction at strain `e`.
    pub fn predict(&self, e: &V6, predictor: Predictor) -> V6 {
        let de = e - V6::from(self.e);
        let linear = V6::from(self.s) + m6_from(&self.c) * de;
        match predictor {
            Predictor::Linear => linear,
            Predictor::PathQuadratic => {
                let along = V6::from(self.t).dot(&de);
                linear + V6::from(self.b) * (along * along)
            }
        }
    }
}

/// Half the second derivative of S' along a straight stretch of path through three exact
/// states `(E', S')`, oldest first: `b = (m₂ − m₁)/(h₁ + h₂)` with `m` the secants and `h`
/// the lengths of the two stretches, so that `S'(σ) = S'₃ + (m₂ + b·h₂)·σ + b·σ²` passes
/// through all three (σ the distance along the path from the newest). `None` when a stretch
/// is shorter than [`MIN_CURVATURE_STEP`] or the path turns.
pub(super) fn path_curvature(
    first: (&V6, &V6),
    second: (&V6, &V6),
    third: (&V6, &V6),
) -> Option<V6> {
    let d1 = second.0 - first.0;
    let d2 = third.0 - second.0;
    let (h1, h2) = (d1.norm(), d2.norm());
    if h1.min(h2) < MIN_CURVATURE_STEP || d1.dot(&d2) < MIN_CURVATURE_COSINE * h1 * h2 {
        return None;
    }
    let m1 = (second.1 - first.1) / h1;
    let m2 = (third.1 - second.1) / h2;
    Some((m2 - m1) / (h1 + h2))
}

/// `½·∂²S'/∂E'²` of a library cell at zero strain on its virgin branch (Mandel, cell frame):
/// component m of the quadratic term is `xᵀ·h[m]·x`.
#[derive(Debug, Clone)]
pub(super) struct CellCurvature {
    h: [M6; 6],
    /// The lowest eigenvalue λ₀ at zero strain and the gradient of λ² with respect to E'
    /// (`newton` with the look-ahead only): how far the virgin basin reaches each way.
    mode: Option<(f64, V6)>,
}

impl CellCurvature {
    /// Strain distance from zero along the direction of `e` at which λ², extrapolated
    /// linearly from zero strain, vanishes (none if it does not fall that way).
    pub fn virgin_reach(&self, e: &V6) -> Option<f64> {
        let (lambda0, grad) = self.mode?;
        let n = e.norm();
        let slope = grad.dot(e) / n;
        (n > 0.0 && slope < 0.0).then(|| lambda0 * lambda0 / -slope)
    }

    pub fn quadratic(&self, x: &V6) -> V6 {
        V6::from_fn(|m, _| x.dot(&(self.h[m] * x)))
    }

    /// Central second differences of exact relaxations of the cell at strains `±δ·e_k` and
    /// `±δ·(e_k + e_l)` (43 relaxations), each estimating the lowest mode as `mode` asks;
    /// `None` if any of them is a plastic event, misses its tolerance or fails (the
    /// prediction stays linear there).
    pub fn measure(exact: &ExactService, glass: &GlassCell, mode: LowestMode) -> Option<Self> {
        let mut settings = exact.settings;
        settings.minimise.ftol = settings.minimise.ftol.min(1e-10);
        settings.guess = Guess::CauchyBorn;
        settings.max_increment = 0.0;
        let probe = ExactService::new(exact.potential.clone(), settings);
        let stress_at = |v: V6| -> Option<(V6, Option<f64>)> {
            let c = Matrix3::identity() + 2.0 * from_mandel(&v.into());
            let eig = c.symmetric_eigen();
            if eig.eigenvalues.iter().any(|&l| !(l > 0.0)) {
                return None;
            }
            let u = eig.eigenvectors
                * Matrix3::from_diagonal(&eig.eigenvalues.map(f64::sqrt))
                * eig.eigenvectors.transpose();
            let mut state = PointState::new(0, glass, Matrix3::identity());
            let r = probe.evaluate_with(&mut state, &u, mode).ok()?;
            if r.plastic_event || !r.relax.stop.is_converged() {
                return None;
            }
            Some((
                cell_frame_pk2(&r.p, &u, &Matrix3::identity())?,
                r.lowest_eigenvalue,
            ))
        };
        let d = CURVATURE_PROBE;
        // (F = I needs no relaxation, so no factor and no λ there: λ₀² is the mean of λ² at
        // the probes ±δ·e_k, exact to second order)
        let (s0, _) = stress_at(V6::zeros())?;
        // second differences of S' along v, and λ² at +δ·v and −δ·v
        let second = |v: V6| -> Option<(V6, Option<(f64, f64)>)> {
            let (sp, lp) = stress_at(v * d)?;
            let (sm, lm) = stress_at(-v * d)?;
            Some((
                (sp + sm - 2.0 * s0) / (d * d),
                lp.zip(lm).map(|(a, b)| (a * a, b * b)),
            ))
        };
        let unit = |k: usize| V6::from_fn(|i, _| if i == k { 1.0 } else { 0.0 });
        let mut dd = [[V6::zeros(); 6]; 6];
        let mut grad = Some(V6::zeros());
        let mut lambda_sq = 0.0;
        for (k, row) in dd.iter_mut().enumerate() {
            let (s2, l2) = second(unit(k))?;
            row[k] = s2;
            grad = grad.zip(l2).map(|(mut g, (p, m))| {
                g[k] = (p - m) / (2.0 * d);
                lambda_sq += (p + m) / 12.0;
                g
            });
        }
        let lambda0 = grad.map(|_| lambda_sq.max(0.0).sqrt());
        for k in 0..6 {
            for l in k + 1..6 {
                let mixed = (second(unit(k) + unit(l))?.0 - dd[k][k] - dd[l][l]) * 0.5;
                dd[k][l] = mixed;
                dd[l][k] = mixed;
            }
        }
        Some(Self {
            h: std::array::from_fn(|m| M6::from_fn(|k, l| 0.5 * dd[k][l][m])),
            mode: lambda0.zip(grad),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn path_curvature_recovers_a_quadratic_and_the_entry_reproduces_it() {
        // S'(σ) = S0 + a·σ + q·σ² along the unit direction t; three states at σ = 0, 2e-3,
        // 5e-3 (unequal stretches).
        let t = V6::new(1.0, -0.3, -0.3, 0.1, 0.0, 0.2).normalize();
        let (s0, a, q) = (
            V6::new(0.1, 0.0, 0.0, 0.0, 0.0, 0.0),
            V6::new(40.0, 12.0, 12.0, 0.5, 0.0, 1.0),
            V6::new(-300.0, -80.0, -70.0, 5.0, 0.0, -9.0),
        );
        let at = |sig: f64| (t * sig, s0 + a * sig + q * (sig * sig));
        let (p1, p2, p3) = (at(0.0), at(2e-3), at(5e-3));
        let b = path_curvature((&p1.0, &p1.1), (&p2.0, &p2.1), (&p3.0, &p3.1)).unwrap();
        assert!((b - q).norm() < 1e-9 * q.norm(), "b = {b:?}");
        // The entry at the newest state, its tangent along t the quadratic's slope there.
        let c = M6::identity() * 30.0;
        let slope = a + q * (2.0 * 5e-3);
        let c = c + (slope - c * t) * t.transpose();
        let entry = Entry {
            branch: (0, 0),
            e: p3.0.into(),
            s: p3.1.into(),
            c: c.as_slice().to_vec(),
            t: t.into(),
            b: b.into(),
        };
        for sig in [-4e-3, 1e-3, 8e-3] {
            let (e, exact) = at(5e-3 + sig);
            let quad = entry.predict(&e, Predictor::PathQuadratic);
            let lin = entry.predict(&e, Predictor::Linear);
            assert!(
                (quad - exact).norm() < 1e-9,
                "σ {sig}: {:e}",
                (quad - exact).norm()
            );
            let expected = (q * (sig * sig)).norm();
            assert!(((lin - exact).norm() - expected).abs() < 1e-9);
        }
        // Turning paths and too short stretches give no curvature.
        let turned = (p3.0 - t * 1e-2, p3.1);
        assert!(path_curvature((&p1.0, &p1.1), (&p3.0, &p3.1), (&turned.0, &turned.1)).is_none());
        let (near, _) = at(2e-3 + 0.5 * MIN_CURVATURE_STEP);
        assert!(path_curvature((&p1.0, &p1.1), (&p2.0, &p2.1), (&near, &p2.1)).is_none());
    }
}
