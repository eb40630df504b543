//! The quantities the paper's loading programs are judged by, per leg of
//! `stress_strain.csv`: for a loading leg the modulus, 0.2 %-offset yield stress and peak
//! stress, for an unloading leg the residual strain.

use serde::Serialize;

use super::rows::Row;

/// What one leg of the loading program did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LegSummary {
    pub leg: usize,
    /// `load` (moving away from zero stress) or `unload` (towards it).
    pub kind: &'static str,
    pub start_strain: f64,
    pub end_strain: f64,
    pub end_stress_mpa: f64,
    /// Stress of largest magnitude in the leg (signed).
    pub peak_stress_mpa: f64,
    /// Secant slope between 10 % and 40 % of the leg's peak stress change (MPa), for load
    /// legs (robust to the start-up transient of a dynamic run).
    pub modulus_mpa: Option<f64>,
    /// Stress where the strain first exceeds the elastic line by 0.2 % (load legs).
    pub offset_yield_mpa: Option<f64>,
    /// Strain at the end of an unload leg (the residual strain when it ends at zero stress).
    pub residual_strain: Option<f64>,
}

/// Stress window of the modulus fit (fractions of the peak stress change), and the offset of
/// the yield point.
const FIT_WINDOW: (f64, f64) = (0.1, 0.4);
const OFFSET: f64 = 0.002;

/// Summaries of every leg in `rows`, in order. The first row of a leg is the last row of the
/// previous one, so each leg starts where the program switched.
pub fn leg_summaries(rows: &[Row]) -> Vec<LegSummary> {
    let mut out = Vec::new();
    let mut start = 0;
    while start < rows.len() {
        let leg = rows[start].leg;
        let mut end = start;
        while end + 1 < rows.len() && rows[end + 1].leg == leg {
            end += 1;
        }
        // Include the switching row before the leg as its start point.
        let from = start.saturating_sub(1);
        let part = &rows[from..=end];
        // The row written after the program ends carries the next leg's number: skip it.
        if part.len() >= 3 {
            // A strain leg that reverses through zero stress (cyclic loading) is an unload
            // to the crossing, then a load in the other direction.
            let scale = part.iter().map(|r| r.stress_mpa.abs()).fold(0.0, f64::max);
            let s0 = part[0].stress_mpa;
            let cross = (s0.abs() > 0.05 * scale)
                .then(|| part.iter().position(|r| r.stress_mpa * s0 < 0.0))
                .flatten();
            match cross {
                Some(c) if c >= 2 && part.len() - c >= 2 => {
                    let mut unload = summarise(leg, &part[..=c]);
                    let (a, b) = (part[c - 1], part[c]);
                    let t = a.stress_mpa / (a.stress_mpa - b.stress_mpa);
                    unload.kind = "unload";
                    unload.residual_strain = Some(a.strain + t * (b.strain - a.strain));
                    unload.modulus_mpa = None;
                    unload.offset_yield_mpa = None;
                    out.push(unload);
                    out.push(summarise(leg, &part[c - 1..]));
                }
                _ => out.push(summarise(leg, part)),
            }
        }
        start = end + 1;
    }
    out
}

