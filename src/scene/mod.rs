//! Scenes: a TOML file that says what to simulate (docs/scenes.md has the schema).
//!
//! Every table denies unknown keys, so a mistyped key is an error that names it and its line.
//! `--set key.path=value` overrides are applied to the parsed TOML before it is checked, so
//! they are checked the same way.

pub mod ablation;
pub mod analysis;
pub mod checkpoint;
pub mod loading;
pub mod run;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::atomistic::minimise::{MinimiseSettings, MinimiserKind, StaleNewton};
use crate::diagnostics::DiagnosticsSpec;
use crate::error::ConfigError;
use crate::fe::NotchedBar;
use crate::io::vtu::VtuEncoding;
use crate::stress::{CacheSettings, Guess, NonConvergencePolicy, ServiceSettings};
use crate::units::Units;
use loading::{Leg, Program};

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
    pub seed: u64,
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
    pub minimiser: String,
    /// Tolerance on the largest atomic force (reduced units).
    pub ftol: f64,
    pub max_iterations: usize,
    pub on_nonconvergence: NonConvergencePolicy,
    /// Displacement (reduced length) from the guess that marks a plastic event.
    pub plastic_displacement: f64,
    /// Starting positions: `cauchy-born` (the paper's) or `extrapolate` (also continue the
    /// last step's non-affine motion; fewer iterations on smooth paths).
    pub guess: Guess,
    /// Largest change of a component of F relaxed in one go; larger requests are split
    /// into equal substeps (0: never split).
    pub max_increment: f64,
    /// `newton` only: refactorise when a step contracts the gradient by less than this.
    pub refactor_contraction: f64,
}

impl Default for RelaxationSpec {
    fn default() -> Self {
        Self {
            minimiser: "lbfgs".into(),
            ftol: 1e-8,
            max_iterations: 5000,
            on_nonconvergence: NonConvergencePolicy::default(),
            plastic_displacement: 0.1,
            guess: Guess::CauchyBorn,
            max_increment: 0.02,
            refactor_contraction: StaleNewton::DEFAULT_CONTRACTION,
        }
    }
}

impl RelaxationSpec {
    pub fn service_settings(&self) -> Result<ServiceSettings, ConfigError> {
        let minimiser = MinimiserKind::parse(&self.minimiser).map_err(|e| ConfigError::Value {
            field: "relaxation.minimiser".into(),
            message: e.to_string(),
        })?;
        positive("relaxation.ftol", self.ftol)?;
        positive("relaxation.plastic_displacement", self.plastic_displacement)?;
        if self.max_iterations == 0 {
            return Err(value_error("relaxation.max_iterations", "must be >= 1"));
        }
        Ok(ServiceSettings {
            minimiser,
            minimise: MinimiseSettings {
                ftol: self.ftol,
                max_iterations: self.max_iterations,
                max_evaluations: 2 * self.max_iterations + 100,
                ..Default::default()
            },
            on_nonconvergence: self.on_nonconvergence,
            plastic_displacement: self.plastic_displacement,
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
            lowest_mode: false,
            lowest_mode_evaluations: 0,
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
        Program::new(legs, self.repeat).map_err(|m| value_error("loading", &m))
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

fn value_error(field: &str, message: &str) -> ConfigError {
    ConfigError::Value {
        field: field.into(),
        message: message.into(),
    }
}

fn positive(field: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(value_error(
            field,
            &format!("must be finite and > 0, found {v}"),
        ))
    }
}

impl Scene {
    /// Reads a scene file and applies `key.path=value` overrides.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text, path, overrides)
    }

    /// Parses scene text (`path` names it in errors).
    pub fn parse(text: &str, path: &Path, overrides: &[String]) -> Result<Self, ConfigError> {
        let name = path.display().to_string();
        // Parse the file as written first, so that errors carry its line numbers.
        let scene: Scene = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: name.clone(),
            message: e.to_string(),
        })?;
        let scene = if overrides.is_empty() {
            scene
        } else {
            let table: toml::Table = toml::from_str(text).map_err(|e| ConfigError::Parse {
                path: name.clone(),
                message: e.to_string(),
            })?;
            Self::with_overrides(table, &name, overrides)?
        };
        if let MeshSpec::Gmsh { file, .. } = &scene.mesh {
            let resolved = Self::resolve(path, file);
            if !resolved.is_file() {
                return Err(ConfigError::Invalid {
                    path: name,
                    message: format!("mesh.file: {}: no such file", resolved.display()),
                });
            }
        }
        scene.validate(&name).map_err(|e| match e {
            ConfigError::Invalid { .. } | ConfigError::Parse { .. } => e,
            other => ConfigError::Invalid {
                path: name.clone(),
                message: other.to_string(),
            },
        })?;
        Ok(scene)
    }

