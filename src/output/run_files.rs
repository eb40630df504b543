//! The files of a run folder that grow with the run: `stress_strain.csv` (a row per output
//! step, flushed at once, so a failed run keeps every step before), the ParaView series
//! (`fields/step_*.vtu` listed in `fields.pvd`), strain maps (`maps/*.png` with their data
//! beside them), the final element stresses and the stress–strain plot; and the list of what
//! was written, for the summary.

use std::io::Write;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::plots::{Series, field_map_xz, line_plot};
use crate::atomistic::voigt::voigt;
use crate::fe::dynamics::{Kinematics, Model, equivalent_shear_strain, von_mises};
use crate::io::vtu::{PvdWriter, VtuEncoding, VtuField, write_vtu};

/// Why an output could not be written; each names the file.
#[derive(Debug, Error)]
pub enum OutputError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Plot { path: String, message: String },
    #[error(
        "{path}: another mstz run (pid {holder}) is writing into this folder; wait for it, or choose another --out"
    )]
    Locked { path: String, holder: String },
}

impl OutputError {
    fn io(path: &Path) -> impl FnOnce(std::io::Error) -> Self + '_ {
        move |source| Self::Io {
            path: path.display().to_string(),
            source,
        }
    }
}

/// The CSV's columns.
const CSV_HEADER: &str = "step,time_s,nominal_strain,nominal_stress_mpa,minus_grip_stress_mpa,kinetic_energy_j,plastic_events,force_evaluations,leg\n";

/// One row of `stress_strain.csv`.
pub struct Row {
    pub step: usize,
    pub time: f64,
    pub strain: f64,
    pub stress_mpa: f64,
    pub minus_stress_mpa: f64,
    pub kinetic_energy: f64,
    pub plastic_events: u64,
    pub force_evaluations: u64,
    pub leg: usize,
}

/// What a checkpoint keeps of the files: the CSV's length, the series so far, the list.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FilesState {
    /// Bytes of `stress_strain.csv` written.
    pub csv_bytes: u64,
    /// ParaView collection entries (None: no collection yet).
    pub pvd: Option<Vec<(f64, String)>>,
    /// The outputs written, relative to the run folder.
    pub outputs: Vec<String>,
}

/// The element and node fields of one snapshot.
pub struct Snapshot<'a> {
    pub step: usize,
    pub time: f64,
    pub model: &'a Model,
    pub kin: &'a Kinematics,
    pub f: &'a [Matrix3<f64>],
    /// Cauchy stresses (Pa).
    pub sigma: &'a [Matrix3<f64>],
    pub plastic_events: &'a [i32],
    pub rs_cell: &'a [i32],
}

/// The lock file a run holds in its folder while it writes.
pub const LOCK_FILE: &str = ".mstz.lock";

/// An exclusive advisory lock on a run folder, held while a run writes into it (the
/// operating system releases it when the process ends, however it ends). The lock file holds
/// the owner's process id, for the message of a run that finds the folder taken.
#[derive(Debug)]
pub struct FolderLock {
    _file: std::fs::File,
}

impl FolderLock {
    pub fn acquire(dir: &Path) -> Result<Self, OutputError> {
        let path = dir.join(LOCK_FILE);
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(OutputError::io(&path))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let holder = std::fs::read_to_string(&path)
                    .ok()
                    .map(|s| s.trim().to_string())
                    .filter(|s| !s.is_empty())
                    .unwrap_or_else(|| "unknown".into());
                return Err(OutputError::Locked {
                    path: dir.display().to_string(),
                    holder,
                });
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(OutputError::io(&path)(e)),
        }
        file.set_len(0)
            .and_then(|()| write!(file, "{}", std::process::id()))
            .map_err(OutputError::io(&path))?;
        Ok(Self { _file: file })
    }
}

/// A run folder's growing files.
pub struct RunFiles {
    _lock: FolderLock,
    dir: PathBuf,
    csv: std::io::BufWriter<std::fs::File>,
    pvd: Option<PvdWriter>,
    state: FilesState,
}

impl RunFiles {
    /// Starts the files of a new run in `dir` (the CSV with its header).
    pub fn create(dir: &Path) -> Result<Self, OutputError> {
        let lock = FolderLock::acquire(dir)?;
        let path = dir.join("stress_strain.csv");
        let mut file = std::fs::File::create(&path).map_err(OutputError::io(&path))?;
        file.write_all(CSV_HEADER.as_bytes())
            .map_err(OutputError::io(&path))?;
        Ok(Self {
            _lock: lock,
            dir: dir.to_path_buf(),
            csv: std::io::BufWriter::new(file),
            pvd: None,
            state: FilesState {
                csv_bytes: CSV_HEADER.len() as u64,
                pvd: None,
                outputs: vec!["stress_strain.csv".into()],
            },
        })
    }

