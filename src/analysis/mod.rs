//! Analysis: what is read back from run folders, above the scenes that wrote them and below
//! the commands that report it (`mstz analyse`, `mstz ablate`, `mstz reproduce` and the Python
//! module).
//!
//! - [`rows`]: a run folder's tables (`stress_strain.csv`, the map CSVs), refused by file and
//!   line where damaged;
//! - [`legs`]: modulus, yield, peak and residual strain per leg of the loading program;
//! - [`bands`]: the shear bands of a map;
//! - [`compare`]: the one definition of the difference of two runs;
//! - [`ablation`]: one scene in several variants, and the noise floor of the exact ones;
//! - [`run_folder`]: a whole run folder (summary, PVD series, snapshots) for the Python module;
//! - [`markdown`]: the tables of the reports.

pub mod ablation;
pub mod bands;
pub mod compare;
pub mod legs;
pub mod markdown;
pub mod rows;
pub mod run_folder;

pub use bands::{Bands, band_geometry, map_strain, run_bands};
pub use legs::{LegSummary, leg_summaries};
pub use rows::{MapData, ReadError, Row, curve_series, numeric_rows, read_map, read_rows};