fn summarise(leg: usize, part: &[Row]) -> LegSummary {
    let first = part[0];
    let last = *part.last().expect("non-empty");
    let peak = part
        .iter()
        .map(|r| r.stress_mpa)
        .fold(0.0f64, |a, s| if s.abs() > a.abs() { s } else { a });
    let unloading = last.stress_mpa.abs() < first.stress_mpa.abs();
    let mut s = LegSummary {
        leg,
        kind: if unloading { "unload" } else { "load" },
        start_strain: first.strain,
        end_strain: last.strain,
        end_stress_mpa: last.stress_mpa,
        peak_stress_mpa: peak,
        modulus_mpa: None,
        offset_yield_mpa: None,
        residual_strain: None,
    };
    if unloading {
        s.residual_strain = Some(last.strain);
        return s;
    }
    // Least-squares slope through the rising part between 10 % and 40 % of the peak change,
    // before the peak (at least 3 points).
    let rise = peak - first.stress_mpa;
    let peak_at = part
        .iter()
        .position(|r| r.stress_mpa == peak)
        .unwrap_or(part.len() - 1);
    let fit: Vec<&Row> = part[..=peak_at]
        .iter()
        .filter(|r| {
            let t = (r.stress_mpa - first.stress_mpa) / rise;
            t >= FIT_WINDOW.0 && t <= FIT_WINDOW.1
        })
        .collect();
    if fit.len() >= 3 && rise != 0.0 {
        let n = fit.len() as f64;
        let mx = fit.iter().map(|r| r.strain).sum::<f64>() / n;
        let my = fit.iter().map(|r| r.stress_mpa).sum::<f64>() / n;
        let sxx: f64 = fit.iter().map(|r| (r.strain - mx).powi(2)).sum();
        let sxy: f64 = fit
            .iter()
            .map(|r| (r.strain - mx) * (r.stress_mpa - my))
            .sum();
        if sxx > 0.0 {
            let e = sxy / sxx;
            s.modulus_mpa = Some(e);
            // The elastic line through the fit window's centre (the start may lag).
            let dir = (last.strain - first.strain).signum();
            s.offset_yield_mpa = part
                .iter()
                .skip_while(|r| (r.stress_mpa - first.stress_mpa) / rise < FIT_WINDOW.1)
                .find(|r| {
                    let elastic = mx + (r.stress_mpa - my) / e;
                    dir * (r.strain - elastic) >= OFFSET
                })
                .map(|r| r.stress_mpa);
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Leg 0: bilinear load to 0.05 in steps of 2.5e-4, modulus `e`, flat at 600 MPa.
    fn bilinear_load(e: f64) -> Vec<Row> {
        let mut rows = vec![];
        let mut strain = 0.0;
        while strain < 0.05 {
            rows.push(Row {
                time_s: 0.0,
                strain,
                stress_mpa: (e * strain).min(600.0),
                leg: 0,
            });
            strain += 2.5e-4;
        }
        rows
    }

    /// Bilinear load to 0.05 (E = 60 GPa, flat at 600 MPa after 0.01), unload elastically to
    /// zero stress.
    fn bilinear() -> Vec<Row> {
        let e = 60_000.0;
        let mut rows = bilinear_load(e);
        let top = *rows.last().unwrap();
        let mut s = top.stress_mpa;
        let mut k = 1.0;
        while s > 0.0 {
            s = top.stress_mpa - e * 2.5e-4 * k;
            rows.push(Row {
                time_s: 0.0,
                strain: top.strain - 2.5e-4 * k,
                stress_mpa: s.max(0.0),
                leg: 1,
            });
            k += 1.0;
        }
        rows
    }

    #[test]
    fn bilinear_curve_gives_its_modulus_yield_and_residual() {
        let legs = leg_summaries(&bilinear());
        assert_eq!(legs.len(), 2);
        let load = &legs[0];
        assert_eq!(load.kind, "load");
        assert!((load.modulus_mpa.unwrap() - 60_000.0).abs() < 1.0);
        assert_eq!(load.offset_yield_mpa, Some(600.0));
        assert_eq!(load.peak_stress_mpa, 600.0);
        let unload = &legs[1];
        assert_eq!(unload.kind, "unload");
        // plastic strain = 0.05 − 600/60000 = 0.04 (to one strain step)
        assert!(
            (unload.residual_strain.unwrap() - 0.04).abs() < 3e-4,
            "{unload:?}"
        );
    }

    #[test]
    fn a_reversal_through_zero_stress_is_an_unload_then_a_load() {
        // Strain leg 0 → 0.05, then one strain leg straight to −0.05 (no stress leg between).
        let e = 60_000.0;
        let mut rows = bilinear_load(e);
        let plastic = 0.05 - 600.0 / e;
        let top = rows.last().unwrap().strain;
        let mut k = 1.0;
        loop {
            let x = top - 2.5e-4 * k;
            if x < -0.05 {
                break;
            }
            rows.push(Row {
                time_s: 0.0,
                strain: x,
                stress_mpa: (e * (x - plastic)).clamp(-600.0, 600.0),
                leg: 1,
            });
            k += 1.0;
        }
        let legs = leg_summaries(&rows);
        let kinds: Vec<&str> = legs.iter().map(|l| l.kind).collect();
        assert_eq!(kinds, ["load", "unload", "load"], "{legs:?}");
        assert!(
            (legs[1].residual_strain.unwrap() - plastic).abs() < 3e-4,
            "{legs:?}"
        );
        assert!((legs[2].modulus_mpa.unwrap() - e).abs() < 1.0);
        assert_eq!(legs[2].offset_yield_mpa, Some(-600.0));
    }
}
