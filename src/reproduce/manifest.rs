//! The reproduction manifest (TOML): modes, the run matrix and the page's sections.
//!
//! ```toml
//! title = "Validation"
//! page = "../docs/validation.md"   # relative to the manifest
//! figures = "validation"           # relative to the page's folder
//! default_mode = "full"
//!
//! [mode.quick]
//! runs = "runs/paper-quick"        # run folders, relative to where mstz runs
//! about = "small meshes"
//! sets.cube = ["mesh.divisions=[2,2,2]"]   # named override groups
//!
//! [[run]]
//! name = "I-uniaxial"
//! example = "I"
//! scene = "cube-uniaxial.toml"     # relative to the manifest
//! set = ["loading.rate=2e8"]
//! use = ["cube"]                   # groups of the mode, applied before `set`
//! modes = ["quick"]                # default: every mode
//!
//! [[section]]
//! title = "Example I"
//! example = "I"
//! [[section.block]]
//! kind = "text"
//! text = "..."
//! ```
//!
//! The block kinds are [`Block`]'s variants; their text fields are templates
//! (reproduce/template.rs).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::template::{self, Context};
use crate::error::base::{ConfigError, read_toml};
use crate::scene::Scene;

/// A reproduction manifest, as read.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub title: String,
    /// The page written, relative to the manifest.
    pub page: PathBuf,
    /// The figures' folder, relative to the page's folder.
    pub figures: PathBuf,
    /// Text under the page's generated first line (a template).
    #[serde(default)]
    pub header: String,
    /// The mode used when none is named.
    pub default_mode: String,
    pub mode: BTreeMap<String, Mode>,
    #[serde(rename = "run")]
    pub runs: Vec<RunSpec>,
    #[serde(rename = "section", default)]
    pub sections: Vec<Section>,
}

/// One mode of the reproduction (e.g. quick, full).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mode {
    /// The folder of this mode's run folders, relative to where mstz runs.
    pub runs: PathBuf,
    /// What the mode runs, for the page's header.
    #[serde(default)]
    pub about: String,
    /// A mode whose runs stand in for missing ones of this mode on the page (labelled).
    #[serde(default)]
    pub fallback: Option<String>,
    /// Named groups of overrides that runs `use`.
    #[serde(default)]
    pub sets: BTreeMap<String, Vec<String>>,
}

/// One run of the matrix.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    pub name: String,
    /// The example (page part) the run belongs to, for `--only`.
    pub example: String,
    /// The scene, relative to the manifest.
    pub scene: PathBuf,
    /// Override groups of the mode, applied in order before `set`.
    #[serde(default, rename = "use")]
    pub uses: Vec<String>,
    #[serde(default)]
    pub set: Vec<String>,
    /// The modes that run it (empty: all).
    #[serde(default)]
    pub modes: Vec<String>,
}

/// A `## ` section of the page.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Section {
    /// The heading (a template).
    pub title: String,
    /// The example the section shows; `--only` rewrites only its example's sections (and
    /// those of none, such as the run times).
    #[serde(default)]
    pub example: Option<String>,
    #[serde(rename = "block", default)]
    pub blocks: Vec<Block>,
}

/// One part of a section.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Block {
    /// Markdown prose (a template).
    Text { text: String },
    /// The stress–strain curves of several runs in one figure.
    Curves {
        file: String,
        title: String,
        runs: Vec<String>,
        #[serde(default)]
        shear: bool,
    },
    /// Per run: a caption (a run template) and the table of its legs (`mstz analyse curve`).
    Legs { runs: Vec<String>, caption: String },
    /// A picture a run made, copied into the figures.
    Image {
        run: String,
        /// The picture inside the run folder.
        path: PathBuf,
        file: String,
        caption: String,
        /// The picture's alternative text (default: its file name).
        #[serde(default)]
        alt: String,
    },
    /// Per run: a caption, the shear-band table of its maps (`mstz analyse bands`) and the
    /// maps' pictures.
    Bands {
        runs: Vec<String>,
        caption: String,
        #[serde(default = "default_quantile")]
        quantile: f64,
    },
    /// The angle between the bands and their widths, one column per run, one row per map.
    BandsByRun {
        runs: Vec<String>,
        #[serde(default = "default_quantile")]
        quantile: f64,
    },
    /// The table of the headline runs, the ablation's accuracy of their settings, and each
    /// one's comparison with an exact run where one was made (reproduce/headline.rs).
    Headline(Headline),
    /// The wall time of every run of the mode.
    RunTimes {},
}

