//! What a rank tells the others of each of its points after a step: one [`PointRecord`],
//! packed as [`PointRecord::LEN`] numbers in a fixed order, so that every rank unpacks the
//! same copies of the numbers the service returned (a run is bitwise the same on any number
//! of ranks).

use nalgebra::Matrix3;

use crate::stress::StressResult;

/// How a point's step went.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Outcome {
    /// Relaxed exactly (else served by the cache).
    pub relaxed: bool,
    /// The relaxation found a plastic event.
    pub plastic: bool,
    /// The point failed; its owner reports why.
    pub failed: bool,
    /// With `failed`: not relaxed because the step was abandoned (src/stop.rs).
    pub abandoned: bool,
}

impl Outcome {
    const RELAXED: u64 = 1;
    const PLASTIC: u64 = 2;
    const FAILED: u64 = 4;
    const ABANDONED: u64 = 8;

    fn bits(self) -> u64 {
        [
            (self.relaxed, Self::RELAXED),
            (self.plastic, Self::PLASTIC),
            (self.failed, Self::FAILED),
            (self.abandoned, Self::ABANDONED),
        ]
        .iter()
        .filter(|(on, _)| *on)
        .fold(0, |bits, (_, bit)| bits | bit)
    }

    fn from_bits(b: u64) -> Self {
        Self {
            relaxed: b & Self::RELAXED != 0,
            plastic: b & Self::PLASTIC != 0,
            failed: b & Self::FAILED != 0,
            abandoned: b & Self::ABANDONED != 0,
        }
    }
}

/// One point's answer of a step, as the ranks exchange it.
#[derive(Debug, Clone, PartialEq)]
pub struct PointRecord {
    /// First Piola–Kirchhoff and Cauchy stress (reduced units).
    pub p: Matrix3<f64>,
    pub sigma: Matrix3<f64>,
    /// Seconds the point's answer took.
    pub seconds: f64,
    /// Force evaluations of its relaxation (0 when served).
    pub evaluations: u64,
    pub outcome: Outcome,
    /// The point's plastic events so far.
    pub plastic_events: u64,
}

impl PointRecord {
    /// Numbers per point: P (9), σ (9), seconds, evaluations, outcome, plastic events.
    pub const LEN: usize = 22;

    /// The record of an answer.
    pub fn answered(r: &StressResult, plastic_events: u64) -> Self {
        Self {
            p: r.p,
            sigma: r.sigma,
            seconds: r.seconds,
            evaluations: r.relax.evaluations as u64,
            outcome: Outcome {
                relaxed: r.provenance.is_relaxed(),
                plastic: r.plastic_event,
                ..Outcome::default()
            },
            plastic_events,
        }
    }

    /// The record of a point that failed (`abandoned`: because the step was).
    pub fn failed(abandoned: bool, plastic_events: u64) -> Self {
        Self {
            p: Matrix3::zeros(),
            sigma: Matrix3::zeros(),
            seconds: 0.0,
            evaluations: 0,
            outcome: Outcome {
                failed: true,
                abandoned,
                ..Outcome::default()
            },
            plastic_events,
        }
    }

    /// Appends the record's [`PointRecord::LEN`] numbers to `out`.
    pub fn pack(&self, out: &mut Vec<f64>) {
        out.extend_from_slice(self.p.as_slice());
        out.extend_from_slice(self.sigma.as_slice());
        out.extend([
            self.seconds,
            self.evaluations as f64,
            self.outcome.bits() as f64,
            self.plastic_events as f64,
        ]);
    }

    /// The record packed in `x` (at least [`PointRecord::LEN`] numbers).
    pub fn unpack(x: &[f64]) -> Self {
        Self {
            p: Matrix3::from_column_slice(&x[0..9]),
            sigma: Matrix3::from_column_slice(&x[9..18]),
            seconds: x[18],
            evaluations: x[19] as u64,
            outcome: Outcome::from_bits(x[20] as u64),
            plastic_events: x[21] as u64,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_record_unpacks_to_itself() {
        let r = PointRecord {
            p: Matrix3::from_fn(|i, j| (3 * i + j) as f64 + 0.5),
            sigma: Matrix3::from_fn(|i, j| -((i + 2 * j) as f64) / 3.0),
            seconds: 1.25e-3,
            evaluations: 17,
            outcome: Outcome {
                relaxed: true,
                plastic: true,
                ..Outcome::default()
            },
            plastic_events: 4,
        };
        let mut out = vec![];
        r.pack(&mut out);
        PointRecord::failed(true, 9).pack(&mut out);
        assert_eq!(out.len(), 2 * PointRecord::LEN);
        assert_eq!(PointRecord::unpack(&out), r);
        let f = PointRecord::unpack(&out[PointRecord::LEN..]);
        assert!(f.outcome.failed && f.outcome.abandoned && !f.outcome.relaxed);
        assert_eq!(f.plastic_events, 9);
    }
}
