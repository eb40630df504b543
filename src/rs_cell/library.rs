//! The RS-cell library: independently quenched glasses, stored under `cache/`.
//!
//! File layout (little endian): magic `MSTZLIB\0` (8 bytes), format version (u32), payload
//! length (u64), CRC-32 of the payload (u32), then the payload — a [`Library`] in MessagePack
//! (rmp-serde, named fields). A file with another magic, version, length or checksum is
//! refused with a message that says which.

use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::Matrix3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::quench::{QuenchProtocol, ZeroStressReport, quench_glass};
use crate::atomistic::elastic::{IsotropicModuli, isotropic_moduli, relaxed_tangent};
use crate::atomistic::system::DEFAULT_SKIN;
use crate::atomistic::system::{MAX_NEIGHBOURS, neighbours_per_atom};
use crate::atomistic::voigt::voigt;
use crate::atomistic::{
    Cell, CutoffKind, LennardJones, Mixture, PairPotential, Request, System, Workspace,
};
use crate::error::base::{ConfigError, LibraryError};
use crate::io::framed::{self, FrameError};

pub const LIBRARY_MAGIC: &[u8; 8] = b"MSTZLIB\0";
pub const LIBRARY_VERSION: u32 = 1;

/// Default library location, relative to the working directory.
pub fn default_library_path() -> PathBuf {
    PathBuf::from("cache").join("library.mstzlib")
}

/// One quenched, stress-free glass.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GlassCell {
    pub id: usize,
    /// Seed of this cell's random stream.
    pub seed: u64,
    /// Cell matrix, row-major, columns are the cell vectors.
    pub h: [f64; 9],
    pub types: Vec<u8>,
    /// Cartesian positions, wrapped into the cell.
    pub positions: Vec<[f64; 3]>,
    pub energy_per_atom: f64,
    /// Cauchy stress after the zero-stress relaxation, Voigt order.
    pub residual_stress: [f64; 6],
    pub max_force: f64,
    pub density: f64,
    pub zero_stress: ZeroStressReport,
    /// Isotropic averages of the relaxed stiffness at the stress-free state (Voigt
    /// projection of the relaxed tangent) and the longitudinal wave speed; reduced units.
    #[serde(default)]
    pub moduli: Option<IsotropicModuli>,
}

impl GlassCell {
    /// Moduli from the relaxed tangent at the stored (stress-free) state.
    pub fn compute_moduli(&self, potential: &LennardJones) -> Option<IsotropicModuli> {
        let system = self.system();
        let t = relaxed_tangent(potential, &system, &nalgebra::Matrix3::identity()).ok()?;
        Some(isotropic_moduli(&t.relaxed, system.density()))
    }

    /// A library cell from a configuration relaxed elsewhere (a LAMMPS data file, a test
    /// glass): energy, stress, force and moduli are evaluated here; nothing is relaxed.
    pub fn from_system(id: usize, system: &System, potential: &LennardJones) -> Self {
        let mut ws = Workspace::new(potential.cutoff(), DEFAULT_SKIN);
        let mut forces = vec![[0.0; 3]; system.len()];
        let eval = ws.evaluate_system(potential, system, &mut forces, Request::ALL);
        let n = system.len() as f64;
        let residual_stress = voigt(&(eval.virial / system.cell.volume()));
        let max_force = forces
            .iter()
            .map(|f| f.iter().map(|x| x.abs()).fold(0.0, f64::max))
            .fold(0.0, f64::max);
        let h = system.cell.matrix();
        let moduli = relaxed_tangent(potential, system, &Matrix3::identity())
            .ok()
            .map(|t| isotropic_moduli(&t.relaxed, system.density()));
        Self {
            id,
            seed: 0,
            h: std::array::from_fn(|k| h[(k / 3, k % 3)]),
            types: system.types.clone(),
            positions: system.positions.clone(),
            energy_per_atom: eval.energy / n,
            residual_stress,
            max_force,
            density: system.density(),
            zero_stress: ZeroStressReport {
                cell_iterations: 0,
                force_evaluations: 0,
                residual_stress,
                max_force,
                converged: false,
            },
            moduli,
        }
    }

    /// The glass as a [`System`].
    pub fn system(&self) -> System {
        let h = Matrix3::from_row_slice(&self.h);
        let cell = Cell::new(h).expect("library cells have valid matrices");
        System::new(cell, self.types.clone(), self.positions.clone())
            .expect("library cells are consistent")
    }
}

