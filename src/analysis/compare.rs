//! The comparison of two runs, one the reference: the one definition of their difference,
//! used by `mstz analyse compare`, `mstz ablate` and the paper's reproduction.
//!
//! - curve error: max |σ(t) − σ_ref(t)| / max |σ_ref| of the nominal stress over the time
//!   both runs cover (up to a limit: the reference's peak stress, or the time it first
//!   reaches a nominal strain), the reference interpolated linearly in time, the scale the
//!   whole reference's largest |σ|;
//! - field error: ‖σ − σ_ref‖ / ‖σ_ref‖ over the final element Cauchy stresses (Frobenius
//!   norms, summed over elements).

use std::path::Path;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::rows::{ReadError, Row, read_rows};
use crate::output::summary::{Status, Summary, SummaryError};

/// Why two runs could not be compared.
#[derive(Debug, Error)]
pub enum CompareError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error(transparent)]
    Summary(#[from] SummaryError),
}

/// How much of the runs a comparison covers.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "until", content = "value")]
pub enum Until {
    /// All the time both runs cover.
    End,
    /// Up to the time of the reference's peak stress (after it a band localises and
    /// trajectories diverge chaotically: the error before it is the method's own).
    Peak,
    /// Up to the time the reference first reaches this nominal strain.
    Strain(f64),
}

impl Until {
    /// The time this limit reaches in the reference's rows (infinite for `End`, or when the
    /// reference never reaches the strain).
    pub fn limit_time(self, reference: &[Row]) -> f64 {
        match self {
            Until::End => f64::INFINITY,
            Until::Peak => {
                let curve: Vec<(f64, f64)> =
                    reference.iter().map(|r| (r.time_s, r.stress_mpa)).collect();
                peak_time(&curve)
            }
            Until::Strain(x) => reference
                .iter()
                .find(|r| r.strain.abs() >= x.abs() && r.strain * x >= 0.0)
                .map_or(f64::INFINITY, |r| r.time_s),
        }
    }
}

/// One side of a comparison, from its summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Side {
    pub run: String,
    pub status: Status,
    pub steps: usize,
    pub wall_seconds: f64,
    pub exact_relaxations: u64,
    pub force_evaluations: u64,
    pub peak_nominal_stress_mpa: f64,
    pub final_nominal_strain: f64,
}

/// What `mstz analyse compare` reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    pub reference: Side,
    pub run: Side,
    pub until: Until,
    /// The time the comparison reaches (s): the limit, or the end of the shorter run.
    pub until_time_s: f64,
    /// The curve error up to `until_time_s`.
    pub curve_error: f64,
    /// The field error of the final stresses (none when a run has no `final_stress.csv`
    /// or the element counts differ).
    pub field_error: Option<f64>,
    /// The reference's wall time over the run's.
    pub speedup: f64,
    /// The reference's exact relaxations over the run's.
    pub exact_reduction: f64,
}

fn side(dir: &Path, summary: &Summary) -> Side {
    Side {
        run: dir.display().to_string(),
        status: summary.status,
        steps: summary.steps,
        wall_seconds: summary.wall_seconds,
        exact_relaxations: summary.exact_relaxations,
        force_evaluations: summary.force_evaluations,
        peak_nominal_stress_mpa: summary.peak_nominal_stress_mpa,
        final_nominal_strain: summary.final_nominal_strain,
    }
}

/// Compares the run in `run` with the reference run in `reference` up to `until`.
pub fn compare(reference: &Path, run: &Path, until: Until) -> Result<Comparison, CompareError> {
    let (ref_summary, run_summary) = (Summary::read(reference)?, Summary::read(run)?);
    let ref_rows = read_rows(reference)?;
    let ref_curve: Vec<(f64, f64)> = ref_rows.iter().map(|r| (r.time_s, r.stress_mpa)).collect();
    let curve = read_curve(run)?;
    let limit = until.limit_time(&ref_rows);
    let last = |c: &[(f64, f64)]| c.last().map_or(f64::NAN, |p| p.0);
    let until_time_s = limit.min(last(&ref_curve)).min(last(&curve));
    let field_error = match (read_final_stress(reference), read_final_stress(run)) {
        (Ok(a), Ok(b)) if a.len() == b.len() && !a.is_empty() => Some(field_error(&a, &b)),
        _ => None,
    };
    Ok(Comparison {
        speedup: ref_summary.wall_seconds / run_summary.wall_seconds,
        exact_reduction: ref_summary.exact_relaxations as f64
            / run_summary.exact_relaxations.max(1) as f64,
        reference: side(reference, &ref_summary),
        run: side(run, &run_summary),
        until,
        until_time_s,
        curve_error: curve_error_until(&ref_curve, &curve, limit),
        field_error,
    })
}

/// A run's nominal stress history: (time, stress) rows of `stress_strain.csv`.
pub fn read_curve(run: &Path) -> Result<Vec<(f64, f64)>, ReadError> {
    Ok(read_rows(run)?
        .into_iter()
        .map(|r| (r.time_s, r.stress_mpa))
        .collect())
}

