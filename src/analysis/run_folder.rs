//! Reading a finished (or stopped) run folder back: the stress–strain table, the summary,
//! the final element stresses, the ParaView field series and the followed cells' snapshots.
//! The Python module's `read_run` is built on [`RunFolder::read`]; every error names the file
//! and, for a table, the line.

use std::path::{Path, PathBuf};

use thiserror::Error;

use crate::diagnostics::snapshots::{SnapshotError, Snapshots};
use crate::io::vtu_read::{VtuGrid, VtuReadError, read_pvd, read_vtu};
use crate::output::summary::Summary;

/// Where the followed cells' snapshots of a run with `[diagnostics]` are saved.
pub const SNAPSHOTS_FILE: &str = "clusters/snapshots.mstzsnap";

/// Why a run folder could not be read.
#[derive(Debug, Error)]
pub enum RunFolderError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}, line {line}: {message}")]
    Table {
        path: String,
        line: u64,
        message: String,
    },
    #[error("{path}: {message}")]
    Summary { path: String, message: String },
    #[error(transparent)]
    Fields(#[from] VtuReadError),
    #[error(transparent)]
    Snapshots(#[from] SnapshotError),
}

/// A numeric CSV table with a header: `values[c]` is column `columns[c]`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Table {
    pub columns: Vec<String>,
    pub values: Vec<Vec<f64>>,
}

impl Table {
    /// The column called `name`.
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        let k = self.columns.iter().position(|c| c == name)?;
        Some(&self.values[k])
    }

    pub fn rows(&self) -> usize {
        self.values.first().map_or(0, Vec::len)
    }

    /// Reads a CSV file whose every field after the header is a number.
    pub fn read(path: &Path) -> Result<Self, RunFolderError> {
        let shown = || path.display().to_string();
        let mut reader = csv::Reader::from_path(path).map_err(|e| csv_error(path, e))?;
        let columns: Vec<String> = reader
            .headers()
            .map_err(|e| csv_error(path, e))?
            .iter()
            .map(str::to_string)
            .collect();
        let mut values = vec![Vec::new(); columns.len()];
        for record in reader.records() {
            let record = record.map_err(|e| csv_error(path, e))?;
            let line = record.position().map_or(0, |p| p.line());
            for (k, field) in record.iter().enumerate() {
                let x = field.parse::<f64>().map_err(|_| RunFolderError::Table {
                    path: shown(),
                    line,
                    message: format!("column '{}': '{field}' is not a number", columns[k]),
                })?;
                values[k].push(x);
            }
        }
        Ok(Self { columns, values })
    }
}

fn csv_error(path: &Path, e: csv::Error) -> RunFolderError {
    let line = e.position().map_or(0, |p| p.line());
    let message = e.to_string();
    match e.into_kind() {
        csv::ErrorKind::Io(source) => RunFolderError::Io {
            path: path.display().to_string(),
            source,
        },
        _ => RunFolderError::Table {
            path: path.display().to_string(),
            line,
            message,
        },
    }
}

/// One recorded field state: the step, its time, the nominal strain at it and the file.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldFrame {
    pub step: usize,
    pub time_s: f64,
    /// From `stress_strain.csv` at the same step (interpolated in time between output rows
    /// if that step has no row); `None` without a table.
    pub nominal_strain: Option<f64>,
    pub file: PathBuf,
}

impl FieldFrame {
    pub fn read(&self) -> Result<VtuGrid, VtuReadError> {
        read_vtu(&self.file)
    }
}

/// A run folder's data.
#[derive(Debug, Clone)]
pub struct RunFolder {
    pub dir: PathBuf,
    pub stress_strain: Table,
    /// The text of `summary.json`, checked against [`Summary`].
    pub summary: String,
    /// `final_stress.csv`, when the run wrote it.
    pub final_stress: Option<Table>,
    /// The field series listed in `fields.pvd`, in time order (empty without one).
    pub fields: Vec<FieldFrame>,
    /// The snapshots file of a run with `[diagnostics]`, when present.
    pub snapshots: Option<PathBuf>,
}

