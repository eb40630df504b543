//! The checks of a whole scene after it parsed: values in range, names that exist, tables
//! that agree. Each error names the key.

use super::Scene;
use super::config::{MAX_ELEMENTS, MeshSpec, positive, value_error};
use crate::error::base::ConfigError;

/// The longest scene title accepted.
pub const MAX_TITLE_CHARS: usize = 1000;

impl Scene {
    /// Checks values that types cannot.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.units.validate()?;
        // (the title goes into plots and summaries: a page of text, not a book)
        if self.title.chars().count() > MAX_TITLE_CHARS {
            return Err(value_error(
                "title",
                &format!(
                    "{} characters; at most {MAX_TITLE_CHARS}",
                    self.title.chars().count()
                ),
            ));
        }
        self.mesh.validate()?;
        self.solver.validate()?;
        self.validate_time()?;
        if let Some(d) = &self.diagnostics {
            d.validate(None)?;
        }
        self.validate_output()?;
        if !(self.loading.ramp_seconds >= 0.0 && self.loading.ramp_seconds.is_finite()) {
            return Err(value_error(
                "loading.ramp_seconds",
                &format!(
                    "must be finite and >= 0, found {}",
                    self.loading.ramp_seconds
                ),
            ));
        }
        self.relaxation.service_settings()?;
        self.cache.validate()?;
        self.loading.program()?;
        // Checks that exactly one of rate and velocity is given, finite and positive.
        self.loading.speed_and_rate(1.0)?;
        Ok(())
    }

    /// `[time]`, `[checkpoint]` and `[balance]`: steps, damping, intervals, gains.
    fn validate_time(&self) -> Result<(), ConfigError> {
        if let Some(dt) = self.time.dt {
            positive("time.dt", dt)?;
        }
        positive("time.safety", self.time.safety)?;
        if !(self.time.damping >= 0.0 && self.time.damping.is_finite()) {
            return Err(value_error(
                "time.damping",
                &format!("must be finite and >= 0, found {}", self.time.damping),
            ));
        }
        for (field, v) in [
            ("checkpoint.every_minutes", self.checkpoint.every_minutes),
            ("checkpoint.max_factor_mb", self.checkpoint.max_factor_mb),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(value_error(
                    field,
                    &format!("must be finite and >= 0, found {v}"),
                ));
            }
        }
        let gain = self.balance.min_gain;
        if !((0.0..1.0).contains(&gain)) {
            return Err(value_error(
                "balance.min_gain",
                &format!("must be >= 0 and < 1, found {gain}"),
            ));
        }
        Ok(())
    }

    /// `[output]`: the row interval and the strains of fields and maps.
    fn validate_output(&self) -> Result<(), ConfigError> {
        if self.output.every == 0 {
            return Err(value_error("output.every", "must be >= 1"));
        }
        for (field, list) in [
            ("output.fields_at", &self.output.fields_at),
            ("output.maps_at", &self.output.maps_at),
        ] {
            if let Some(v) = list.iter().find(|v| !v.is_finite()) {
                return Err(value_error(field, &format!("must be finite, found {v}")));
            }
        }
        Ok(())
    }
}

impl MeshSpec {
    /// Sizes and counts positive, and at most [`MAX_ELEMENTS`] tetrahedra.
    fn validate(&self) -> Result<(), ConfigError> {
        match self {
            MeshSpec::Box { size, divisions } => {
                for (i, s) in size.iter().enumerate() {
                    positive(&format!("mesh.size[{i}]"), *s)?;
                }
                if divisions.contains(&0) {
                    return Err(value_error("mesh.divisions", "every count must be >= 1"));
                }
                let tets = divisions.iter().try_fold(6usize, |a, &d| a.checked_mul(d));
                if tets.is_none_or(|t| t > MAX_ELEMENTS) {
                    return Err(value_error(
                        "mesh.divisions",
                        &format!(
                            "{divisions:?} gives more than {MAX_ELEMENTS} tetrahedra (each holds a 250-atom cell)"
                        ),
                    ));
                }
            }
            MeshSpec::NotchedBar(bar) => {
                bar.validate()
                    .map_err(|e| value_error("mesh", &e.to_string()))?;
                let tets = [bar.nx, bar.ny, bar.nz]
                    .iter()
                    .try_fold(6usize, |a, &d| a.checked_mul(d));
                if tets.is_none_or(|t| t > MAX_ELEMENTS) {
                    return Err(value_error(
                        "mesh.nx, mesh.ny, mesh.nz",
                        &format!("give more than {MAX_ELEMENTS} tetrahedra"),
                    ));
                }
            }
            MeshSpec::Gmsh { scale, .. } => positive("mesh.scale", *scale)?,
        }
        Ok(())
    }
}
