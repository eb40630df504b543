//! Reproductions: a manifest (TOML) names a matrix of runs, in modes (quick, full), and the
//! page that reports them; `mstz reproduce` runs what is missing and writes the page from
//! the run folders. configs/reproduce-paper.toml reproduces the paper's four examples into
//! docs/validation.md.
//!
//! Every number on the page is measured here, by the same code as `mstz analyse`: leg tables
//! (analysis/legs.rs), band geometry, and run against run by analysis/compare.rs, the one
//! curve-error definition. The manifest holds only data and prose.
//!
//! - manifest.rs: the manifest's types and their checks;
//! - template.rs: the placeholders of its text;
//! - page.rs: the page being written, what its templates name and the helpers of its blocks;
//! - blocks.rs: the page section by section, block by block, and the rewrite of one
//!   example's sections;
//! - headline.rs: the headline block (runs, the ablation's accuracy, exact comparisons).
//!
//! A new kind of block is a variant of [`manifest::Block`], its check in
//! `Manifest::check_block` and its rendering in `Page::block` (blocks.rs).

mod blocks;
mod headline;
pub mod manifest;
pub mod page;
pub mod template;

use std::path::{Path, PathBuf};

use thiserror::Error;

use crate::error::base::ConfigError;
use crate::output::summary::{Summary, SummaryError};
pub use blocks::write_page;
pub use manifest::{Block, Manifest, Mode, RunSpec};

/// Why a reproduction's page could not be written.
#[derive(Debug, Error)]
pub enum ReproduceError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("{manifest}: {at}: {source}")]
    Template {
        manifest: String,
        at: String,
        #[source]
        source: template::TemplateError,
    },
    #[error(transparent)]
    Read(#[from] crate::analysis::ReadError),
    #[error(transparent)]
    Summary(#[from] SummaryError),
    #[error(transparent)]
    Compare(#[from] crate::analysis::compare::CompareError),
    #[error(transparent)]
    Plot(#[from] crate::output::plots::PlotError),
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

impl ReproduceError {
    pub(crate) fn io(path: &Path) -> impl FnOnce(std::io::Error) -> Self + '_ {
        move |source| Self::Io {
            path: path.display().to_string(),
            source,
        }
    }
}

/// A manifest in one of its modes: where its runs and its page are.
#[derive(Debug, Clone)]
pub struct Reproduction<'a> {
    pub manifest: &'a Manifest,
    /// The manifest's file (scenes and the ablation are relative to it).
    pub path: &'a Path,
    pub mode_name: String,
    /// The page written and its figures' folder.
    pub page: PathBuf,
    pub figures: PathBuf,
    /// The date and cores the page states.
    pub date: String,
    pub cores: usize,
}

/// A run folder the page can show.
#[derive(Debug, Clone)]
pub struct Found {
    pub dir: PathBuf,
    /// The run's name, marked with the mode when a fallback mode's run stands in.
    pub label: String,
    pub summary: Summary,
}

impl<'a> Reproduction<'a> {
    /// `manifest` (read from `path`) in mode `mode` (default: its default mode), its page at
    /// `page` (default: the manifest's).
    pub fn new(
        manifest: &'a Manifest,
        path: &'a Path,
        mode: Option<&str>,
        page: Option<PathBuf>,
    ) -> Result<Self, ConfigError> {
        let mode_name = mode.unwrap_or(&manifest.default_mode).to_string();
        if !manifest.mode.contains_key(&mode_name) {
            return Err(ConfigError::Invalid {
                path: path.display().to_string(),
                message: format!("no mode '{mode_name}' (modes: {})", manifest.mode_names()),
            });
        }
        let page = page.unwrap_or_else(|| crate::scene::Scene::resolve(path, &manifest.page));
        let figures = page
            .parent()
            .unwrap_or(Path::new("."))
            .join(&manifest.figures);
        Ok(Self {
            manifest,
            path,
            mode_name,
            page,
            figures,
            date: today_utc(),
            cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
        })
    }

    pub fn mode(&self) -> &Mode {
        &self.manifest.mode[&self.mode_name]
    }

    /// The runs of this mode, in the manifest's order.
    pub fn runs(&self) -> impl Iterator<Item = &'a RunSpec> + '_ {
        self.manifest
            .runs
            .iter()
            .filter(|r| r.in_mode(&self.mode_name))
    }

    /// The folder of run `name` in this mode.
    pub fn dir(&self, name: &str) -> PathBuf {
        self.mode().runs.join(name)
    }

    /// The scene file of a run.
    pub fn scene(&self, run: &RunSpec) -> PathBuf {
        crate::scene::Scene::resolve(self.path, &run.scene)
    }

    /// Run `name`'s folder if it has a summary: this mode's, else the fallback mode's; None
    /// for a run this mode does not make.
    pub fn found(&self, name: &str) -> Result<Option<Found>, SummaryError> {
        let Some(run) = self
            .manifest
            .run(name)
            .filter(|r| r.in_mode(&self.mode_name))
        else {
            return Ok(None);
        };
        let mut places = vec![(self.dir(&run.name), run.name.clone())];
        if let Some(f) = &self.mode().fallback {
            let other = &self.manifest.mode[f];
            places.push((
                other.runs.join(&run.name),
                format!("{} ({f} mode)", run.name),
            ));
        }
        for (dir, label) in places {
            if let Some(summary) = read_if_there(&dir)? {
                return Ok(Some(Found {
                    dir,
                    label,
                    summary,
                }));
            }
        }
        Ok(None)
    }
}

/// Today's date (UTC), YYYY-MM-DD.
pub fn today_utc() -> String {
    let stamp = humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string();
    stamp[..10].to_string()
}

/// The summary of run folder `dir`, None when it has none (a bad one is an error).
pub fn read_if_there(dir: &Path) -> Result<Option<Summary>, SummaryError> {
    match Summary::read(dir) {
        Ok(s) => Ok(Some(s)),
        Err(SummaryError::Io { source, .. }) if source.kind() == std::io::ErrorKind::NotFound => {
            Ok(None)
        }
        Err(e) => Err(e),
    }
}