    /// Continues the files of a run in `dir` as a checkpoint left them: rows after it are
    /// dropped (the resumed run writes them again).
    pub fn resume(dir: &Path, state: &FilesState) -> Result<Self, OutputError> {
        let lock = FolderLock::acquire(dir)?;
        let path = dir.join("stress_strain.csv");
        let mut file = std::fs::OpenOptions::new()
            .write(true)
            .open(&path)
            .map_err(OutputError::io(&path))?;
        file.set_len(state.csv_bytes)
            .map_err(OutputError::io(&path))?;
        std::io::Seek::seek(&mut file, std::io::SeekFrom::End(0))
            .map_err(OutputError::io(&path))?;
        Ok(Self {
            _lock: lock,
            dir: dir.to_path_buf(),
            csv: std::io::BufWriter::new(file),
            pvd: state
                .pvd
                .clone()
                .map(|entries| PvdWriter::resume(&dir.join("fields.pvd"), entries)),
            state: state.clone(),
        })
    }

    /// The state a checkpoint keeps.
    pub fn state(&self) -> FilesState {
        FilesState {
            pvd: self.pvd.as_ref().map(|p| p.entries().to_vec()),
            ..self.state.clone()
        }
    }

    /// The outputs written so far.
    pub fn outputs(&self) -> &[String] {
        &self.state.outputs
    }