impl RunFolder {
    /// Reads the tables, the summary and the list of field files of the run in `dir` (the
    /// field files themselves are read by [`FieldFrame::read`]).
    pub fn read(dir: &Path) -> Result<Self, RunFolderError> {
        let stress_strain = Table::read(&dir.join("stress_strain.csv"))?;
        let summary = read_summary(&dir.join("summary.json"))?;
        let final_path = dir.join("final_stress.csv");
        let final_stress = match final_path.exists() {
            true => Some(Table::read(&final_path)?),
            false => None,
        };
        let pvd = dir.join("fields.pvd");
        let fields = match pvd.exists() {
            true => field_frames(&pvd, &stress_strain)?,
            false => Vec::new(),
        };
        let snapshots = Some(dir.join(SNAPSHOTS_FILE)).filter(|p| p.exists());
        Ok(Self {
            dir: dir.to_path_buf(),
            stress_strain,
            summary,
            final_stress,
            fields,
            snapshots,
        })
    }

    /// The followed cells' snapshots, when the run recorded them.
    pub fn read_snapshots(&self) -> Result<Option<Snapshots>, RunFolderError> {
        self.snapshots
            .as_deref()
            .map(Snapshots::load)
            .transpose()
            .map_err(Into::into)
    }
}

fn read_summary(path: &Path) -> Result<String, RunFolderError> {
    let text = std::fs::read_to_string(path).map_err(|source| RunFolderError::Io {
        path: path.display().to_string(),
        source,
    })?;
    serde_json::from_str::<Summary>(&text).map_err(|e| RunFolderError::Summary {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    Ok(text)
}

/// The frames of `pvd`, each given its step (from the file name `step_NNNNNNN.vtu`) and
/// nominal strain.
fn field_frames(pvd: &Path, table: &Table) -> Result<Vec<FieldFrame>, RunFolderError> {
    let steps = table.column("step").unwrap_or(&[]);
    let times = table.column("time_s").unwrap_or(&[]);
    let strains = table.column("nominal_strain");
    read_pvd(pvd)?
        .into_iter()
        .map(|entry| {
            let step = entry
                .file
                .file_stem()
                .and_then(|s| s.to_str())
                .and_then(|s| s.strip_prefix("step_"))
                .and_then(|s| s.parse::<usize>().ok())
                .ok_or_else(|| RunFolderError::Summary {
                    path: pvd.display().to_string(),
                    message: format!("{}: not named step_NNNNNNN.vtu", entry.file.display()),
                })?;
            let nominal_strain =
                strains.map(|s| match steps.iter().position(|&k| k == step as f64) {
                    Some(row) => s[row],
                    None => interpolate(times, s, entry.time),
                });
            Ok(FieldFrame {
                step,
                time_s: entry.time,
                nominal_strain,
                file: entry.file,
            })
        })
        .collect()
}

/// `y` at `x` by linear interpolation in the increasing `xs` (held at the ends).
fn interpolate(xs: &[f64], ys: &[f64], x: f64) -> f64 {
    match xs.iter().position(|&t| t >= x) {
        None => ys.last().copied().unwrap_or(f64::NAN),
        Some(0) => ys[0],
        Some(k) => {
            let w = (x - xs[k - 1]) / (xs[k] - xs[k - 1]);
            ys[k - 1] + w * (ys[k] - ys[k - 1])
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_table_names_the_line_of_a_bad_number() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.csv");
        std::fs::write(&path, "step,strain\n0,0e0\n1,2.5e-3\n2,x\n").unwrap();
        let err = Table::read(&path).unwrap_err().to_string();
        assert!(
            err.contains("t.csv, line 4") && err.contains("'x'"),
            "{err}"
        );
        std::fs::write(&path, "step,strain\n0,0e0\n1,2.5e-3\n").unwrap();
        let t = Table::read(&path).unwrap();
        assert_eq!(t.column("strain").unwrap(), &[0.0, 2.5e-3]);
        assert_eq!(t.rows(), 2);
    }

    #[test]
    fn interpolation_is_linear_and_held_at_the_ends() {
        let xs = [0.0, 1.0, 3.0];
        let ys = [0.0, 2.0, 4.0];
        assert_eq!(interpolate(&xs, &ys, 2.0), 3.0);
        assert_eq!(interpolate(&xs, &ys, 5.0), 4.0);
        assert_eq!(interpolate(&xs, &ys, -1.0), 0.0);
    }
}
