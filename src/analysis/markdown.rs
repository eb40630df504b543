//! Markdown tables of a run's measurements, as `mstz analyse` prints them and the
//! reproduction's page shows them.

use std::fmt::Write as _;

use crate::analysis::{Bands, LegSummary};

/// The table of a run's loading legs (`mstz analyse curve`).
pub fn legs_table(legs: &[LegSummary]) -> String {
    let mut md = String::from(
        "| leg | kind | strain from → to | modulus (GPa) | 0.2 % yield (MPa) | peak (MPa) | residual strain |\n|---|---|---|---|---|---|---|\n",
    );
    let opt = |v: Option<f64>, scale: f64, digits: usize| {
        v.map_or("—".to_string(), |x| format!("{:.*}", digits, x * scale))
    };
    for l in legs {
        let _ = writeln!(
            md,
            "| {} | {} | {:.4} → {:.4} | {} | {} | {:.1} | {} |",
            l.leg,
            l.kind,
            l.start_strain,
            l.end_strain,
            opt(l.modulus_mpa, 1e-3, 2),
            opt(l.offset_yield_mpa, 1.0, 1),
            l.peak_stress_mpa,
            opt(l.residual_strain, 1.0, 4)
        );
    }
    md
}

/// The table of the shear bands of a run's maps (`mstz analyse bands`): one row per map.
pub fn bands_table(rows: &[(String, Option<Bands>)]) -> String {
    let mut md = String::from(
        "| map | band angles to x (°) | angle between (°) | widths (elements) | widths (µm) | elements |\n|---|---|---|---|---|---|\n",
    );
    for (n, b) in rows {
        let _ = match b {
            Some(b) => writeln!(
                md,
                "| {n} | {:.1}, {:.1} | {:.1} | {:.1}, {:.1} | {:.1}, {:.1} | {}, {} |",
                b.angles_deg[0],
                b.angles_deg[1],
                b.angle_between_deg,
                b.widths_elements[0],
                b.widths_elements[1],
                1e6 * b.widths[0],
                1e6 * b.widths[1],
                b.elements[0],
                b.elements[1]
            ),
            None => writeln!(md, "| {n} | no two bands found | | | | |"),
        };
    }
    md
}
