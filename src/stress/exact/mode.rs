//! The lowest vibrational eigenvalue of a relaxed cell, by preconditioned inverse
//! iteration with the `newton` minimiser's kept Hessian factor: the cache's instability
//! look-ahead (docs/cache.md) extrapolates its square along a point's path.

use crate::atomistic::minimise::HessianFactor;
use crate::atomistic::{LennardJones, Request, System, Workspace};

/// Most preconditioned inverse iterations (PINVIT) of the lowest-mode estimate per
/// relaxation, warm-started from the point's last mode; each is one Hessian product (one
/// force evaluation) and one solve.
const MODE_ITERATIONS: usize = 3;

/// A warm-started estimate stops as soon as an iteration moves the Rayleigh quotient by less
/// than this fraction of it: between a point's relaxations the mode changes little, and near
/// an instability, where the estimate matters (ρ → 0), the relative test keeps iterating.
const MODE_RTOL: f64 = 1e-3;

/// The same from a cold start (a point's first estimate).
const MODE_ITERATIONS_COLD: usize = 30;

/// Displacement (reduced length) of the finite difference that applies the Hessian.
const MODE_PROBE: f64 = 1e-5;

/// The lowest eigenvalue of the relaxed cell's Hessian (translations excluded) and its mode,
/// by preconditioned inverse iteration, `x ← x − P⁻¹·(H·x − ρ·x)` with ρ the Rayleigh
/// quotient: `P` is the kept `newton` factor (a Hessian of some recent state along the path,
/// so plain inverse iteration with it would find that state's mode), `H·x` a finite
/// difference of the forces at the relaxed positions. Near a saddle-node instability this
/// eigenvalue falls to zero as √(γc − γ) (Maloney & Lemaître), so its square, extrapolated
/// along the path, says how far the basin reaches. `forces` are those at the relaxed
/// positions. Also returns the force evaluations it made (counted in the point's work) and its solves
/// with the factor.
/// With `budget > 0` a warm start makes at most `budget` evaluations and updates the mode
/// after each, the last update only for the next estimate: the iteration is spread along the
/// path, and ρ is the Rayleigh quotient of a mode one update old (an upper bound on λ).
pub(super) fn lowest_mode(
    potential: &LennardJones,
    system: &System,
    ws: &mut Workspace,
    forces: &[[f64; 3]],
    factor: &HessianFactor,
    start: Option<Vec<f64>>,
    budget: usize,
) -> (f64, Vec<f64>, u64, u64) {
    let n = system.len();
    let untranslate = |x: &mut [f64]| {
        for p in 0..3 {
            let mean = x.iter().skip(p).step_by(3).sum::<f64>() / n as f64;
            x.iter_mut().skip(p).step_by(3).for_each(|v| *v -= mean);
        }
        let norm = x.iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm > 0.0 {
            x.iter_mut().for_each(|v| *v /= norm);
        }
    };
    let (mut iterations, mut warm) = (MODE_ITERATIONS, true);
    let mut solves = 0;
    let mut x = match start {
        Some(v) if v.len() == 3 * n => v,
        // A fixed, deterministic start with a component along every mode, turned towards the
        // factor's lowest modes.
        _ => {
            let mut v: Vec<f64> = (0..3 * n)
                .map(|i| ((i * 7919 + 13) % 1009) as f64 / 1009.0 - 0.5)
                .collect();
            for _ in 0..3 {
                untranslate(&mut v);
                factor.0.solve_in_place(&mut v);
                solves += 1;
            }
            (iterations, warm) = (MODE_ITERATIONS_COLD, false);
            v
        }
    };
    untranslate(&mut x);
    let mut probe = system.clone();
    let mut shifted = vec![[0.0; 3]; n];
    let mut hx = vec![0.0; 3 * n];
    let mut r = vec![0.0; 3 * n];
    let (mut rho, mut evaluations) = (0.0, 0);
    for it in 0..=iterations {
        // H·x ≈ −(f(r + ε·x) − f(r))/ε
        for ((p, r), d) in probe
            .positions
            .iter_mut()
            .zip(&system.positions)
            .zip(x.chunks_exact(3))
        {
            for k in 0..3 {
                p[k] = r[k] + MODE_PROBE * d[k];
            }
        }
        ws.evaluate_system(potential, &probe, &mut shifted, Request::ENERGY_FORCES);
        for ((h, a), b) in hx.chunks_exact_mut(3).zip(&shifted).zip(forces) {
            for k in 0..3 {
                h[k] = -(a[k] - b[k]) / MODE_PROBE;
            }
        }
        evaluations += 1;
        let previous = rho;
        rho = x.iter().zip(&hx).map(|(a, b)| a * b).sum();
        let converged = warm && it > 0 && (rho - previous).abs() <= MODE_RTOL * rho.abs();
        let spread = warm && budget > 0;
        if !spread && (it == iterations || converged) {
            break;
        }
        r.iter_mut()
            .zip(hx.iter().zip(&x))
            .for_each(|(w, (h, v))| *w = h - rho * v);
        factor.0.solve_in_place(&mut r);
        solves += 1;
        x.iter_mut().zip(&r).for_each(|(v, w)| *v -= w);
        untranslate(&mut x);
        if spread && (it + 1 >= budget || converged) {
            break;
        }
    }
    (rho, x, evaluations, solves)
}
