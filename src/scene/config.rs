//! The scene's tables as serde structs, with their defaults and the conversions each table
//! makes of itself (the exact service's settings, the loading program, the grip speed).
//! Every table denies unknown keys, so a mistyped key is an error that names it and its line.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::loading::{Leg, Program};
pub use super::solver_spec::{SolverKind, SolverSpec, Stabilization};
use crate::atomistic::minimise::{MAX_ITERATIONS, MinimiseSettings, MinimiserKind};
use crate::diagnostics::DiagnosticsSpec;
use crate::error::base::ConfigError;
pub(super) use crate::error::base::value_error;
use crate::fe::NotchedBar;
use crate::io::vtu::VtuEncoding;
use crate::stress::exact::{DEFAULT_PLASTIC_DISSIPATION, DEFAULT_PLASTIC_STRESS_DROP};
use crate::stress::{CacheSettings, Guess, NonConvergencePolicy, ServiceSettings};
use crate::units::Units;

/// The most elements a scene may ask for: 10 million cells are 2.5 billion atoms, far past
/// what one machine relaxes; the limit stops a typo from exhausting memory.
pub const MAX_ELEMENTS: usize = 10_000_000;

/// A whole scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// One line saying what the scene is.
    #[serde(default)]
    pub title: String,
    /// RS-cell library file; `"default"` is cache/library.mstzlib, built if missing.
    #[serde(default = "default_library")]
    pub library: String,
    #[serde(default)]
    pub units: Units,
    pub mesh: MeshSpec,
    #[serde(default)]
    pub cells: CellsSpec,
    #[serde(default)]
    pub relaxation: RelaxationSpec,
    #[serde(default)]
    pub time: TimeSpec,
    pub loading: LoadingSpec,
    #[serde(default)]
    pub output: OutputSpec,
    /// The history-aware stress cache (off unless `enabled = true`).
    #[serde(default)]
    pub cache: CacheSettings,
    /// STZ diagnostics of chosen cells (nothing is computed or kept without this table).
    #[serde(default)]
    pub diagnostics: Option<DiagnosticsSpec>,
    #[serde(default)]
    pub checkpoint: CheckpointSpec,
    /// How the points are balanced between MPI ranks (runs of one process ignore it).
    #[serde(default)]
    pub balance: BalanceSpec,
    /// The macro solver: explicit dynamics (the default) or quasi-static equilibrium.
    #[serde(default, skip_serializing_if = "SolverSpec::is_explicit_default")]
    pub solver: SolverSpec,
}

/// Load balance between MPI ranks (docs/scaling.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BalanceSpec {
    /// Every this many steps, weigh the points by their measured cost over those steps and
    /// move whole groups off the slowest rank when that cuts its load by `min_gain` (0, the
    /// default: never; on the coarse bar the moves cost more than they gained,
    /// docs/scaling.md).
    pub every_steps: usize,
    /// Least cut of the slowest rank's load, as a fraction of it, worth moving points for.
    pub min_gain: f64,
}

impl Default for BalanceSpec {
    fn default() -> Self {
        Self {
            every_steps: 0,
            min_gain: 0.05,
        }
    }
}

/// When the run writes `checkpoint.mstzckpt` (see docs/scenes.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CheckpointSpec {
    /// Every this many steps (0: not by steps).
    pub every_steps: usize,
    /// Every this many minutes of wall time (0: not by time).
    pub every_minutes: f64,
    /// Largest total of `newton` Hessian factors (MB) kept in a checkpoint; above it they are
    /// left out and a resumed run refactorises (close to, not bitwise equal to, the
    /// uninterrupted run).
    pub max_factor_mb: f64,
}

impl Default for CheckpointSpec {
    fn default() -> Self {
        Self {
            every_steps: 0,
            every_minutes: 10.0,
            max_factor_mb: 1024.0,
        }
    }
}

fn default_library() -> String {
    "default".into()
}

/// The mesh: a generator or a Gmsh file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "kebab-case")]
pub enum MeshSpec {
    /// A box of `divisions` hexahedra, each split into six tetrahedra.
    Box {
        /// Edge lengths (m).
        size: [f64; 3],
        divisions: [usize; 3],
    },
    /// The single-notched bar of paper section 3.4.
    NotchedBar(NotchedBar),
    /// A Gmsh `.msh` 4.1 file (path relative to the scene file).
    Gmsh {
        file: PathBuf,
        /// Metres per mesh unit (1e-3 for a mesh in mm).
        scale: f64,
    },
}

