//! Athermal quasi-static (AQS) homogeneous deformation of one cell: a strain program along a
//! path, each state mapped affinely from the last and relaxed at fixed cell by a
//! [`StressService`]. `mstz aqs` and the Python module's `mstz.aqs` both run [`run_aqs`].

use std::ops::ControlFlow;

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use crate::atomistic::voigt::voigt;
use crate::error::base::ConfigError;
use crate::stress::{EventSignals, PointState, StressError, StressService};

/// The most steps of one leg of an AQS program.
pub const MAX_AQS_STEPS: usize = 10_000_000;

/// A homogeneous deformation path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AqsPath {
    /// Simple shear, F13 = γ.
    ShearXz,
    /// Uniaxial strain, F11 = 1 + ε.
    UniaxialX,
    /// Simple shear 0 → +max → −max → 0.
    CyclicXz,
}

impl AqsPath {
    pub const NAMES: [&'static str; 3] = ["shear-xz", "uniaxial-x", "cyclic-xz"];

    /// `shear-xz`, `uniaxial-x` or `cyclic-xz`.
    pub fn parse(name: &str) -> Result<Self, ConfigError> {
        match name {
            "shear-xz" => Ok(Self::ShearXz),
            "uniaxial-x" => Ok(Self::UniaxialX),
            "cyclic-xz" => Ok(Self::CyclicXz),
            other => Err(ConfigError::UnknownName {
                what: "AQS path",
                found: other.into(),
                expected: "shear-xz, uniaxial-x, cyclic-xz",
            }),
        }
    }

    /// [`Self::strains`], refusing a `max` or `step` that is not finite and > 0 and programs
    /// of more than [`MAX_AQS_STEPS`] steps.
    pub fn program(self, max: f64, step: f64) -> Result<Vec<f64>, ConfigError> {
        for (field, x) in [("max", max), ("step", step)] {
            if !(x.is_finite() && x > 0.0) {
                return Err(ConfigError::value(
                    field,
                    format!("must be finite and > 0, found {x}"),
                ));
            }
        }
        if step > max {
            return Err(ConfigError::value(
                "step",
                format!("{step:e} is larger than --max {max:e}: the program would take no step"),
            ));
        }
        if max / step > MAX_AQS_STEPS as f64 {
            return Err(ConfigError::value(
                "step",
                format!(
                    "{step:e} makes {:.0} steps to {max:e} (at most {MAX_AQS_STEPS})",
                    max / step
                ),
            ));
        }
        Ok(self.strains(max, step))
    }

    /// The strain program from 0 to `max` (and back, for the cyclic path) in steps of
    /// `step`; both must be finite and > 0.
    pub fn strains(self, max: f64, step: f64) -> Vec<f64> {
        let n = (max / step).round() as i64;
        let up = (0..=n).map(|k| k as f64 * step);
        match self {
            Self::ShearXz | Self::UniaxialX => up.collect(),
            Self::CyclicXz => {
                let mut v: Vec<f64> = up.collect();
                v.extend((-n..n).rev().map(|k| k as f64 * step));
                v.extend((-n + 1..=0).map(|k| k as f64 * step));
                v
            }
        }
    }

    /// The deformation gradient at `strain`.
    pub fn deformation(self, strain: f64) -> Matrix3<f64> {
        let mut f = Matrix3::identity();
        match self {
            Self::ShearXz | Self::CyclicXz => f[(0, 2)] = strain,
            Self::UniaxialX => f[(0, 0)] = 1.0 + strain,
        }
        f
    }

    /// The Voigt index of the stress component the path loads (xx or xz).
    pub fn loaded_component(self) -> usize {
        match self {
            Self::UniaxialX => 0,
            Self::ShearXz | Self::CyclicXz => 4,
        }
    }
}

/// The columns of an AQS table, in the order of `mstz aqs`'s CSV.
pub const AQS_COLUMNS: [&str; 15] = [
    "step",
    "strain",
    "energy_per_atom",
    "sxx",
    "syy",
    "szz",
    "syz",
    "sxz",
    "sxy",
    "force_evals",
    "plastic_event",
    "dissipation_per_atom",
    "displacement_event",
    "dissipation_event",
    "stress_drop_event",
];

/// One relaxed state of an AQS run. Stresses are Cauchy, Voigt order (xx yy zz yz xz xy),
/// tension positive, reduced units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AqsRow {
    pub step: usize,
    pub strain: f64,
    pub energy_per_atom: f64,
    pub stress: [f64; 6],
    pub force_evals: usize,
    /// Any of `events`' criteria fired.
    pub plastic_event: bool,
    /// Work along the step less the energy gained, per atom (NaN at the first state).
    pub dissipation_per_atom: f64,
    pub events: EventSignals,
}

