//! Accuracy-versus-speed ablation: one scene run in several variants, each compared with a
//! reference variant (normally the exact run, cache off).
//!
//! An ablation file (TOML) names the scene, overrides applied to every variant, and the
//! variants with their own overrides; one variant is the `reference`, any may be a
//! `noise-floor` (an exact run that differs only in a harmless detail, such as the starting
//! guess or the minimiser: trajectories after plastic events are chaotic, so the largest error
//! of these runs is the error below which differences mean nothing).
//!
//! Errors of a variant against the reference:
//! - curve error: max |σ_v(t) − σ_ref(t)| / max |σ_ref| over the common time range, the
//!   reference interpolated linearly in time;
//! - field error: ‖σ_v − σ_ref‖ / ‖σ_ref‖ over the final element Cauchy stresses (Frobenius
//!   norms, summed over elements).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;

/// An ablation file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AblationSpec {
    #[serde(default)]
    pub title: String,
    /// The scene, relative to the ablation file.
    pub scene: PathBuf,
    /// Overrides applied to every variant (e.g. a shorter program).
    #[serde(default)]
    pub set: Vec<String>,
    #[serde(rename = "variant")]
    pub variants: Vec<VariantSpec>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariantSpec {
    pub name: String,
    #[serde(default)]
    pub role: Role,
    #[serde(default)]
    pub set: Vec<String>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Role {
    Reference,
    NoiseFloor,
    #[default]
    Variant,
}

impl AblationSpec {
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: name.clone(),
            source,
        })?;
        let spec: Self = toml::from_str(&text).map_err(|e| ConfigError::Parse {
            path: name.clone(),
            message: e.to_string(),
        })?;
        let invalid = |message: String| ConfigError::Invalid {
            path: name.clone(),
            message,
        };
        let refs = spec
            .variants
            .iter()
            .filter(|v| v.role == Role::Reference)
            .count();
        if refs != 1 {
            return Err(invalid(format!(
                "exactly one variant needs role = \"reference\" (found {refs})"
            )));
        }
        let mut names: Vec<&str> = spec.variants.iter().map(|v| v.name.as_str()).collect();
        names.sort_unstable();
        if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
            return Err(invalid(format!("two variants are called '{}'", w[0])));
        }
        if let Some(v) = spec.variants.iter().find(|v| {
            v.name.is_empty()
                || !v
                    .name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        }) {
            return Err(invalid(format!(
                "variant name '{}' must be non-empty and use only letters, digits, '-', '_', '.'",
                v.name
            )));
        }
        Ok(spec)
    }
}

/// A run's nominal stress history: (time, stress) rows of `stress_strain.csv`.
pub fn read_curve(run: &Path) -> Result<Vec<(f64, f64)>, String> {
    Ok(super::analysis::read_rows(run)?
        .into_iter()
        .map(|r| (r.time_s, r.stress_mpa))
        .collect())
}

/// Final element stresses (MPa, Voigt) of `final_stress.csv`.
pub fn read_final_stress(run: &Path) -> Result<Vec<[f64; 6]>, String> {
    let path = run.join("final_stress.csv");
    super::analysis::numeric_rows(&path)?
        .into_iter()
        .map(|(line, v)| {
            <[f64; 6]>::try_from(v)
                .map_err(|_| format!("{}:{line}: expected 6 stresses", path.display()))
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
