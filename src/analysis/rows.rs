//! The tables of a run folder as the analyses read them: `stress_strain.csv`'s rows, the
//! map CSVs next to each map PNG, and any numeric CSV, each refused by file and line where
//! it is damaged.

use std::path::Path;

use thiserror::Error;

/// Why a run folder's table could not be read; each names the file and line.
#[derive(Debug, Error)]
pub enum ReadError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}:{line}: bad column {column}")]
    Column {
        path: String,
        line: usize,
        column: usize,
    },
    #[error("{path}:{line}: column {column} is {value}, not a finite number")]
    NotFinite {
        path: String,
        line: usize,
        column: usize,
        value: f64,
    },
    #[error("{path}:{line}: time {time:e} s is before the previous row's {previous:e} s")]
    Backwards {
        path: String,
        line: usize,
        time: f64,
        previous: f64,
    },
    #[error("{path}: {rows} data rows; a curve needs at least two")]
    TooShort { path: String, rows: usize },
    #[error("{path}: no map CSV files (set output.maps_at in the scene)")]
    NoMaps { path: String },
    #[error("{path}:{line}: expected {expected}")]
    Shape {
        path: String,
        line: usize,
        expected: &'static str,
    },
}

fn read_text(path: &Path) -> Result<String, ReadError> {
    std::fs::read_to_string(path).map_err(|source| ReadError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// One row of `stress_strain.csv` that the analyses use.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    pub time_s: f64,
    pub strain: f64,
    pub stress_mpa: f64,
    pub leg: usize,
}

/// The number in column `column` (0-based) of `line` (1-based) of `path`: it must parse and be
/// finite (a NaN, an infinity or a value beyond f64's range is a damaged table, not data).
fn finite_column(path: &Path, line: usize, c: &[&str], column: usize) -> Result<f64, ReadError> {
    let v: f64 = c
        .get(column)
        .and_then(|v| v.trim().parse().ok())
        .ok_or_else(|| ReadError::Column {
            path: path.display().to_string(),
            line,
            column: column + 1,
        })?;
    if !v.is_finite() {
        return Err(ReadError::NotFinite {
            path: path.display().to_string(),
            line,
            column: column + 1,
            value: v,
        });
    }
    Ok(v)
}

/// Reads the (time, strain, stress, leg) columns of a run's `stress_strain.csv`, refusing a
/// damaged table by file and line: a value that is not a finite number, time going
/// backwards, fewer than two rows.
pub fn read_rows(run: &Path) -> Result<Vec<Row>, ReadError> {
    let path = run.join("stress_strain.csv");
    let text = read_text(&path)?;
    let mut rows: Vec<Row> = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let c: Vec<&str> = line.split(',').collect();
        let f = |k: usize| finite_column(&path, i + 1, &c, k);
        let row = Row {
            time_s: f(1)?,
            strain: f(2)?,
            stress_mpa: f(3)?,
            leg: f(8)? as usize,
        };
        if let Some(last) = rows.last()
            && row.time_s < last.time_s
        {
            return Err(ReadError::Backwards {
                path: path.display().to_string(),
                line: i + 1,
                time: row.time_s,
                previous: last.time_s,
            });
        }
        rows.push(row);
    }
    if rows.len() < 2 {
        return Err(ReadError::TooShort {
            path: path.display().to_string(),
            rows: rows.len(),
        });
    }
    Ok(rows)
}

/// A run's nominal stress–strain curve, labelled, for a plot.
pub fn curve_series(label: String, run: &Path) -> Result<crate::output::plots::Series, ReadError> {
    Ok(crate::output::plots::Series {
        label,
        points: read_rows(run)?
            .iter()
            .map(|r| (r.strain, r.stress_mpa))
            .collect(),
    })
}

/// A map's `(x, z, value)` points and its mean element size (m).
pub type MapData = (Vec<(f64, f64, f64)>, f64);

/// The rows of a CSV file after its header, as (1-based line number, the numbers of every
/// column after the first — an id column); a field that is not a finite number is refused,
/// naming its line and column.
pub fn numeric_rows(path: &Path) -> Result<Vec<(usize, Vec<f64>)>, ReadError> {
    let text = read_text(path)?;
    text.lines()
        .enumerate()
        .skip(1)
        .map(|(i, line)| {
            let c: Vec<&str> = line.split(',').collect();
            let v = (1..c.len())
                .map(|k| finite_column(path, i + 1, &c, k))
                .collect::<Result<Vec<f64>, ReadError>>()?;
            Ok((i + 1, v))
        })
        .collect()
}

/// Reads a map CSV (`element,x_m,z_m,value,volume_m3`) written next to each map PNG:
/// the points and the mean element size (cube root of the mean volume).
pub fn read_map(path: &Path) -> Result<MapData, ReadError> {
    numeric_rows(path)?
        .into_iter()
        .map(|(line, v)| match v[..] {
            [x, z, value, volume] => Ok(((x, z, value), volume)),
            _ => Err(ReadError::Shape {
                path: path.display().to_string(),
                line,
                expected: "element,x,z,value,volume",
            }),
        })
        .collect::<Result<Vec<_>, ReadError>>()
        .map(|rows| {
            let n = rows.len().max(1) as f64;
            let size = (rows.iter().map(|r| r.1).sum::<f64>() / n).cbrt();
            (rows.into_iter().map(|r| r.0).collect(), size)
        })
}
