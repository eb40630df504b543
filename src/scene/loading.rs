//! Loading programs: a sequence of legs driven at a constant nominal strain rate.
//!
//! A leg moves the loaded face toward a nominal strain target, unloads until the nominal
//! stress crosses a value, or holds still for a time. The program is repeated `repeat` times.
//! The driver asks [`Program::velocity_factor`] for the sign of the drive (+1, −1 or 0) before
//! each step and reports the measured strain and stress after it with [`Program::advance`].

use crate::error::base::ConfigError;
use serde::{Deserialize, Serialize};

/// One leg of a loading program.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Leg {
    /// Move until the nominal strain reaches this value.
    Strain { strain: f64 },
    /// Move so the nominal stress approaches this value (MPa) until it crosses it.
    Stress { stress_mpa: f64 },
    /// Stand still for this long (s).
    Hold { hold_seconds: f64 },
}

impl Leg {
    pub fn describe(&self) -> String {
        match self {
            Leg::Strain { strain } => format!("to strain {strain}"),
            Leg::Stress { stress_mpa } => format!("until stress {stress_mpa} MPa"),
            Leg::Hold { hold_seconds } => format!("hold {hold_seconds:e} s"),
        }
    }
}

/// Where a program is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Program {
    legs: Vec<Leg>,
    repeat: usize,
    /// Index of the current leg over all repeats.
    position: usize,
    /// Direction of the current leg (+1, −1 or 0), fixed when the leg starts.
    direction: f64,
    /// Time spent in the current hold.
    held: f64,
    started: bool,
}

/// The most repeats of a loading program (`loading.repeat`).
pub const MAX_REPEAT: usize = 1_000_000_000;

impl Program {
    /// A program; 1 ≤ `repeat` ≤ [`MAX_REPEAT`]. Validates every leg.
    pub fn new(legs: Vec<Leg>, repeat: usize) -> Result<Self, ConfigError> {
        if legs.is_empty() {
            return Err(ConfigError::value(
                "loading.program",
                "no legs; give at least one",
            ));
        }
        if repeat == 0 || repeat > MAX_REPEAT {
            return Err(ConfigError::value(
                "loading.repeat",
                format!("must be between 1 and {MAX_REPEAT}, found {repeat}"),
            ));
        }
        for (i, leg) in legs.iter().enumerate() {
            let (name, v) = match leg {
                Leg::Strain { strain } => ("strain", *strain),
                Leg::Stress { stress_mpa } => ("stress_mpa", *stress_mpa),
                Leg::Hold { hold_seconds } => ("hold_seconds", *hold_seconds),
            };
            if !v.is_finite() || (matches!(leg, Leg::Hold { .. }) && !(v > 0.0)) {
                let positive = if name == "hold_seconds" {
                    " and > 0"
                } else {
                    ""
                };
                return Err(ConfigError::value(
                    format!("loading.program[{i}].{name}"),
                    format!("must be finite{positive}, found {v}"),
                ));
            }
        }
        Ok(Self {
            legs,
            repeat,
            position: 0,
            direction: 0.0,
            held: 0.0,
            started: false,
        })
    }

    pub fn finished(&self) -> bool {
        self.position >= self.legs.len() * self.repeat
    }

    pub fn current(&self) -> Option<Leg> {
        (!self.finished()).then(|| self.legs[self.position % self.legs.len()])
    }

    /// Whether the current leg is the program's last (no leg follows it in any repeat).
    pub fn on_last_leg(&self) -> bool {
        self.position + 1 == self.legs.len() * self.repeat
    }

    /// Index of the current leg over all repeats.
    pub fn position(&self) -> usize {
        self.position
    }

    /// Sign of the drive for the next step, given the present strain and stress. Legs that
    /// are already satisfied are skipped.
    pub fn velocity_factor(&mut self, strain: f64, stress_mpa: f64) -> f64 {
        while let Some(leg) = self.current() {
            if !self.started {
                self.direction = match leg {
                    Leg::Strain { strain: target } => (target - strain).signum(),
                    Leg::Stress { stress_mpa: target } => -(stress_mpa - target).signum(),
                    Leg::Hold { .. } => 0.0,
                };
                self.held = 0.0;
                self.started = true;
                let trivial = match leg {
                    Leg::Strain { strain: target } => target == strain,
                    Leg::Stress { stress_mpa: target } => target == stress_mpa,
                    Leg::Hold { .. } => false,
                };
                if trivial {
                    self.next_leg();
                    continue;
                }
            }
            return self.direction;
        }
        0.0
    }

    /// Reports the state after a step of length `dt`; moves to the next leg when the current
    /// one is done. Returns true when a leg ended.
    pub fn advance(&mut self, strain: f64, stress_mpa: f64, dt: f64) -> bool {
        let Some(leg) = self.current() else {
            return false;
        };
        let done = match leg {
            Leg::Strain { strain: target } => self.direction * (strain - target) >= 0.0,
            Leg::Stress { stress_mpa: target } => self.direction * (stress_mpa - target) >= 0.0,
            Leg::Hold { hold_seconds } => {
                self.held += dt;
                self.held >= hold_seconds * (1.0 - 1e-12)
            }
        };
        if done {
            self.next_leg();
        }
        done
    }

