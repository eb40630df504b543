//! Reduced Lennard-Jones units and their SI values (docs/model.md, "Units").
//!
//! The atomistic core works in reduced units (σ_AA, ε_AA, unit mass); the finite elements work
//! in SI. The paper gives ε0 = 2.4503 kJ/mol and σ0 = 3.385 Å and no mass; the default mass is
//! argon's 39.948 g/mol. Then one stress unit ε0/σ0³ ≈ 104.9 MPa and one time unit ≈ 1.367 ps.

use serde::{Deserialize, Serialize};

use crate::error::base::ConfigError;

/// Avogadro's number (1/mol).
pub const AVOGADRO: f64 = 6.022_140_76e23;

/// The SI meaning of the reduced units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Units {
    /// ε_AA in kJ/mol.
    pub epsilon_kj_per_mol: f64,
    /// σ_AA in Å.
    pub sigma_angstrom: f64,
    /// Atomic mass in g/mol.
    pub mass_g_per_mol: f64,
}

impl Default for Units {
    fn default() -> Self {
        Self {
            epsilon_kj_per_mol: 2.4503,
            sigma_angstrom: 3.385,
            mass_g_per_mol: 39.948,
        }
    }
}

impl Units {
    /// ε in J.
    pub fn energy_j(&self) -> f64 {
        self.epsilon_kj_per_mol * 1e3 / AVOGADRO
    }

    /// σ in m.
    pub fn length_m(&self) -> f64 {
        self.sigma_angstrom * 1e-10
    }

    /// Atomic mass in kg.
    pub fn mass_kg(&self) -> f64 {
        self.mass_g_per_mol * 1e-3 / AVOGADRO
    }

    /// One reduced stress unit ε/σ³ in Pa.
    pub fn stress_pa(&self) -> f64 {
        self.energy_j() / self.length_m().powi(3)
    }

    /// One reduced time unit σ·sqrt(m/ε) in s.
    pub fn time_s(&self) -> f64 {
        self.length_m() * (self.mass_kg() / self.energy_j()).sqrt()
    }

    /// One reduced velocity unit σ/τ in m/s.
    pub fn velocity_m_per_s(&self) -> f64 {
        self.length_m() / self.time_s()
    }

    /// Mass density in kg/m³ of a number density `rho` (atoms per σ³).
    pub fn mass_density(&self, rho: f64) -> f64 {
        rho * self.mass_kg() / self.length_m().powi(3)
    }

    /// Checks that every value is finite and positive, naming the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (name, v) in [
            ("epsilon_kj_per_mol", self.epsilon_kj_per_mol),
            ("sigma_angstrom", self.sigma_angstrom),
            ("mass_g_per_mol", self.mass_g_per_mol),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ConfigError::value(
                    format!("units.{name}"),
                    format!("must be finite and > 0, found {v}"),
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_units() {
        let u = Units::default();
        // docs/model.md: 104.9 MPa, 1.367 ps, density 1.2 ≈ 2052 kg/m³.
        assert!(
            (u.stress_pa() / 1e6 - 104.9).abs() < 0.1,
            "{}",
            u.stress_pa()
        );
        assert!((u.time_s() / 1e-12 - 1.367).abs() < 0.002, "{}", u.time_s());
        assert!((u.mass_density(1.2) - 2052.0).abs() < 3.0);
    }
}