    /// Adds an output written by someone else (the diagnostics).
    pub fn listed(&mut self, name: String) {
        self.state.outputs.push(name);
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Appends a row to `stress_strain.csv` and flushes it.
    pub fn write_row(&mut self, r: &Row) -> Result<(), OutputError> {
        let line = format!(
            "{},{:e},{:e},{:e},{:e},{:e},{},{},{}",
            r.step,
            r.time,
            r.strain,
            r.stress_mpa,
            r.minus_stress_mpa,
            r.kinetic_energy,
            r.plastic_events,
            r.force_evaluations,
            r.leg
        );
        self.state.csv_bytes += line.len() as u64 + 1;
        writeln!(self.csv, "{line}")
            .and_then(|_| self.csv.flush())
            .map_err(OutputError::io(&self.dir.join("stress_strain.csv")))
    }

    /// Writes the element Cauchy stresses (Pa) of the final state, in MPa (for comparisons
    /// between runs).
    pub fn write_final_stress(&mut self, sigma: &[Matrix3<f64>]) -> Result<(), OutputError> {
        let path = self.dir.join("final_stress.csv");
        let mut text = String::from("element,sxx_mpa,syy_mpa,szz_mpa,syz_mpa,sxz_mpa,sxy_mpa\n");
        for (e, s) in sigma.iter().enumerate() {
            let v = voigt(&(s * 1e-6));
            text.push_str(&format!(
                "{e},{:e},{:e},{:e},{:e},{:e},{:e}\n",
                v[0], v[1], v[2], v[3], v[4], v[5]
            ));
        }
        crate::io::write_atomically(&path, text.as_bytes()).map_err(OutputError::io(&path))?;
        self.state.outputs.push("final_stress.csv".into());
        Ok(())
    }

    /// Writes `fields/step_NNNNNNN.vtu` and lists it in `fields.pvd` (once per step: the
    /// final snapshot after a regular one on the same step is not written twice).
    pub fn write_fields(&mut self, s: &Snapshot, encoding: VtuEncoding) -> Result<(), OutputError> {
        let dir = self.dir.join("fields");
        let name = format!("step_{:07}.vtu", s.step);
        let listed = format!("fields/{name}");
        if let Some(pvd) = &self.pvd
            && pvd
                .entries()
                .last()
                .is_some_and(|(_, file)| *file == listed)
        {
            return Ok(());
        }
        let path = dir.join(&name);
        std::fs::create_dir_all(&dir).map_err(OutputError::io(&dir))?;
        let flat = |m: &[Matrix3<f64>], scale: f64| -> Vec<f64> {
            m.iter()
                .flat_map(|a| {
                    let t = a.transpose(); // column-major storage of Aᵀ = row-major A
                    t.iter().map(|v| v * scale).collect::<Vec<_>>()
                })
                .collect()
        };
        let f = flat(s.f, 1.0);
        let stress = flat(s.sigma, 1e-6);
        let vm: Vec<f64> = s.sigma.iter().map(|x| von_mises(x) * 1e-6).collect();
        let eq: Vec<f64> = s.f.iter().map(equivalent_shear_strain).collect();
        let u: Vec<f64> = s.kin.u.iter().flat_map(|v| [v.x, v.y, v.z]).collect();
        let v: Vec<f64> = s.kin.v.iter().flat_map(|v| [v.x, v.y, v.z]).collect();
        let cells = [
            VtuField::float("F", 9, &f),
            VtuField::float("cauchy_stress_mpa", 9, &stress),
            VtuField::float("von_mises_stress_mpa", 1, &vm),
            VtuField::float("equivalent_shear_strain", 1, &eq),
            VtuField::int("plastic_events", 1, s.plastic_events),
            VtuField::int("rs_cell", 1, s.rs_cell),
        ];
        let points = [
            VtuField::float("displacement_m", 3, &u),
            VtuField::float("velocity_m_per_s", 3, &v),
        ];
        // Reference coordinates with a displacement field: ParaView's "Warp By Vector" shows
        // the deformed shape, and element fields stay on the mesh the user knows.
        let mesh = &s.model.mesh;
        write_vtu(&path, &mesh.nodes, &mesh.tets, &points, &cells, encoding)
            .map_err(OutputError::io(&path))?;
        let pvd_path = self.dir.join("fields.pvd");
        if self.pvd.is_none() {
            self.pvd = Some(PvdWriter::new(&pvd_path));
            self.state.outputs.push("fields.pvd".into());
        }
        let pvd = self.pvd.as_mut().expect("just set");
        pvd.add(s.time, &listed).map_err(OutputError::io(&pvd_path))
    }

    /// Writes the map of the equivalent shear strain on the deformed X–Z plane at nominal
    /// strain `at` (`maps/*.png`), and its data beside it (element centroids in the
    /// reference X–Z plane, for `mstz analyse bands`).
    pub fn write_map(
        &mut self,
        title: &str,
        at: f64,
        strain: f64,
        s: &Snapshot,
    ) -> Result<(), OutputError> {
        let dir = self.dir.join("maps");
        std::fs::create_dir_all(&dir).map_err(OutputError::io(&dir))?;
        let name = format!("equivalent_shear_strain_{at:.3}_step{:07}.png", s.step);
        let path = dir.join(&name);
        let mesh = &s.model.mesh;
        let nodes: Vec<Vector3<f64>> = mesh
            .nodes
            .iter()
            .zip(&s.kin.u)
            .map(|(x, u)| x + u)
            .collect();
        let eq: Vec<f64> = s.f.iter().map(equivalent_shear_strain).collect();
        field_map_xz(
            &path,
            &format!(
                "{title} — equivalent shear strain at nominal strain {strain:.4} (step {})",
                s.step
            ),
            "equivalent shear strain",
            &nodes,
            &mesh.tets,
            &eq,
            None,
        )
        .map_err(|e| OutputError::Plot {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        self.state.outputs.push(format!("maps/{name}"));
        let csv_name = name.replace(".png", ".csv");
        let csv_path = dir.join(&csv_name);
        let mut text = String::from("element,x_m,z_m,equivalent_shear_strain,volume_m3\n");
        for (e, tet) in mesh.tets.iter().enumerate() {
            let c = tet
                .iter()
                .fold(Vector3::zeros(), |a, &n| a + mesh.nodes[n as usize])
                / 4.0;
            text.push_str(&format!(
                "{e},{:e},{:e},{:e},{:e}\n",
                c.x, c.z, eq[e], s.model.geometry[e].volume
            ));
        }
        crate::io::write_atomically(&csv_path, text.as_bytes())
            .map_err(OutputError::io(&csv_path))?;
        self.state.outputs.push(format!("maps/{csv_name}"));
        Ok(())
    }

    /// Writes `stress_strain.png`: the nominal stress–strain curve (shear labels where the
    /// driven component is not the grips' axis).
    pub fn write_plot(
        &mut self,
        title: &str,
        shear: bool,
        curve: &[(f64, f64)],
    ) -> Result<(), OutputError> {
        let png = self.dir.join("stress_strain.png");
        let (x_label, y_label) = if shear {
            ("nominal shear strain", "nominal shear stress (MPa)")
        } else {
            ("nominal strain", "nominal stress (MPa)")
        };
        let series = [Series {
            label: "mstz".into(),
            points: curve.to_vec(),
        }];
        line_plot(&png, title, x_label, y_label, &series).map_err(|e| OutputError::Plot {
            path: png.display().to_string(),
            message: e.to_string(),
        })?;
        self.state.outputs.push("stress_strain.png".into());
        Ok(())
    }
}