/// Final element stresses (MPa, Voigt) of `final_stress.csv`.
pub fn read_final_stress(run: &Path) -> Result<Vec<[f64; 6]>, ReadError> {
    let path = run.join("final_stress.csv");
    super::rows::numeric_rows(&path)?
        .into_iter()
        .map(|(line, v)| {
            <[f64; 6]>::try_from(v).map_err(|_| ReadError::Shape {
                path: path.display().to_string(),
                line,
                expected: "6 stresses",
            })
        })
        .collect()
}

/// max |σ_v − σ_ref| / max |σ_ref| over the common time range.
pub fn curve_error(reference: &[(f64, f64)], variant: &[(f64, f64)]) -> f64 {
    curve_error_until(reference, variant, f64::INFINITY)
}

/// Time of the reference's largest |σ| (its peak stress); NaN for an empty curve.
pub fn peak_time(reference: &[(f64, f64)]) -> f64 {
    reference
        .iter()
        .fold((f64::NAN, 0.0f64), |(tp, sp), &(t, s)| {
            if s.abs() > sp { (t, s.abs()) } else { (tp, sp) }
        })
        .0
}

/// [`curve_error`] over times up to `t_limit` only (the scale is still the whole reference's
/// max |σ|). Up to the peak, before a band localises, trajectories are not yet chaotic: the
/// error there is the cache's own.
pub fn curve_error_until(reference: &[(f64, f64)], variant: &[(f64, f64)], t_limit: f64) -> f64 {
    let scale = reference.iter().map(|r| r.1.abs()).fold(0.0, f64::max);
    if reference.len() < 2 || !(scale > 0.0) {
        return f64::NAN;
    }
    let t_end = reference.last().expect("non-empty").0.min(t_limit);
    let mut worst: f64 = 0.0;
    let mut k = 0;
    for &(t, s) in variant.iter().filter(|(t, _)| *t <= t_end) {
        while k + 2 < reference.len() && reference[k + 1].0 < t {
            k += 1;
        }
        let (t0, s0) = reference[k];
        let (t1, s1) = reference[k + 1];
        let w = if t1 > t0 {
            ((t - t0) / (t1 - t0)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        worst = worst.max((s - ((1.0 - w) * s0 + w * s1)).abs());
    }
    worst / scale
}

/// ‖σ_v − σ_ref‖ / ‖σ_ref‖ over elements (Frobenius: shear components count twice).
pub fn field_error(reference: &[[f64; 6]], variant: &[[f64; 6]]) -> f64 {
    if reference.len() != variant.len() || reference.is_empty() {
        return f64::NAN;
    }
    let norm2 = |v: &[f64; 6]| {
        v[..3].iter().map(|x| x * x).sum::<f64>() + 2.0 * v[3..].iter().map(|x| x * x).sum::<f64>()
    };
    let mut num = 0.0;
    let mut den = 0.0;
    for (r, v) in reference.iter().zip(variant) {
        let d: [f64; 6] = std::array::from_fn(|k| v[k] - r[k]);
        num += norm2(&d);
        den += norm2(r);
    }
    (num / den).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_of_identical_and_shifted_runs() {
        let a: Vec<(f64, f64)> = (0..10)
            .map(|i| (i as f64, (i as f64).sin() * 10.0))
            .collect();
        assert_eq!(curve_error(&a, &a), 0.0);
        let b: Vec<(f64, f64)> = a.iter().map(|&(t, s)| (t, s + 0.5)).collect();
        let scale = a.iter().map(|r| r.1.abs()).fold(0.0, f64::max);
        assert!((curve_error(&a, &b) - 0.5 / scale).abs() < 1e-12);
        // Interpolation: a variant sampled at half steps of a linear reference has no error.
        let lin: Vec<(f64, f64)> = (0..5).map(|i| (i as f64, 2.0 * i as f64)).collect();
        let half: Vec<(f64, f64)> = (0..9).map(|i| (0.5 * i as f64, i as f64)).collect();
        assert!(curve_error(&lin, &half) < 1e-12);
        // A variant that leaves the reference only after its peak has no error up to it.
        let peak = peak_time(&a);
        assert_eq!(peak, 8.0, "sin(8) is the largest of sin(0..10)");
        let late: Vec<(f64, f64)> = a
            .iter()
            .map(|&(t, s)| (t, if t > peak { s + 3.0 } else { s }))
            .collect();
        assert_eq!(curve_error_until(&a, &late, peak), 0.0);
        assert!((curve_error(&a, &late) - 3.0 / scale).abs() < 1e-12);
        let f = vec![[1.0, 0.0, 0.0, 0.0, 0.0, 1.0]; 3];
        assert_eq!(field_error(&f, &f), 0.0);
        let g = vec![[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]; 3];
        assert!((field_error(&f, &g) - (2.0f64 / 3.0).sqrt()).abs() < 1e-12);
    }
}