impl AqsRow {
    /// The row as `mstz aqs` writes it (the columns of [`AQS_COLUMNS`]).
    pub fn csv_line(&self) -> String {
        let s = self.stress;
        format!(
            "{},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{},{},{:e},{},{},{}\n",
            self.step,
            self.strain,
            self.energy_per_atom,
            s[0],
            s[1],
            s[2],
            s[3],
            s[4],
            s[5],
            self.force_evals,
            u8::from(self.plastic_event),
            self.dissipation_per_atom,
            u8::from(self.events.displacement),
            u8::from(self.events.dissipation),
            u8::from(self.events.stress_drop),
        )
    }
}

/// Why an AQS run ended early.
#[derive(Debug, thiserror::Error)]
pub enum AqsError {
    #[error("step {step}, strain {strain:e}: {source}")]
    Step {
        step: usize,
        strain: f64,
        #[source]
        source: StressError,
    },
    #[error("stopped at step {step} of {steps}")]
    Stopped { step: usize, steps: usize },
}

/// Relaxes `state` at each strain of `program` along `path`, in order, calling `on_step`
/// after each row (which may stop the run with [`ControlFlow::Break`]). Returns every row.
pub fn run_aqs<S: StressService + ?Sized>(
    service: &S,
    state: &mut PointState,
    path: AqsPath,
    program: &[f64],
    mut on_step: impl FnMut(&AqsRow) -> ControlFlow<()>,
) -> Result<Vec<AqsRow>, AqsError> {
    let mut rows = Vec::with_capacity(program.len());
    for (step, &strain) in program.iter().enumerate() {
        let r = service
            .evaluate(state, &path.deformation(strain))
            .map_err(|source| AqsError::Step {
                step,
                strain,
                source,
            })?;
        let row = AqsRow {
            step,
            strain,
            energy_per_atom: r.energy_per_atom,
            stress: voigt(&r.sigma),
            force_evals: r.relax.evaluations,
            plastic_event: r.plastic_event,
            dissipation_per_atom: r.dissipation_per_atom,
            events: r.events,
        };
        rows.push(row);
        if on_step(&row).is_break() {
            return Err(AqsError::Stopped {
                step,
                steps: program.len(),
            });
        }
    }
    Ok(rows)
}

/// The least-squares slope of the loaded stress component over the first six rows: the
/// modulus `dσxx/dε` (uniaxial strain) or `dσxz/dγ` (shear).
pub fn initial_slope(path: AqsPath, rows: &[AqsRow]) -> f64 {
    let first: Vec<(f64, f64)> = rows
        .iter()
        .take(6)
        .map(|r| (r.strain, r.stress[path.loaded_component()]))
        .collect();
    let n = first.len() as f64;
    let (sx, sy) = first.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    let (sxx, sxy) = first
        .iter()
        .fold((0.0, 0.0), |a, p| (a.0 + p.0 * p.0, a.1 + p.0 * p.1));
    (n * sxy - sx * sy) / (n * sxx - sx * sx)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn programs_start_at_zero_and_cyclic_returns() {
        let p = AqsPath::ShearXz.strains(0.01, 0.005);
        assert_eq!(p, vec![0.0, 0.005, 0.01]);
        let c = AqsPath::CyclicXz.strains(0.01, 0.005);
        assert_eq!(
            c,
            vec![0.0, 0.005, 0.01, 0.005, 0.0, -0.005, -0.01, -0.005, 0.0]
        );
    }

    #[test]
    fn paths_parse_their_names_and_refuse_others() {
        for name in AqsPath::NAMES {
            let p = AqsPath::parse(name).unwrap();
            assert_eq!(serde_json::to_string(&p).unwrap(), format!("\"{name}\""));
        }
        let err = AqsPath::parse("shear").unwrap_err().to_string();
        assert!(err.contains("'shear'") && err.contains("shear-xz"), "{err}");
        for (max, step) in [(0.1, 0.0), (f64::NAN, 1e-3), (0.1, -1e-3), (1.0, 1e-9)] {
            assert!(AqsPath::ShearXz.program(max, step).is_err(), "{max} {step}");
        }
    }
}