/// Settings that define a library.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LibrarySpec {
    pub cells: usize,
    pub seed: u64,
    pub mixture: Mixture,
    pub cutoff: CutoffKind,
    pub protocol: QuenchProtocol,
}

impl Default for LibrarySpec {
    fn default() -> Self {
        Self {
            cells: 16,
            seed: 2018,
            mixture: Mixture::kob_andersen(),
            cutoff: CutoffKind::Smooth,
            protocol: QuenchProtocol::default(),
        }
    }
}

impl LibrarySpec {
    /// Checks the values, naming the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.cells == 0 {
            return Err(ConfigError::value("cells", "must be >= 1, found 0"));
        }
        self.mixture.validate().map_err(|e| e.within("mixture"))?;
        self.protocol.validate().map_err(|e| e.within("protocol"))?;
        // (the glasses are made at the protocol's density: their neighbour lists must fit)
        let (cutoff, density) = (self.mixture.cutoff, self.protocol.density);
        let per_atom = neighbours_per_atom(cutoff, density);
        let limit = MAX_NEIGHBOURS;
        if per_atom > limit {
            return Err(ConfigError::value(
                "mixture.cutoff",
                format!(
                    "{cutoff} at protocol.density {density} gives about {per_atom:.1e} neighbours per atom; at most {limit} accepted"
                ),
            ));
        }
        Ok(())
    }
}

/// A library of glasses and the settings that made it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Library {
    pub spec: LibrarySpec,
    pub cells: Vec<GlassCell>,
    /// mstz version that built the library.
    pub built_by: String,
    pub build_seconds: f64,
    /// The data files an imported library was read from (empty for a quenched one).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sources: Vec<String>,
    /// [`Library::fingerprint`], once computed.
    #[serde(skip)]
    pub fingerprint: Fingerprint,
}

/// A library's fingerprint, computed on first use. Not part of the library's value: two
/// libraries are equal whether or not theirs is computed yet, and a clone computes its own
/// (its fields may be changed after cloning).
#[derive(Debug, Default)]
pub struct Fingerprint(std::sync::OnceLock<u32>);

impl Clone for Fingerprint {
    fn clone(&self) -> Self {
        Self::default()
    }
}

impl PartialEq for Fingerprint {
    fn eq(&self, _other: &Self) -> bool {
        true
    }
}

/// What files record of a library ([`Library::fingerprints`]): its fingerprint, and the
/// CRC-32 of its file's bytes, which older cache files and checkpoints recorded instead (they
/// still name the very file they were made with; a rebuild of it they refuse, as before).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Fingerprints {
    current: u32,
    file: u32,
}

impl Fingerprints {
    /// The fingerprint to record: [`Library::fingerprint`].
    pub fn current(&self) -> u32 {
        self.current
    }

    /// Whether a recorded fingerprint names this library.
    pub fn names(&self, recorded: u32) -> bool {
        recorded == self.current || recorded == self.file
    }
}

