//! Scenes: a TOML file that says what to simulate (docs/scenes.md has the schema).
//!
//! - [`config`]: the tables as serde structs, with their defaults;
//! - [`validate`]: the checks of a parsed scene;
//! - [`launch`]: a scene's run from start to end, everything before its first step made in
//!   one place;
//! - [`build`]: the scene made into a mesh, point states, grips and a stress service;
//! - [`run`]: the loop, its two macro solvers, and [`state`] the loop's state a
//!   [`checkpoint`] saves;
//! - [`points`]: a rank's points, and [`exchange`] the record the ranks exchange of each;
//! - [`loading`]: the loading program.
//!
//! What is read back from a finished run (curves, bands, comparisons, ablations) is the
//! [`crate::analysis`] layer's.
//!
//! `--set key.path=value` overrides are applied to the parsed TOML before it is checked, so
//! they are checked the same way as the file.

pub mod build;
pub mod checkpoint;
pub mod config;
pub mod error;
pub mod exchange;
pub mod launch;
pub mod loading;
pub mod points;
pub mod run;
mod solver_spec;
pub mod state;
mod validate;

use std::path::{Path, PathBuf};

use crate::error::base::ConfigError;

pub use config::*;

impl Scene {
    /// Reads a scene file and applies `key.path=value` overrides.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Self, ConfigError> {
        let text = crate::error::base::read_text(path)?;
        Self::parse(&text, path, overrides)
    }

    /// Parses scene text (`path` names it in errors).
    pub fn parse(text: &str, path: &Path, overrides: &[String]) -> Result<Self, ConfigError> {
        let name = path.display().to_string();
        // Parse the file as written first, so that errors carry its line numbers.
        let scene: Scene = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: name.clone(),
            message: crate::error::base::toml_message(text, &e),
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
        if let Some(resolved) = scene.mesh_file(path).filter(|p| !p.is_file()) {
            return Err(ConfigError::Invalid {
                path: name,
                message: format!("mesh.file: {}: no such file", resolved.display()),
            });
        }
        scene.validate().map_err(|e| match e {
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

    /// The Gmsh file of a `gmsh` mesh, resolved against the scene file's folder.
    pub fn mesh_file(&self, scene_path: &Path) -> Option<PathBuf> {
        match &self.mesh {
            MeshSpec::Gmsh { file, .. } => Some(Self::resolve(scene_path, file)),
            _ => None,
        }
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
