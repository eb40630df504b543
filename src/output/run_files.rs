//! The files of a run folder that grow with the run: `stress_strain.csv` (a row per output
//! step, flushed at once, so a failed run keeps every step before), the ParaView series
//! (`fields/step_*.vtu` listed in `fields.pvd`), strain maps (`maps/*.png` with their data
//! beside them), the final element stresses and the stress–strain plot; and the list of what
//! was written, for the summary.

use std::io::Write;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use super::error::OutputError;
use super::folder::{FolderLock, IDENTITY_FILE, RunIdentity};
use super::plots::{Series, field_map_xz, stress_strain_plot};
use crate::atomistic::voigt::voigt;
use crate::fe::dynamics::{Kinematics, Model, equivalent_shear_strain, von_mises};
use crate::io::vtu::{PvdWriter, VtuEncoding, VtuField, write_vtu};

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

/// What a checkpoint keeps of the files: who made them, the CSV's length and checksum, the
/// series so far, the list.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FilesState {
    pub identity: RunIdentity,
    /// Bytes of `stress_strain.csv` written.
    pub csv_bytes: u64,
    /// CRC-32 of those bytes.
    pub csv_crc: u32,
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

/// Checks that `file` holds at least `bytes` bytes whose CRC-32 is `crc`; returns the hasher
/// of those bytes.
fn checked_prefix(
    file: &mut std::fs::File,
    path: &Path,
    bytes: u64,
    crc: u32,
) -> Result<crc32fast::Hasher, OutputError> {
    use std::io::Read;
    let found = file.metadata().map_err(OutputError::io(path))?.len();
    if found < bytes {
        return Err(OutputError::Shortened {
            path: path.display().to_string(),
            found,
            expected: bytes,
        });
    }
    let mut hash = crc32fast::Hasher::new();
    let mut buf = vec![0u8; 1 << 16];
    let mut left = bytes;
    while left > 0 {
        let n = buf.len().min(left as usize);
        file.read_exact(&mut buf[..n])
            .map_err(OutputError::io(path))?;
        hash.update(&buf[..n]);
        left -= n as u64;
    }
    let found = hash.clone().finalize();
    if found != crc {
        return Err(OutputError::Changed {
            path: path.display().to_string(),
            bytes,
            found,
            expected: crc,
        });
    }
    Ok(hash)
}

/// A run folder's growing files.
pub struct RunFiles {
    _lock: FolderLock,
    dir: PathBuf,
    csv: std::io::BufWriter<std::fs::File>,
    /// The CRC-32 of the CSV so far.
    csv_hash: crc32fast::Hasher,
    pvd: Option<PvdWriter>,
    state: FilesState,
}

impl RunFiles {
    /// Starts the files of a new run in `dir`, held by `lock` and cleared by
    /// [`prepare_new`]: the identity file and the CSV with its header.
    pub fn create(
        dir: &Path,
        lock: FolderLock,
        identity: RunIdentity,
    ) -> Result<Self, OutputError> {
        identity.write(dir)?;
        let path = dir.join("stress_strain.csv");
        let mut file = std::fs::File::create(&path).map_err(OutputError::io(&path))?;
        file.write_all(CSV_HEADER.as_bytes())
            .map_err(OutputError::io(&path))?;
        let mut csv_hash = crc32fast::Hasher::new();
        csv_hash.update(CSV_HEADER.as_bytes());
        Ok(Self {
            _lock: lock,
            dir: dir.to_path_buf(),
            csv: std::io::BufWriter::new(file),
            csv_hash,
            pvd: None,
            state: FilesState {
                identity,
                csv_bytes: CSV_HEADER.len() as u64,
                csv_crc: 0,
                pvd: None,
                outputs: vec!["stress_strain.csv".into()],
            },
        })
    }

    /// Continues the files of a run in `dir` (held by `lock`) as a checkpoint left them,
    /// after checking they are that run's: the folder's identity is the checkpoint's, the
    /// CSV holds at least the checkpointed bytes and they are the same (rows after them are
    /// dropped: the resumed run writes them again), and every listed field file is there.
    pub fn resume(dir: &Path, lock: FolderLock, state: &FilesState) -> Result<Self, OutputError> {
        let folder = RunIdentity::read(dir).unwrap_or_default();
        if folder != state.identity {
            return Err(OutputError::ForeignCheckpoint {
                path: dir.display().to_string(),
                checkpoint: state.identity.run_id.clone(),
                started: state.identity.started_utc.clone(),
                folder: if folder.run_id.is_empty() {
                    format!("unknown (no readable {IDENTITY_FILE})")
                } else {
                    folder.run_id
                },
            });
        }
        let path = dir.join("stress_strain.csv");
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(&path)
            .map_err(OutputError::io(&path))?;
        let csv_hash = checked_prefix(&mut file, &path, state.csv_bytes, state.csv_crc)?;
        file.set_len(state.csv_bytes)
            .map_err(OutputError::io(&path))?;
        std::io::Seek::seek(&mut file, std::io::SeekFrom::End(0))
            .map_err(OutputError::io(&path))?;
        for (_, name) in state.pvd.iter().flatten() {
            let vtu = dir.join(name);
            if !vtu.is_file() {
                return Err(OutputError::Missing {
                    path: vtu.display().to_string(),
                });
            }
        }
        Ok(Self {
            _lock: lock,
            dir: dir.to_path_buf(),
            csv: std::io::BufWriter::new(file),
            csv_hash,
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
            csv_crc: self.csv_hash.clone().finalize(),
            pvd: self.pvd.as_ref().map(|p| p.entries().to_vec()),
            ..self.state.clone()
        }
    }

    /// The run's identity: its id and when it started.
    pub fn identity(&self) -> &RunIdentity {
        &self.state.identity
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
        self.csv_hash.update(line.as_bytes());
        self.csv_hash.update(b"\n");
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
        let series = [Series {
            label: "mstz".into(),
            points: curve.to_vec(),
        }];
        stress_strain_plot(&png, title, shear, &series).map_err(|e| OutputError::Plot {
            path: png.display().to_string(),
            message: e.to_string(),
        })?;
        self.state.outputs.push("stress_strain.png".into());
        Ok(())
    }
}