/// The headline block: its runs' table, the accuracy of their cache settings from an
/// ablation, and their comparisons with exact runs (reproduce/headline.rs).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Headline {
    /// The headline runs (those of the mode are shown).
    pub runs: Vec<String>,
    /// Where the exact comparisons report the curve error: nominal strains, and "peak".
    #[serde(default)]
    pub marks: Vec<Mark>,
    #[serde(default)]
    pub ablation: Option<AblationRef>,
    #[serde(default)]
    pub exact: Vec<ExactRef>,
}

/// A mark of the exact comparisons.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum Mark {
    Strain(f64),
    /// "peak": the exact run's peak stress.
    Word(String),
}

impl Mark {
    fn valid(&self) -> bool {
        match self {
            Self::Strain(x) => x.is_finite() && *x != 0.0,
            Self::Word(w) => w == "peak",
        }
    }
}

/// The ablation that measured the accuracy of the headline runs' cache settings.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AblationRef {
    /// The ablation file, relative to the manifest.
    pub file: PathBuf,
    /// Its output folder (default: runs/<file stem>, as `mstz ablate` writes it).
    #[serde(default)]
    pub runs: Option<PathBuf>,
    /// The variant with the headline settings (a page template).
    pub variant: String,
}

/// An exact run of a headline run's scene, made by hand beside the mode's runs.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExactRef {
    /// The headline run.
    pub run: String,
    /// The exact run's folder name in the mode's run folder.
    pub exact: String,
    /// A second exact run differing only in a harmless detail: the noise floor.
    #[serde(default)]
    pub floor: Option<String>,
    /// What the bar is called in the text.
    pub title: String,
    /// The cost of the exact run, said when it has not been made.
    pub cost: String,
    /// The figure of the curves.
    pub figure: String,
}

fn default_quantile() -> f64 {
    0.9
}

/// The error of a manifest check: the manifest's file and what is wrong.
type Bad<'a> = &'a dyn Fn(String) -> ConfigError;