    /// The scene of a file's table (which parsed as a scene) with `--set` overrides applied in
    /// order. The file parsed alone, so an error comes from the overrides: the one whose
    /// omission lets the rest parse is named with the message (all of them when none is).
    fn with_overrides(
        table: toml::Table,
        name: &str,
        overrides: &[String],
    ) -> Result<Self, ConfigError> {
        let parse = |skip: Option<usize>| -> Result<Scene, ConfigError> {
            let mut t = table.clone();
            for (k, o) in overrides.iter().enumerate() {
                if Some(k) != skip {
                    apply_override(&mut t, o)?;
                }
            }
            let merged = toml::to_string(&t).expect("a TOML table serialises");
            toml::from_str(&merged).map_err(|e: toml::de::Error| ConfigError::Parse {
                path: String::new(),
                message: e.message().to_string(),
            })
        };
        let message = match parse(None) {
            Ok(scene) => return Ok(scene),
            Err(ConfigError::Parse { message, .. }) => message,
            Err(other) => return Err(other),
        };
        let culprit = (0..overrides.len()).find(|&k| parse(Some(k)).is_ok());
        let named = match culprit {
            Some(k) => overrides[k].clone(),
            None => overrides.join(" --set "),
        };
        Err(ConfigError::Parse {
            path: format!("{name} with --set {named}"),
            message,
        })
    }

    /// Checks values that types cannot.
    pub fn validate(&self, name: &str) -> Result<(), ConfigError> {
        let invalid = |message: String| ConfigError::Invalid {
            path: name.to_string(),
            message,
        };
        self.units.validate().map_err(invalid)?;
        match &self.mesh {
            MeshSpec::Box { size, divisions } => {
                for (i, s) in size.iter().enumerate() {
                    positive(&format!("mesh.size[{i}]"), *s)?;
                }
                if divisions.contains(&0) {
                    return Err(value_error("mesh.divisions", "every count must be >= 1"));
                }
                let tets = divisions.iter().try_fold(6usize, |a, &d| a.checked_mul(d));
                if tets.is_none_or(|t| t > MAX_ELEMENTS) {
                    return Err(value_error(
                        "mesh.divisions",
                        &format!(
                            "{divisions:?} gives more than {MAX_ELEMENTS} tetrahedra (each holds a 250-atom cell)"
                        ),
                    ));
                }
            }
            MeshSpec::NotchedBar(bar) => {
                bar.validate()
                    .map_err(|e| value_error("mesh", &e.to_string()))?;
                let tets = [bar.nx, bar.ny, bar.nz]
                    .iter()
                    .try_fold(6usize, |a, &d| a.checked_mul(d));
                if tets.is_none_or(|t| t > MAX_ELEMENTS) {
                    return Err(value_error(
                        "mesh.nx, mesh.ny, mesh.nz",
                        &format!("give more than {MAX_ELEMENTS} tetrahedra"),
                    ));
                }
            }
            MeshSpec::Gmsh { scale, .. } => positive("mesh.scale", *scale)?,
        }
        if let Some(dt) = self.time.dt {
            positive("time.dt", dt)?;
        }
        positive("time.safety", self.time.safety)?;
        if !(self.time.damping >= 0.0 && self.time.damping.is_finite()) {
            return Err(value_error(
                "time.damping",
                &format!("must be finite and >= 0, found {}", self.time.damping),
            ));
        }
        for (field, v) in [
            ("checkpoint.every_minutes", self.checkpoint.every_minutes),
            ("checkpoint.max_factor_mb", self.checkpoint.max_factor_mb),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(value_error(
                    field,
                    &format!("must be finite and >= 0, found {v}"),
                ));
            }
        }
        if let Some(d) = &self.diagnostics {
            d.validate(None).map_err(invalid)?;
        }
        if self.output.every == 0 {
            return Err(value_error("output.every", "must be >= 1"));
        }
        for (field, list) in [
            ("output.fields_at", &self.output.fields_at),
            ("output.maps_at", &self.output.maps_at),
        ] {
            if let Some(v) = list.iter().find(|v| !v.is_finite()) {
                return Err(value_error(field, &format!("must be finite, found {v}")));
            }
        }
        if !(self.loading.ramp_seconds >= 0.0 && self.loading.ramp_seconds.is_finite()) {
            return Err(value_error(
                "loading.ramp_seconds",
                &format!(
                    "must be finite and >= 0, found {}",
                    self.loading.ramp_seconds
                ),
            ));
        }
        self.relaxation.service_settings()?;
        self.cache.validate().map_err(invalid)?;
        self.loading.program()?;
        // Checks that exactly one of rate and velocity is given, finite and positive.
        self.loading.speed_and_rate(1.0)?;
        Ok(())
    }

    /// A path in the scene resolved against the scene file's folder.
    pub fn resolve(scene_path: &Path, file: &Path) -> PathBuf {
        if file.is_absolute() {
            file.to_path_buf()
        } else {
            scene_path.parent().unwrap_or(Path::new(".")).join(file)
        }
    }
}

/// Applies `a.b.c=value` to a TOML table; the value is parsed as TOML (number, bool, array,
/// string in quotes) and taken as a bare string when it does not parse.
pub fn apply_override(table: &mut toml::Table, text: &str) -> Result<(), ConfigError> {
    let (key, value) = text
        .split_once('=')
        .ok_or_else(|| value_error("--set", &format!("expected key.path=value, found '{text}'")))?;
    let key = key.trim();
    let value_text = value.trim();
    let value: toml::Value = toml::from_str::<toml::Table>(&format!("v = {value_text}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(value_text.to_string()));
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(value_error("--set", &format!("bad key '{key}'")));
    }
    let mut node = table;
    for part in &parts[..parts.len() - 1] {
        let entry = node
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        node = entry
            .as_table_mut()
            .ok_or_else(|| value_error("--set", &format!("'{part}' in '{key}' is not a table")))?;
    }
    node.insert(parts[parts.len() - 1].to_string(), value);
    Ok(())
}
