//! Accuracy-versus-speed ablation: one scene run in several variants, each compared with a
//! reference variant (normally the exact run, cache off).
//!
//! An ablation file (TOML) names the scene, overrides applied to every variant, and the
//! variants with their own overrides; one variant is the `reference`, any may be a
//! `noise-floor` (an exact run that differs only in a harmless detail, such as the starting
//! guess or the minimiser: trajectories after plastic events are chaotic, so the largest error
//! of these runs is the error below which differences mean nothing).
//!
//! Each variant is compared with the reference by scene/compare.rs (the curve and field
//! errors, as `mstz analyse compare` reports them).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::base::{ConfigError, read_toml};

/// An ablation file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AblationSpec {
    #[serde(default)]
    pub title: String,
    /// The scene, relative to the ablation file.
    pub scene: PathBuf,
    /// Overrides applied to every variant (e.g. a shorter program).
    #[serde(default)]
    pub set: Vec<String>,
    #[serde(rename = "variant")]
    pub variants: Vec<VariantSpec>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariantSpec {
    pub name: String,
    #[serde(default)]
    pub role: Role,
    #[serde(default)]
    pub set: Vec<String>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Role {
    Reference,
    NoiseFloor,
    #[default]
    Variant,
}

impl AblationSpec {
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let name = path.display().to_string();
        let spec: Self = read_toml(path)?;
        let invalid = |message: String| ConfigError::Invalid {
            path: name.clone(),
            message,
        };
        let refs = spec
            .variants
            .iter()
            .filter(|v| v.role == Role::Reference)
            .count();
        if refs != 1 {
            return Err(invalid(format!(
                "exactly one variant needs role = \"reference\" (found {refs})"
            )));
        }
        let mut names: Vec<&str> = spec.variants.iter().map(|v| v.name.as_str()).collect();
        names.sort_unstable();
        if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
            return Err(invalid(format!("two variants are called '{}'", w[0])));
        }
        if let Some(v) = spec.variants.iter().find(|v| {
            v.name.is_empty()
                || !v
                    .name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        }) {
            return Err(invalid(format!(
                "variant name '{}' must be non-empty and use only letters, digits, '-', '_', '.'",
                v.name
            )));
        }
        Ok(spec)
    }
}