/// Which RS-cell each quadrature point samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CellsSpec {
    /// `library`: a random library cell per point; `single`: cell `cell` everywhere.
    pub assignment: Assignment,
    /// The cell of `single`.
    pub cell: usize,
    /// `random` (a uniform random rotation per point) or `identity`.
    pub orientation: Orientation,
    /// Any u64; one beyond TOML's integers (2⁶³ − 1) may be written as a string of digits,
    /// as `--set cells.seed=18446744073709551615` passes it.
    #[serde(deserialize_with = "u64_or_digits")]
    pub seed: u64,
}

/// A u64 from a TOML integer or, for one beyond TOML's integers, a string of its digits.
fn u64_or_digits<'de, D: serde::Deserializer<'de>>(d: D) -> Result<u64, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Raw {
        Int(u64),
        Signed(i64),
        Float(f64),
        Text(String),
        Other(serde::de::IgnoredAny),
    }
    let bad = |t: &str| {
        serde::de::Error::custom(format!(
            "'{t}' is not a seed: expected an integer from 0 to 18446744073709551615"
        ))
    };
    match Raw::deserialize(d)? {
        Raw::Int(v) => Ok(v),
        Raw::Signed(v) => Err(bad(&v.to_string())),
        Raw::Float(v) => Err(bad(&v.to_string())),
        Raw::Other(_) => Err(bad("(not a number)")),
        Raw::Text(t) => t.trim().parse().map_err(|_| bad(&t)),
    }
}

