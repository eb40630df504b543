//! What exact answers cost: a run's totals of the relaxations' work ([`RelaxWork`]) by why
//! each relaxation was made and whether it found a plastic event ([`ExactCosts`]).
//!
//! A run adds every exact result of its own points ([`ExactCosts::add`]); the ranks' tables
//! are merged for the summary. Counts are exact; core-seconds are each relaxation's own wall
//! time on its thread.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::result::{Fallback, Provenance, RelaxWork, StressResult};

/// Force evaluations a factorisation is counted as in [`RelaxWork::weighted`].
pub const FACTORISATION_WEIGHT: f64 = 20.0;

/// The totals of one kind of exact relaxation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct CostRow {
    pub count: u64,
    #[serde(flatten)]
    pub work: RelaxWork,
    pub core_seconds: f64,
}

impl CostRow {
    fn add(&mut self, o: &Self) {
        self.count += o.count;
        self.work.add(&o.work);
        self.core_seconds += o.core_seconds;
    }

    /// The table cells of the row, each closed by a bar: count, force evaluations, solves,
    /// factorisations (failed), list builds and work per relaxation, then milliseconds per
    /// relaxation.
    pub fn cells(&self) -> String {
        let n = self.count.max(1) as f64;
        format!(
            "{} | {:.2} | {:.2} | {:.3} ({:.3}) | {:.3} | {:.2} | {:.3} |",
            self.count,
            self.work.force_evaluations as f64 / n,
            self.work.solves as f64 / n,
            self.work.factorisations as f64 / n,
            self.work.failed_factorisations as f64 / n,
            self.work.list_builds as f64 / n,
            self.weighted_per_relaxation(),
            1e3 * self.core_seconds / n
        )
    }

    /// Work per relaxation in force evaluations ([`RelaxWork::weighted`]).
    pub fn weighted_per_relaxation(&self) -> f64 {
        self.work.weighted(FACTORISATION_WEIGHT) / self.count.max(1) as f64
    }
}

/// Why an exact relaxation was made, as the tables name it: a cache's fallback, or `exact`
/// for a run without a cache.
pub fn reason_name(why: Option<Fallback>) -> &'static str {
    match why {
        None => "exact",
        Some(Fallback::Disabled) => "disabled",
        Some(Fallback::NoEntry) => "no_entry",
        Some(Fallback::OutsideRadius) => "outside_radius",
        Some(Fallback::ErrorEstimate) => "error_estimate",
        Some(Fallback::NearInstability) => "near_instability",
        Some(Fallback::Lookahead) => "lookahead",
        Some(Fallback::Recheck) => "recheck",
        Some(Fallback::Requested) => "requested",
    }
}

/// Exact relaxations by reason and by whether they found a plastic event. The map's key is
/// `"<reason>/event"` or `"<reason>/no_event"`; summary.json holds it as a table of rows.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct ExactCosts {
    pub rows: BTreeMap<String, CostRow>,
}

impl ExactCosts {
    /// Adds one answer: nothing for a served one.
    pub fn add(&mut self, r: &StressResult) {
        let Provenance::Relaxed { fallback } = r.provenance else {
            return;
        };
        let key = format!(
            "{}/{}",
            reason_name(fallback),
            if r.plastic_event { "event" } else { "no_event" }
        );
        self.rows.entry(key).or_default().add(&CostRow {
            count: 1,
            work: r.work,
            core_seconds: r.seconds,
        });
    }

    /// Adds another table (another step's, another rank's).
    pub fn merge(&mut self, o: &Self) {
        for (k, row) in &o.rows {
            self.rows.entry(k.clone()).or_default().add(row);
        }
    }

    /// The total over every row.
    pub fn total(&self) -> CostRow {
        let mut t = CostRow::default();
        self.rows.values().for_each(|r| t.add(r));
        t
    }

    /// The total over the rows whose key starts with `reason/`.
    pub fn of_reason(&self, reason: &str) -> CostRow {
        let mut t = CostRow::default();
        self.rows
            .iter()
            .filter(|(k, _)| k.split('/').next() == Some(reason))
            .for_each(|(_, r)| t.add(r));
        t
    }

    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// A Markdown table, a row per reason and outcome and one of totals: count, force
    /// evaluations, solves, factorisations (failed), list builds per relaxation, work (force
    /// evaluations plus [`FACTORISATION_WEIGHT`] per factorisation) and milliseconds per
    /// relaxation, and core-seconds in all.
    pub fn markdown(&self) -> String {
        let mut out = String::from(
            "| exact relaxations | count | force evaluations each | solves each | factorisations each (failed) | list builds each | work each | ms each | core-s |\n|---|---|---|---|---|---|---|---|---|\n",
        );
        let line =
            |name: &str, r: &CostRow| format!("| {name} | {} {:.1} |\n", r.cells(), r.core_seconds);
        for (k, r) in &self.rows {
            out.push_str(&line(&k.replace('/', ", ").replace('_', " "), r));
        }
        out.push_str(&line("**all**", &self.total()));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::atomistic::minimise::MinimiseReport;
    use nalgebra::Matrix3;

    fn answer(provenance: Provenance, plastic_event: bool, evaluations: u64) -> StressResult {
        StressResult {
            p: Matrix3::zeros(),
            sigma: Matrix3::zeros(),
            energy_per_atom: 0.0,
            provenance,
            relax: MinimiseReport::not_run(),
            plastic_event,
            events: Default::default(),
            dissipation_per_atom: 0.0,
            max_nonaffine_displacement: 0.0,
            relaxation_energy_per_atom: 0.0,
            lowest_eigenvalue: None,
            seconds: 0.5,
            work: RelaxWork {
                force_evaluations: evaluations,
                factorisations: 1,
                ..Default::default()
            },
        }
    }

    #[test]
    fn rows_split_by_reason_and_event_and_merge_by_key() {
        let radius = Provenance::Relaxed {
            fallback: Some(Fallback::OutsideRadius),
        };
        let served = Provenance::Served {
            distance: 0.0,
            predictor: Default::default(),
        };
        let mut a = ExactCosts::default();
        a.add(&answer(radius, false, 10));
        a.add(&answer(radius, true, 30));
        a.add(&answer(served, false, 99));
        a.add(&answer(Provenance::EXACT, false, 8));
        let mut b = ExactCosts::default();
        b.add(&answer(radius, false, 12));
        a.merge(&b);
        let row = a.rows["outside_radius/no_event"];
        assert_eq!((row.count, row.work.force_evaluations), (2, 22));
        assert_eq!(row.core_seconds, 1.0);
        assert_eq!(a.rows["outside_radius/event"].count, 1);
        assert_eq!(a.rows["exact/no_event"].count, 1);
        assert_eq!(a.total().count, 4, "served answers cost nothing");
        assert_eq!(a.of_reason("outside_radius").work.force_evaluations, 52);
        // 52 evaluations and 3 factorisations over 3 relaxations
        let w = a.of_reason("outside_radius").weighted_per_relaxation();
        assert!((w - (52.0 + 60.0) / 3.0).abs() < 1e-12, "{w}");
        let json = serde_json::to_string(&a).unwrap();
        assert_eq!(serde_json::from_str::<ExactCosts>(&json).unwrap(), a);
        assert!(
            a.markdown()
                .contains("| outside radius, no event | 2 | 11.00 |")
        );
    }
}