/// Seed of cell `id` in a library with master seed `seed` (independent of thread count).
pub fn cell_seed(seed: u64, id: usize) -> u64 {
    // SplitMix64 of (seed, id)
    let mut z = seed ^ (id as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Library {
    /// The potential the library was made with.
    pub fn potential(&self) -> LennardJones {
        LennardJones::new(self.spec.mixture.clone(), self.spec.cutoff)
    }

    pub fn cell(&self, id: usize) -> Result<&GlassCell, LibraryError> {
        self.cells.get(id).ok_or(LibraryError::NoSuchCell {
            id,
            len: self.cells.len(),
        })
    }

    /// Builds the library of `spec` (on the current thread pool, with a progress bar) and
    /// saves it at `out`, saying what it builds and what it wrote on stderr.
    pub fn build_and_save(spec: &LibrarySpec, out: &Path) -> Result<Self, LibraryError> {
        eprintln!(
            "building {} glasses ({} {}, quench rate {:.3e}/tau, {} MD steps each) on {} threads",
            spec.cells,
            spec.mixture.name,
            spec.cutoff.name(),
            spec.protocol.quench_rate,
            spec.protocol.md_steps(),
            rayon::current_num_threads()
        );
        let lib = Self::build(spec, true)?;
        lib.save(out)?;
        let unconverged = lib
            .cells
            .iter()
            .filter(|c| !c.zero_stress.converged)
            .count();
        eprintln!(
            "wrote {} ({} cells in {:.1} s){}",
            out.display(),
            lib.cells.len(),
            lib.build_seconds,
            if unconverged > 0 {
                format!("; warning: {unconverged} cells missed the zero-stress tolerance")
            } else {
                String::new()
            }
        );
        Ok(lib)
    }

    /// Quench `spec.cells` glasses in parallel, with a progress bar when `show_progress`.
    pub fn build(spec: &LibrarySpec, show_progress: bool) -> Result<Self, LibraryError> {
        spec.validate().map_err(|e| e.within("library"))?;
        let start = std::time::Instant::now();
        let potential = LennardJones::new(spec.mixture.clone(), spec.cutoff);
        let steps = spec.protocol.md_steps();
        let bar = if show_progress {
            let bar = ProgressBar::new(spec.cells as u64 * 1000);
            bar.set_style(
                ProgressStyle::with_template(
                    "{spinner} quenching {msg} [{bar:40}] {percent}% ({elapsed} elapsed, eta {eta})",
                )
                .expect("valid template")
                .progress_chars("=> "),
            );
            bar.set_message(format!("{} glasses, {} MD steps each", spec.cells, steps));
            bar
        } else {
            ProgressBar::hidden()
        };
        let cells: Result<Vec<GlassCell>, LibraryError> = (0..spec.cells)
            .into_par_iter()
            .map(|id| {
                let seed = cell_seed(spec.seed, id);
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let mut last = 0u64;
                let glass = quench_glass(&potential, &spec.protocol, &mut rng, |frac| {
                    let now = (frac * 1000.0) as u64;
                    bar.inc(now.saturating_sub(last));
                    last = now;
                })
                .map_err(LibraryError::Quench)?;
                let h = glass.system.cell.matrix();
                let moduli = relaxed_tangent(&potential, &glass.system, &Matrix3::identity())
                    .ok()
                    .map(|t| isotropic_moduli(&t.relaxed, glass.system.density()));
                Ok(GlassCell {
                    moduli,
                    id,
                    seed,
                    h: std::array::from_fn(|k| h[(k / 3, k % 3)]),
                    density: glass.system.density(),
                    types: glass.system.types,
                    positions: glass.system.positions,
                    energy_per_atom: glass.energy_per_atom,
                    residual_stress: glass.zero_stress.residual_stress,
                    max_force: glass.zero_stress.max_force,
                    zero_stress: glass.zero_stress,
                })
            })
            .collect();
        bar.finish_and_clear();
        Ok(Self {
            spec: spec.clone(),
            cells: cells?,
            built_by: env!("CARGO_PKG_VERSION").into(),
            build_seconds: start.elapsed().as_secs_f64(),
            sources: Vec::new(),
            fingerprint: Fingerprint::default(),
        })
    }

    /// Encode with header and checksum (io/framed.rs).
    pub fn to_bytes(&self) -> Result<Vec<u8>, LibraryError> {
        let payload =
            rmp_serde::to_vec_named(self).map_err(|e| LibraryError::Encode(e.to_string()))?;
        Ok(framed::frame(LIBRARY_MAGIC, LIBRARY_VERSION, &payload))
    }

    /// What cache files, checkpoints and run folders record of the library to refuse another:
    /// a CRC-32 of its glasses and the settings that made them. Who built it, how long it took
    /// and which files it was read from are left out, so rebuilding the same library (the
    /// same cells, bit for bit: the build does not depend on the thread count) or moving its
    /// file keeps the fingerprint. Computed once per library value, on first use.
    pub fn fingerprint(&self) -> u32 {
        *self.fingerprint.0.get_or_init(|| {
            rmp_serde::to_vec_named(&(&self.spec, &self.cells))
                .map(|b| crc32fast::hash(&b))
                .unwrap_or(0)
        })
    }

    /// The fingerprints a cache file or checkpoint may have recorded of this library, to check
    /// them without keeping the library.
    pub fn fingerprints(&self) -> Fingerprints {
        Fingerprints {
            current: self.fingerprint(),
            file: self.to_bytes().map_or(0, |b| crc32fast::hash(&b)),
        }
    }

    /// Decode and check a library file's bytes; `path` is used in messages.
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Self, LibraryError> {
        let p = || path.display().to_string();
        let payload = framed::unframe(bytes, LIBRARY_MAGIC, LIBRARY_VERSION, "mstz library")
            .map_err(|e| match e {
                FrameError::Magic { .. } => LibraryError::BadMagic { path: p() },
                FrameError::Version {
                    found, expected, ..
                } => LibraryError::Version {
                    path: p(),
                    found,
                    expected,
                },
                e @ (FrameError::Length { .. } | FrameError::Header { .. }) => {
                    LibraryError::Length {
                        path: p(),
                        reason: e.to_string(),
                    }
                }
                FrameError::Checksum { stored, computed } => LibraryError::Checksum {
                    path: p(),
                    stored,
                    computed,
                },
            })?;
        let lib: Library = rmp_serde::from_slice(payload).map_err(|e| LibraryError::Decode {
            path: p(),
            message: e.to_string(),
        })?;
        lib.check_consistency(path)?;
        Ok(lib)
    }

    fn check_consistency(&self, path: &Path) -> Result<(), LibraryError> {
        let bad = |message: String| LibraryError::Inconsistent {
            path: path.display().to_string(),
            message,
        };
        // (a checksum proves the bytes, not the values: a library written with a negative
        // cutoff or zero moduli would run with zero stress or fail far from its cause)
        self.spec
            .validate()
            .map_err(|e| bad(e.within("spec").to_string()))?;
        for (k, c) in self.cells.iter().enumerate() {
            if c.id != k {
                return Err(bad(format!("cell {k} carries id {}", c.id)));
            }
            if c.types.len() != c.positions.len() {
                return Err(bad(format!(
                    "cell {k}: {} types for {} positions",
                    c.types.len(),
                    c.positions.len()
                )));
            }
            if c.positions.is_empty() || c.positions.len() > crate::io::lammps_data::MAX_ATOMS {
                return Err(bad(format!(
                    "cell {k}: {} atoms; 1..={} accepted",
                    c.positions.len(),
                    crate::io::lammps_data::MAX_ATOMS
                )));
            }
            if c.types.iter().any(|&t| t > 1) {
                return Err(bad(format!("cell {k}: atom type outside 0..=1")));
            }
            let h = Matrix3::from_row_slice(&c.h);
            if Cell::new(h).is_err() {
                return Err(bad(format!("cell {k}: invalid cell matrix")));
            }
            if c.positions.iter().flatten().any(|x| !x.is_finite()) {
                return Err(bad(format!("cell {k}: non-finite position")));
            }
            // (the neighbour lists the library's cutoff gives in this cell must fit)
            let density = c.positions.len() as f64 / h.determinant().abs();
            let cutoff = self.spec.mixture.cutoff;
            let per_atom = neighbours_per_atom(cutoff, density);
            if per_atom > MAX_NEIGHBOURS {
                return Err(bad(format!(
                    "cell {k}: the cutoff {cutoff} gives about {per_atom:.1e} neighbours per atom at its density {density:.4}; at most {MAX_NEIGHBOURS} accepted"
                )));
            }
            if let Some(m) = &c.moduli
                && !(m.bulk.is_finite() && m.bulk > 0.0 && m.shear.is_finite() && m.shear > 0.0)
            {
                return Err(bad(format!(
                    "cell {k}: elastic moduli must be finite and > 0, found bulk {} and shear {}",
                    m.bulk, m.shear
                )));
            }
        }
        Ok(())
    }

    /// Write atomically to `path`.
    pub fn save(&self, path: &Path) -> Result<(), LibraryError> {
        let bytes = self.to_bytes()?;
        crate::io::write_atomically(path, &bytes).map_err(|e| LibraryError::Io {
            path: path.display().to_string(),
            source: e,
        })
    }

    /// Read and check `path`.
    pub fn load(path: &Path) -> Result<Self, LibraryError> {
        let input = crate::io::Input {
            limit: 1 << 40,
            magic: LIBRARY_MAGIC,
            text: false,
            kind: "an mstz library",
        };
        let bytes = crate::io::read_input(path, input).map_err(|e| LibraryError::Io {
            path: path.display().to_string(),
            source: e,
        })?;
        Self::from_bytes(&bytes, path)
    }
}