    fn next_leg(&mut self) {
        self.position += 1;
        self.started = false;
    }

    /// Total strain distance of the strain legs (for a progress estimate), starting from 0.
    /// Its cost does not depend on `repeat`: every repeat after the first starts where the
    /// first ended (a strain leg fixes the strain whatever came before it, and a program of
    /// stress and hold legs only never leaves 0).
    pub fn strain_path_length(&self) -> f64 {
        let pass = |mut at: f64| {
            let mut total = 0.0;
            for leg in &self.legs {
                match leg {
                    Leg::Strain { strain } => {
                        total += (strain - at).abs();
                        at = *strain;
                    }
                    Leg::Stress { .. } => {
                        // Unloading to a stress: assume it returns about half way.
                        total += 0.5 * at.abs();
                        at *= 0.5;
                    }
                    Leg::Hold { .. } => {}
                }
            }
            (total, at)
        };
        let (first, end) = pass(0.0);
        let (again, _) = pass(end);
        first + (self.repeat - 1) as f64 * again
    }

    /// Total hold time (s).
    /// Legs that move the grips (strain and stress targets), over all repeats: each one
    /// spends about one ramp time more than at full speed (half speeding up, half slowing
    /// down onto its target).
    pub fn moving_legs(&self) -> usize {
        self.repeat
            * self
                .legs
                .iter()
                .filter(|l| !matches!(l, Leg::Hold { .. }))
                .count()
    }

    pub fn hold_time(&self) -> f64 {
        self.repeat as f64
            * self
                .legs
                .iter()
                .map(|l| match l {
                    Leg::Hold { hold_seconds } => *hold_seconds,
                    _ => 0.0,
                })
                .sum::<f64>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The path length of `repeat` repeats, walked repeat by repeat.
    fn walked(legs: &[Leg], repeat: usize) -> f64 {
        let (mut at, mut total) = (0.0f64, 0.0);
        for _ in 0..repeat {
            for leg in legs {
                match leg {
                    Leg::Strain { strain } => {
                        total += (strain - at).abs();
                        at = *strain;
                    }
                    Leg::Stress { .. } => {
                        total += 0.5 * at.abs();
                        at *= 0.5;
                    }
                    Leg::Hold { .. } => {}
                }
            }
        }
        total
    }

    #[test]
    fn the_path_length_costs_the_same_for_any_repeat_count() {
        let programs = [
            vec![
                Leg::Strain { strain: 0.08 },
                Leg::Stress { stress_mpa: 0.0 },
                Leg::Strain { strain: -0.04 },
                Leg::Stress { stress_mpa: 0.0 },
            ],
            vec![Leg::Strain { strain: 0.1 }, Leg::Strain { strain: -0.1 }],
            vec![
                Leg::Stress { stress_mpa: 0.0 },
                Leg::Hold { hold_seconds: 1.0 },
            ],
        ];
        for legs in programs {
            for repeat in [1, 2, 3, 7] {
                let p = Program::new(legs.clone(), repeat).unwrap();
                let (a, b) = (p.strain_path_length(), walked(&legs, repeat));
                assert!(
                    (a - b).abs() <= 1e-12 * b.max(1.0),
                    "{legs:?} x{repeat}: {a} {b}"
                );
            }
            // the largest repeat count allowed: no walk through it
            let p = Program::new(legs.clone(), MAX_REPEAT).unwrap();
            assert!(p.strain_path_length().is_finite());
        }
        let e = Program::new(vec![Leg::Strain { strain: 0.1 }], MAX_REPEAT + 1).unwrap_err();
        assert!(e.to_string().contains("loading.repeat"), "{e}");
    }

    #[test]
    fn load_unload_cycle() {
        let legs = vec![
            Leg::Strain { strain: 0.02 },
            Leg::Stress { stress_mpa: 0.0 },
            Leg::Hold { hold_seconds: 2.0 },
        ];
        let mut p = Program::new(legs, 2).unwrap();
        // A linear material, stress = 100·strain, one unit of strain per 0.01.
        let (mut e, dt) = (0.0, 1.0);
        let mut steps = 0;
        let mut path = Vec::new();
        while !p.finished() && steps < 1000 {
            let s = 100.0 * (e - 0.005f64).max(0.0); // residual strain 0.005
            let dir = p.velocity_factor(e, s);
            e += 0.001 * dir;
            let s = 100.0 * (e - 0.005f64).max(0.0);
            p.advance(e, s, dt);
            path.push(e);
            steps += 1;
        }
        assert!(p.finished());
        let max = path.iter().cloned().fold(f64::MIN, f64::max);
        assert!((max - 0.02).abs() < 1e-9, "{max}");
        // Unloading stops where the stress reaches zero: at the residual strain.
        assert!(
            (path.last().unwrap() - 0.005).abs() < 1.5e-3,
            "{:?}",
            path.last()
        );
    }

    #[test]
    fn rejects_bad_programs() {
        assert!(Program::new(vec![], 1).is_err());
        assert!(Program::new(vec![Leg::Strain { strain: f64::NAN }], 1).is_err());
        assert!(Program::new(vec![Leg::Hold { hold_seconds: -1.0 }], 1).is_err());
        assert!(Program::new(vec![Leg::Strain { strain: 0.1 }], 0).is_err());
    }
}