impl Default for CellsSpec {
    fn default() -> Self {
        Self {
            assignment: Assignment::Library,
            cell: 0,
            orientation: Orientation::Random,
            seed: 1,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Assignment {
    Library,
    Single,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Orientation {
    Random,
    Identity,
}

/// How each RS-cell is relaxed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RelaxationSpec {
    /// `cg`, `fire`, `lbfgs` (default) or `newton`. `newton` is about twice as fast for
    /// strain steps near 1e-3 but keeps a Hessian factor of about 3 MB per point.
    pub minimiser: MinimiserKind,
    /// Tolerance on the largest atomic force (reduced units).
    pub ftol: f64,
    pub max_iterations: usize,
    pub on_nonconvergence: NonConvergencePolicy,
    /// Displacement (reduced length) from the guess that marks a plastic event.
    pub plastic_displacement: f64,
    /// Dissipation per atom (reduced energy: work along the step less energy gained) that
    /// marks a plastic event (`inf`: this criterion off).
    #[serde(skip_serializing_if = "is_default_dissipation")]
    pub plastic_dissipation: f64,
    /// Fall of the stress along the step's direction (reduced stress) that marks a plastic
    /// event (`inf`: this criterion off).
    #[serde(skip_serializing_if = "is_default_stress_drop")]
    pub plastic_stress_drop: f64,
    /// Starting positions: `cauchy-born` (the paper's) or `extrapolate` (also continue the
    /// last step's non-affine motion; fewer iterations on smooth paths).
    pub guess: Guess,
    /// Largest change of a component of F relaxed in one go; larger requests are split
    /// into equal substeps (0: never split).
    pub max_increment: f64,
    /// `newton` only: refactorise when a step contracts the gradient by less than this.
    pub refactor_contraction: f64,
    /// `newton` only: the most memory (MB, per process) the points' kept Hessian factors may
    /// hold after a step; the factors of the points relaxed longest ago are dropped first,
    /// and such a point factorises afresh at its next relaxation (`inf`: no limit).
    pub factor_memory_mb: f64,
}

/// A scene's force tolerance and iteration budget, looser than one cell's (the minimiser's
/// own defaults): an FE step changes F by ~1e-4, and its stress needs no tighter forces.
pub const SCENE_FTOL: f64 = 1e-8;
pub const SCENE_MAX_ITERATIONS: usize = 5000;

impl Default for RelaxationSpec {
    /// The exact service's defaults ([`ServiceSettings::default`]), at the scene's force
    /// tolerance and iteration budget.
    fn default() -> Self {
        let s = ServiceSettings::default();
        Self {
            minimiser: s.minimiser,
            ftol: SCENE_FTOL,
            max_iterations: SCENE_MAX_ITERATIONS,
            on_nonconvergence: s.on_nonconvergence,
            plastic_displacement: s.plastic_displacement,
            plastic_dissipation: s.plastic_dissipation,
            plastic_stress_drop: s.plastic_stress_drop,
            guess: s.guess,
            max_increment: s.max_increment,
            refactor_contraction: s.refactor_contraction,
            factor_memory_mb: s.factor_memory_mb,
        }
    }
}

fn is_default_dissipation(v: &f64) -> bool {
    *v == DEFAULT_PLASTIC_DISSIPATION
}

fn is_default_stress_drop(v: &f64) -> bool {
    *v == DEFAULT_PLASTIC_STRESS_DROP
}

impl RelaxationSpec {
    pub fn service_settings(&self) -> Result<ServiceSettings, ConfigError> {
        positive("relaxation.ftol", self.ftol)?;
        if !(self.factor_memory_mb > 0.0) {
            return Err(value_error(
                "relaxation.factor_memory_mb",
                &format!(
                    "must be > 0 (inf: no limit), found {}",
                    self.factor_memory_mb
                ),
            ));
        }
        positive("relaxation.plastic_displacement", self.plastic_displacement)?;
        for (field, v) in [
            ("relaxation.plastic_dissipation", self.plastic_dissipation),
            ("relaxation.plastic_stress_drop", self.plastic_stress_drop),
        ] {
            if !(v > 0.0) {
                return Err(value_error(
                    field,
                    &format!("must be > 0 (inf: this criterion off), found {v}"),
                ));
            }
        }
        if !(1..=MAX_ITERATIONS).contains(&self.max_iterations) {
            return Err(value_error(
                "relaxation.max_iterations",
                &format!(
                    "must be in 1..={MAX_ITERATIONS}, found {}",
                    self.max_iterations
                ),
            ));
        }
        Ok(ServiceSettings {
            minimiser: self.minimiser,
            minimise: MinimiseSettings {
                ftol: self.ftol,
                max_iterations: self.max_iterations,
                max_evaluations: 2 * self.max_iterations + 100,
                ..Default::default()
            },
            on_nonconvergence: self.on_nonconvergence,
            plastic_displacement: self.plastic_displacement,
            plastic_dissipation: self.plastic_dissipation,
            plastic_stress_drop: self.plastic_stress_drop,
            guess: self.guess,
            max_increment: {
                if !(self.max_increment >= 0.0 && self.max_increment.is_finite()) {
                    return Err(value_error(
                        "relaxation.max_increment",
                        &format!("must be finite and >= 0, found {}", self.max_increment),
                    ));
                }
                self.max_increment
            },
            refactor_contraction: {
                let c = self.refactor_contraction;
                if !(c > 0.0 && c < 1.0) {
                    return Err(value_error(
                        "relaxation.refactor_contraction",
                        &format!("must be between 0 and 1 (exclusive), found {c}"),
                    ));
                }
                c
            },
            factor_memory_mb: self.factor_memory_mb,
        })
    }
}

/// Time stepping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TimeSpec {
    /// Fixed step (s); when absent, `safety × 2/ω_max` from the mesh and the cells' moduli.
    pub dt: Option<f64>,
    /// Fraction of the stable step used when `dt` is absent.
    pub safety: f64,
    /// Mass-proportional damping coefficient α (1/s); 0 for none.
    pub damping: f64,
    /// What the damping resists: `rest` (all motion, including the drive's) or `grips` (only
    /// motion relative to the velocity field interpolated linearly between the grips, so
    /// the imposed deformation is not resisted; elastic ringing is).
    pub damping_reference: DampingReference,
    /// The run stops (cleanly, status "stopped at time.max_steps") after this many steps.
    pub max_steps: usize,
}

impl Default for TimeSpec {
    fn default() -> Self {
        Self {
            dt: None,
            safety: 0.5,
            damping: 0.0,
            damping_reference: DampingReference::Rest,
            max_steps: 1_000_000,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DampingReference {
    Rest,
    Grips,
}

/// Boundary conditions and the loading program.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadingSpec {
    /// Axis normal to the two gripped faces (`x`, `y`, `z`): the gauge length runs along it.
    pub axis: Axis,
    /// Displacement component that is driven: equal to `axis` for tension/compression,
    /// another axis for shear.
    pub component: Axis,
    /// Node sets of the two grips; default `<axis>min` and `<axis>max`.
    #[serde(default)]
    pub minus_set: Option<String>,
    #[serde(default)]
    pub plus_set: Option<String>,
    /// `one`: the plus face moves, the minus face is held in `component`; `both`: the faces
    /// move with opposite velocities.
    #[serde(default)]
    pub ends: Ends,
    /// `free`: only `component` is prescribed on the grips; `clamped`: the other two
    /// components are held at zero too.
    #[serde(default)]
    pub grips: Grips,
    /// Nominal strain rate (1/s); or give `velocity`.
    #[serde(default)]
    pub rate: Option<f64>,
    /// Speed of each moving grip (m/s), instead of `rate`.
    #[serde(default)]
    pub velocity: Option<f64>,
    /// Time (s) over which the grip speed changes between 0 and full speed; 0 for
    /// instantaneous changes (as in the paper). With a ramp the grips also slow down ahead of
    /// each strain target that another leg follows, so that they stop on it (the last leg
    /// ends at full speed); a ramp of about one period of the specimen's lowest elastic mode
    /// (4L/c for a grip at one end) avoids ringing.
    #[serde(default)]
    pub ramp_seconds: f64,
    /// The legs, in order.
    pub program: Vec<LegSpec>,
    #[serde(default = "one")]
    pub repeat: usize,
}

fn one() -> usize {
    1
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    pub fn index(self) -> usize {
        self as usize
    }

    pub fn name(self) -> &'static str {
        ["x", "y", "z"][self as usize]
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Ends {
    #[default]
    One,
    Both,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Grips {
    #[default]
    Free,
    Clamped,
}

/// One leg as written: exactly one of the three keys.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LegSpec {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub strain: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stress_mpa: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hold_seconds: Option<f64>,
}

impl LoadingSpec {
    pub fn program(&self) -> Result<Program, ConfigError> {
        let legs = self
            .program
            .iter()
            .enumerate()
            .map(|(i, l)| match (l.strain, l.stress_mpa, l.hold_seconds) {
                (Some(strain), None, None) => Ok(Leg::Strain { strain }),
                (None, Some(stress_mpa), None) => Ok(Leg::Stress { stress_mpa }),
                (None, None, Some(hold_seconds)) => Ok(Leg::Hold { hold_seconds }),
                _ => Err(value_error(
                    &format!("loading.program[{i}]"),
                    "give exactly one of strain, stress_mpa, hold_seconds",
                )),
            })
            .collect::<Result<Vec<_>, _>>()?;
        Program::new(legs, self.repeat)
    }

    pub fn minus_name(&self) -> String {
        self.minus_set
            .clone()
            .unwrap_or_else(|| format!("{}min", self.axis.name()))
    }

    pub fn plus_name(&self) -> String {
        self.plus_set
            .clone()
            .unwrap_or_else(|| format!("{}max", self.axis.name()))
    }

    /// Grip speed (m/s) and nominal strain rate (1/s) for a gauge length (m).
    pub fn speed_and_rate(&self, gauge: f64) -> Result<(f64, f64), ConfigError> {
        let ends = match self.ends {
            Ends::One => 1.0,
            Ends::Both => 2.0,
        };
        match (self.rate, self.velocity) {
            (Some(rate), None) => {
                positive("loading.rate", rate)?;
                Ok((rate * gauge / ends, rate))
            }
            (None, Some(v)) => {
                positive("loading.velocity", v)?;
                Ok((v, ends * v / gauge))
            }
            _ => Err(value_error(
                "loading",
                "give exactly one of rate (1/s) and velocity (m/s)",
            )),
        }
    }
}

/// What to write.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSpec {
    /// A stress–strain row every this many steps (the last step is always written).
    pub every: usize,
    /// Nominal strains at which to write a VTU snapshot (each time the strain crosses one).
    pub fields_at: Vec<f64>,
    /// Also a VTU snapshot every this many steps, for a regular series (0: none).
    pub fields_every: usize,
    /// How the VTU files store their arrays.
    pub vtu_encoding: VtuEncoding,
    /// Nominal strains at which to draw X–Z maps of the equivalent shear strain.
    pub maps_at: Vec<f64>,
    /// Write a VTU snapshot of the final state.
    pub final_fields: bool,
    /// Show a progress bar (when the output is a terminal).
    pub progress: bool,
}

impl Default for OutputSpec {
    fn default() -> Self {
        Self {
            every: 1,
            fields_at: Vec::new(),
            fields_every: 0,
            vtu_encoding: VtuEncoding::default(),
            maps_at: Vec::new(),
            final_fields: true,
            progress: true,
        }
    }
}

pub(super) fn positive(field: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(value_error(
            field,
            &format!("must be finite and > 0, found {v}"),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scene_relaxes_with_the_services_defaults_but_for_its_tolerance() {
        let scene = RelaxationSpec::default().service_settings().unwrap();
        let service = ServiceSettings::default();
        assert_eq!(scene.minimise.ftol, SCENE_FTOL);
        assert_eq!(scene.minimise.max_iterations, SCENE_MAX_ITERATIONS);
        assert_eq!(
            ServiceSettings {
                minimise: service.minimise,
                ..scene
            },
            service
        );
    }
}
