//! Accuracy-versus-speed ablation: one scene run in several variants, each compared with a
//! reference variant (normally the exact run, cache off).
//!
//! An ablation file (TOML) names the scene, overrides applied to every variant, and the
//! variants with their own overrides; one variant is the `reference`, any may be a
//! `noise-floor` (an exact run that differs only in a harmless detail, such as the starting
//! guess or the minimiser: trajectories after plastic events are chaotic, so the largest error
//! of these runs is the error below which differences mean nothing).
//!
//! Each variant is compared with the reference by analysis/compare.rs (the curve and field
//! errors, as `mstz analyse compare` reports them).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::base::{ConfigError, read_toml};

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
        let spec: Self = read_toml(path)?;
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

/// Smallest, median and largest of a set of differences (NaN for none).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    pub min: f64,
    pub median: f64,
    pub max: f64,
}

impl Spread {
    fn of(values: impl Iterator<Item = f64>) -> Self {
        let mut v: Vec<f64> = values.filter(|x| !x.is_nan()).collect();
        v.sort_by(f64::total_cmp);
        match v.len() {
            0 => Self {
                min: f64::NAN,
                median: f64::NAN,
                max: f64::NAN,
            },
            n => Self {
                min: v[0],
                median: v[n / 2],
                max: v[n - 1],
            },
        }
    }
}

/// The noise floor sampled from a set of exact runs that differ only in harmless details
/// (starting guess, minimiser, a tighter force tolerance): their pairwise curve differences,
/// over the run and up to the reference's peak. A run is within the floor when its
/// difference from every exact run is no larger than the largest difference among them.
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseFloor {
    /// The exact runs' names and curves (time, nominal stress).
    pub runs: Vec<(String, Vec<(f64, f64)>)>,
    /// The time the differences "to the peak" stop at.
    pub peak_time: f64,
    /// (a, b, over the run, to the peak) for every pair of exact runs.
    pub pairs: Vec<(String, String, f64, f64)>,
    pub over_run: Spread,
    pub to_peak: Spread,
}

/// The larger of the two one-sided curve differences of `a` and `b` up to `t`.
fn difference(a: &[(f64, f64)], b: &[(f64, f64)], t: f64) -> f64 {
    let ab = super::compare::curve_error_until(a, b, t);
    let ba = super::compare::curve_error_until(b, a, t);
    ab.max(ba)
}

impl NoiseFloor {
    /// The floor of `runs` (the reference first: its peak sets the time "to the peak").
    pub fn sample(runs: Vec<(String, Vec<(f64, f64)>)>) -> Self {
        let peak_time = runs
            .first()
            .map_or(f64::NAN, |r| super::compare::peak_time(&r.1));
        let mut pairs = Vec::new();
        for (i, (na, a)) in runs.iter().enumerate() {
            for (nb, b) in &runs[i + 1..] {
                pairs.push((
                    na.clone(),
                    nb.clone(),
                    difference(a, b, f64::INFINITY),
                    difference(a, b, peak_time),
                ));
            }
        }
        Self {
            over_run: Spread::of(pairs.iter().map(|p| p.2)),
            to_peak: Spread::of(pairs.iter().map(|p| p.3)),
            runs,
            peak_time,
            pairs,
        }
    }

    /// The largest difference of `curve` from the exact runs other than `name` (itself),
    /// over the run and up to the peak.
    pub fn largest_from_exact(&self, name: &str, curve: &[(f64, f64)]) -> (f64, f64) {
        let others = self.runs.iter().filter(|r| r.0 != name);
        others.fold((f64::NAN, f64::NAN), |(run, peak), (_, e)| {
            (
                run.max(difference(e, curve, f64::INFINITY)),
                peak.max(difference(e, curve, self.peak_time)),
            )
        })
    }

    /// The exact runs' envelope on the first run's times: (t, lowest, highest) of the curves
    /// interpolated there.
    pub fn envelope(&self) -> Vec<(f64, f64, f64)> {
        let Some((_, grid)) = self.runs.first() else {
            return Vec::new();
        };
        grid.iter()
            .map(|&(t, _)| {
                let (lo, hi) = self
                    .runs
                    .iter()
                    .filter_map(|(_, c)| interpolate(c, t))
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), s| {
                        (lo.min(s), hi.max(s))
                    });
                (t, lo, hi)
            })
            .collect()
    }
}

/// `curve` (sorted by time) linearly interpolated at `t`; none outside its times.
fn interpolate(curve: &[(f64, f64)], t: f64) -> Option<f64> {
    let k = curve.partition_point(|p| p.0 < t);
    if k == 0 {
        return (curve.first()?.0 == t).then(|| curve[0].1);
    }
    let (t1, s1) = *curve.get(k)?;
    let (t0, s0) = curve[k - 1];
    let w = if t1 > t0 { (t - t0) / (t1 - t0) } else { 1.0 };
    Some(s0 + w * (s1 - s0))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(slope: f64, wiggle: f64) -> Vec<(f64, f64)> {
        (0..=10)
            .map(|k| {
                let t = k as f64;
                let s = slope * t.min(5.0) - (t - 5.0).max(0.0) + wiggle * (t - 5.0).max(0.0);
                (t, s)
            })
            .collect()
    }

    #[test]
    fn the_floor_is_the_largest_pairwise_difference_and_a_run_is_within_it_against_all() {
        // three exact runs the same up to the peak at t = 5, apart after it
        let floor = NoiseFloor::sample(vec![
            ("a".into(), line(1.0, 0.0)),
            ("b".into(), line(1.0, 0.1)),
            ("c".into(), line(1.0, -0.2)),
        ]);
        assert_eq!(floor.peak_time, 5.0);
        assert_eq!(floor.pairs.len(), 3);
        // the scale is max |σ| = 5; at t = 10 the runs are at 0, 0.5 and −1: b–c differ most
        assert!(
            (floor.over_run.max - 1.5 / 5.0).abs() < 1e-12,
            "{:?}",
            floor.over_run
        );
        assert!((floor.over_run.min - 0.5 / 5.0).abs() < 1e-12);
        assert!(floor.over_run.min < floor.over_run.max);
        assert!(floor.to_peak.max < 1e-12, "{:?}", floor.to_peak);
        // a run between b and c is within the floor; one beyond c is not, though it is
        // within the floor's size of a
        let inside = line(1.0, 0.05);
        let (run, peak) = floor.largest_from_exact("v", &inside);
        assert!(run <= floor.over_run.max && peak <= 1e-12);
        let outside = line(1.0, 0.15);
        let (run, _) = floor.largest_from_exact("v", &outside);
        assert!(run > floor.over_run.max, "{run} {:?}", floor.over_run);
        // the envelope holds every exact curve
        for (t, lo, hi) in floor.envelope() {
            for (_, c) in &floor.runs {
                let s = interpolate(c, t).unwrap();
                assert!(lo <= s && s <= hi);
            }
        }
    }
}