impl Manifest {
    /// Reads and checks the manifest at `path`: names, modes, groups, runs named by blocks,
    /// templates and scene files (each error names the manifest and the field).
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let name = path.display().to_string();
        let manifest: Self = read_toml(path)?;
        let bad = |message: String| ConfigError::Invalid {
            path: name.clone(),
            message,
        };
        manifest.check(path, &bad)?;
        Ok(manifest)
    }

    fn check(&self, path: &Path, bad: Bad) -> Result<(), ConfigError> {
        if !self.mode.contains_key(&self.default_mode) {
            return Err(bad(format!(
                "default_mode: no mode '{}' (modes: {})",
                self.default_mode,
                self.mode_names()
            )));
        }
        for (m, mode) in &self.mode {
            let Some(f) = &mode.fallback else { continue };
            match self.mode.get(f) {
                Some(_) if f == m => {
                    return Err(bad(format!("mode.{m}.fallback: no other mode '{f}'")));
                }
                None => return Err(bad(format!("mode.{m}.fallback: no other mode '{f}'"))),
                // (a page shows a mode's runs or its fallback's, no further: a chain, or a
                // cycle, would promise runs it never looks for)
                Some(other) if other.fallback.is_some() => {
                    return Err(bad(format!(
                        "mode.{m}.fallback: mode '{f}' falls back to '{}' in turn; a fallback is one level (give '{m}' the mode whose runs it should show)",
                        other.fallback.as_deref().unwrap_or_default()
                    )));
                }
                Some(_) => {}
            }
        }
        if self.runs.is_empty() {
            return Err(bad(
                "run: the manifest names no run (its [[run]] tables)".into()
            ));
        }
        if let Some(m) = self
            .mode
            .keys()
            .find(|m| !self.runs.iter().any(|r| r.in_mode(m)))
        {
            return Err(bad(format!("mode.{m}: no run is made in this mode")));
        }
        let mut seen = std::collections::BTreeSet::new();
        for r in &self.runs {
            self.check_run(r, path, bad)?;
            if !seen.insert(r.name.as_str()) {
                return Err(bad(format!("two runs are called '{}'", r.name)));
            }
        }
        let template = |at: &str, text: &str| {
            template::check(text, Context::Page).map_err(|e| bad(format!("{at}: {e}")))
        };
        template("header", &self.header)?;
        for (i, s) in self.sections.iter().enumerate() {
            let at = format!("section {} ('{}')", i + 1, s.title);
            template(&format!("{at}: title"), &s.title)?;
            for (j, b) in s.blocks.iter().enumerate() {
                let at = format!("{at}, block {}", j + 1);
                self.check_block(b, &|m| bad(format!("{at}: {m}")))?;
            }
        }
        Ok(())
    }

    fn check_run(&self, r: &RunSpec, path: &Path, bad: Bad) -> Result<(), ConfigError> {
        let bad = |m: String| bad(format!("run '{}': {m}", r.name));
        if !valid_name(&r.name) {
            return Err(bad(
                "a name must be 1-100 letters, digits, '-', '_' or '.', not starting with '.'"
                    .into(),
            ));
        }
        let scene = Scene::resolve(path, &r.scene);
        if !scene.is_file() {
            return Err(bad(format!("scene {} not found", scene.display())));
        }
        if let Some(m) = r.modes.iter().find(|m| !self.mode.contains_key(*m)) {
            return Err(bad(format!("modes: no mode '{m}'")));
        }
        for (m, mode) in self.mode.iter().filter(|(m, _)| r.in_mode(m)) {
            if let Some(g) = r.uses.iter().find(|g| !mode.sets.contains_key(*g)) {
                return Err(bad(format!(
                    "use: mode '{m}' has no override group '{g}' (add mode.{m}.sets.{g}, empty if it needs none)"
                )));
            }
        }
        Ok(())
    }

    fn check_block(&self, b: &Block, bad: Bad) -> Result<(), ConfigError> {
        let runs = |names: &[String]| match names.iter().find(|n| self.run(n).is_none()) {
            Some(n) => Err(bad(format!("no run '{n}' in the manifest"))),
            None => Ok(()),
        };
        let template = |field: &str, text: &str, context| {
            template::check(text, context).map_err(|e| bad(format!("{field}: {e}")))
        };
        let quantile = |q: f64| {
            if q > 0.0 && q < 1.0 {
                Ok(())
            } else {
                Err(bad(format!("quantile must lie in (0, 1), found {q}")))
            }
        };
        match b {
            Block::Text { text } => template("text", text, Context::Page),
            Block::Curves { runs: r, title, .. } => {
                runs(r)?;
                template("title", title, Context::Page)
            }
            Block::Legs { runs: r, caption } => {
                runs(r)?;
                template("caption", caption, Context::Run)
            }
            Block::Image { run, caption, .. } => {
                runs(std::slice::from_ref(run))?;
                template("caption", caption, Context::Run)
            }
            Block::Bands {
                runs: r,
                caption,
                quantile: q,
            } => {
                runs(r)?;
                quantile(*q)?;
                template("caption", caption, Context::Run)
            }
            Block::BandsByRun {
                runs: r,
                quantile: q,
            } => {
                runs(r)?;
                quantile(*q)
            }
            Block::Headline(h) => {
                runs(&h.runs)?;
                let exact: Vec<String> = h.exact.iter().map(|e| e.run.clone()).collect();
                runs(&exact)?;
                if let Some(m) = h.marks.iter().find(|m| !m.valid()) {
                    return Err(bad(format!(
                        "marks: {m:?} is neither a non-zero strain nor \"peak\""
                    )));
                }
                match &h.ablation {
                    Some(a) => template("ablation.variant", &a.variant, Context::Page),
                    None => Ok(()),
                }
            }
            Block::RunTimes {} => Ok(()),
        }
    }

    /// The run called `name`.
    pub fn run(&self, name: &str) -> Option<&RunSpec> {
        self.runs.iter().find(|r| r.name == name)
    }

    /// The names of the modes, for messages.
    pub fn mode_names(&self) -> String {
        self.mode.keys().cloned().collect::<Vec<_>>().join(", ")
    }
}

/// Run names become folder names: letters, digits, '-', '_', '.' only.
fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && !name.starts_with('.')
        && name.len() <= 100
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
}

impl RunSpec {
    /// Whether mode `m` runs it.
    pub fn in_mode(&self, m: &str) -> bool {
        self.modes.is_empty() || self.modes.iter().any(|x| x == m)
    }

    /// Its overrides in `mode`: the groups it uses, then its own.
    pub fn overrides(&self, mode: &Mode) -> Vec<String> {
        let mut out: Vec<String> = self
            .uses
            .iter()
            .flat_map(|g| mode.sets.get(g).into_iter().flatten().cloned())
            .collect();
        out.extend(self.set.iter().cloned());
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_that_are_not_folder_names_are_refused() {
        assert!(valid_name("IV-coarse_2.5"));
        for bad in ["", "../up", "a b", ".hidden", "x/y"] {
            assert!(!valid_name(bad), "{bad:?}");
        }
    }
}
