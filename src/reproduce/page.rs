//! The page being written: what its templates can name, the runs it can show, and the
//! helpers its blocks draw with (figures, links, map pictures).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::template::{self, PageVars, RunVars};
use super::{Found, ReproduceError, Reproduction};
use crate::analysis::curve_series;
use crate::output::plots::stress_strain_plot;

/// One page being written.
pub struct Page<'r, 'a> {
    pub r: &'r Reproduction<'a>,
    /// Where in the manifest the text being rendered is (for errors).
    pub at: String,
}

impl<'r, 'a> Page<'r, 'a> {
    pub fn vars(&self) -> PageVars<'_> {
        let mode = self.r.mode();
        PageVars {
            mode: &self.r.mode_name,
            date: self.r.date.clone(),
            cores: self.r.cores,
            runs: mode.runs.display().to_string(),
            groups: &mode.sets,
        }
    }

    /// Renders a page template.
    pub fn text(&self, field: &str, text: &str) -> Result<String, ReproduceError> {
        template::render(text, &self.vars(), None).map_err(|m| self.template_error(field, m))
    }

    /// Renders a run template for `found`, a run of the manifest.
    pub fn run_text(
        &self,
        field: &str,
        text: &str,
        name: &str,
        found: &Found,
    ) -> Result<String, ReproduceError> {
        let spec = self.r.manifest.run(name).expect("checked on load");
        let vars = RunVars {
            name,
            label: found.label.clone(),
            dir: found.dir.display().to_string(),
            sets: spec.overrides(self.r.mode()),
            summary: serde_json::to_value(&found.summary).expect("a summary serialises"),
        };
        template::render(text, &self.vars(), Some(&vars))
            .map_err(|m| self.template_error(&format!("{field} of run '{name}'"), m))
    }

    fn template_error(&self, field: &str, source: template::TemplateError) -> ReproduceError {
        ReproduceError::Template {
            manifest: self.r.path.display().to_string(),
            at: format!("{}: {field}", self.at),
            source,
        }
    }

    /// The runs of `names` that exist, in order.
    pub fn found(&self, names: &[String]) -> Result<Vec<(String, Found)>, ReproduceError> {
        let mut out = Vec::new();
        for n in names {
            if let Some(f) = self.r.found(n)? {
                out.push((n.clone(), f));
            }
        }
        Ok(out)
    }

    /// A link to figure `file` from the page.
    pub fn link(&self, file: &str) -> String {
        let folder = self.r.manifest.figures.to_string_lossy().replace('\\', "/");
        format!("{folder}/{file}")
    }

    /// Draws the stress–strain curves of `runs` into figure `file`; returns its markdown.
    pub fn curves(
        &self,
        file: &str,
        title: &str,
        runs: &[(String, &Path)],
        shear: bool,
    ) -> Result<String, ReproduceError> {
        let series = runs
            .iter()
            .map(|(label, dir)| curve_series(label.clone(), dir))
            .collect::<Result<Vec<_>, _>>()?;
        stress_strain_plot(&self.r.figures.join(file), title, shear, &series)?;
        Ok(format!("![{title}]({})\n\n", self.link(file)))
    }

    /// Copies the map pictures of run `name` into the figures (as `NAME-file.png`, after
    /// removing those of an earlier run of that name); returns their markdown.
    pub fn copy_maps(&self, name: &str, dir: &Path) -> Result<String, ReproduceError> {
        let prefix = format!("{name}-");
        let figures = &self.r.figures;
        for e in std::fs::read_dir(figures).map_err(ReproduceError::io(figures))? {
            let p = e.map_err(ReproduceError::io(figures))?.path();
            let name = p.file_name().map(|n| n.to_string_lossy().into_owned());
            if name.is_some_and(|n| n.starts_with(&prefix) && n.ends_with(".png")) {
                std::fs::remove_file(&p).map_err(ReproduceError::io(&p))?;
            }
        }
        let maps = dir.join("maps");
        let mut pngs: Vec<PathBuf> = match std::fs::read_dir(&maps) {
            Ok(entries) => entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "png"))
                .collect(),
            Err(_) => Vec::new(),
        };
        pngs.sort();
        let mut md = String::new();
        for png in &pngs {
            let file = format!(
                "{prefix}{}",
                png.file_name().expect("a file").to_string_lossy()
            );
            std::fs::copy(png, figures.join(&file)).map_err(ReproduceError::io(png))?;
            let _ = writeln!(md, "![map]({})", self.link(&file));
        }
        if !pngs.is_empty() {
            md.push('\n');
        }
        Ok(md)
    }
}

/// An integer with thousands separators.
pub fn thousands(n: u64) -> String {
    template::group_thousands(&n.to_string())
}
