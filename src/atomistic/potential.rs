//! Lennard-Jones binary mixtures and their cutoff treatments.
//!
//! A [`PairPotential`] is a pure, `Send + Sync` function of the squared pair distance and
//! the pair's type index: it returns the pair energy `V(r)` and `fpair = -V'(r)/r`, the
//! factor LAMMPS calls `fpair` (force on atom *i* from *j* is `fpair · (r_i − r_j)`).
//! Everything is in reduced LJ units (length sigma_AA, energy eps_AA).
//!
//! To add a potential, implement [`PairPotential`]; the energy/force/virial kernel in
//! [`crate::atomistic::system`] is generic over it, so there is no dynamic dispatch in the
//! pair loop.

use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::error::base::ConfigError;

/// Global cutoff printed in the paper (section 5.1), in sigma_AA.
pub const PAPER_CUTOFF: f64 = 2.245;

/// A pair potential `V(r)` with a finite cutoff.
pub trait PairPotential: Send + Sync {
    /// Number of atom types (types are `0..ntypes`).
    fn ntypes(&self) -> usize;
    /// Largest cutoff over all type pairs (reduced length).
    fn cutoff(&self) -> f64;
    /// Index of the (unordered) pair of types `ti`, `tj`, for [`Self::energy_fpair`].
    fn pair_index(&self, ti: usize, tj: usize) -> usize;
    /// Energy `V(r)` and `fpair = −V'(r)/r` for squared distance `r_sq`; zero beyond the cutoff.
    fn energy_fpair(&self, pair: usize, r_sq: f64) -> (f64, f64);
    /// Second derivative `V''(r)` inside the cutoff (zero beyond it); used by the Hessian
    /// and the elastic tangent.
    fn second_derivative(&self, pair: usize, r_sq: f64) -> f64;
    /// [`Self::energy_fpair`] of many pairs at once: `(e[k], f[k])` for `(pairs[k],
    /// r_sq[k])`. An implementation may vectorise it; it must give bitwise the one-pair
    /// results.
    #[inline(always)]
    fn energy_fpair_many(&self, pairs: &[u8], r_sq: &[f64], e: &mut [f64], f: &mut [f64]) {
        for (((&p, &r2), ek), fk) in pairs.iter().zip(r_sq).zip(e).zip(f) {
            (*ek, *fk) = self.energy_fpair(p as usize, r2);
        }
    }
}

/// How the potential is cut at `r_c`; each matches a LAMMPS pair style.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum CutoffKind {
    /// Force-shifted: energy and force vanish at `r_c` (LAMMPS `lj/smooth/linear`). Default,
    /// because minimisers need a continuous force.
    #[default]
    Smooth,
    /// Truncated and energy-shifted (LAMMPS `lj/cut` with `pair_modify shift yes`).
    Shifted,
    /// Plainly truncated (LAMMPS `lj/cut`).
    Truncated,
}

impl CutoffKind {
    /// Parse the command-line / config spelling.
    pub fn parse(name: &str) -> Result<Self, ConfigError> {
        match name {
            "smooth" => Ok(Self::Smooth),
            "shifted" => Ok(Self::Shifted),
            "truncated" => Ok(Self::Truncated),
            other => Err(ConfigError::UnknownName {
                what: "cutoff treatment",
                found: other.to_string(),
                expected: "smooth, shifted, truncated",
            }),
        }
    }

    /// The command-line spelling.
    pub fn name(self) -> &'static str {
        match self {
            Self::Smooth => "smooth",
            Self::Shifted => "shifted",
            Self::Truncated => "truncated",
        }
    }
}

/// Lennard-Jones parameters of a two-type mixture (A = type 0, B = type 1), reduced units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mixture {
    /// Name shown in reports (`kob-andersen`, `paper-literal`, or a config's own).
    pub name: String,
    pub eps_aa: f64,
    pub eps_ab: f64,
    pub eps_bb: f64,
    pub sigma_aa: f64,
    pub sigma_ab: f64,
    pub sigma_bb: f64,
    /// Fraction of B atoms (0.2 for 80:20).
    #[serde(default = "default_fraction_b")]
    pub fraction_b: f64,
    /// Global cutoff for all pairs (reduced length).
    #[serde(default = "default_cutoff")]
    pub cutoff: f64,
}

fn default_fraction_b() -> f64 {
    0.2
}
fn default_cutoff() -> f64 {
    PAPER_CUTOFF
}

/// The largest cutoff a mixture may have, in its largest sigma.
pub const MAX_CUTOFF_SIGMAS: f64 = 10.0;

impl Mixture {
    /// The standard Kob–Andersen mixture (eps_AB = 1.5, eps_BB = 0.5, sig_AB = 0.8,
    /// sig_BB = 0.88); the paper's table swaps AB and BB, which we read as a typo.
    pub fn kob_andersen() -> Self {
        Self {
            name: "kob-andersen".into(),
            eps_aa: 1.0,
            eps_ab: 1.5,
            eps_bb: 0.5,
            sigma_aa: 1.0,
            sigma_ab: 0.8,
            sigma_bb: 0.88,
            fraction_b: 0.2,
            cutoff: PAPER_CUTOFF,
        }
    }

    /// The parameters exactly as printed in the paper (section 5.1): eps_BB = 1.5,
    /// eps_AB = 0.5, sig_BB = 0.8, sig_AB = 0.88. This mixture tends to demix.
    pub fn paper_literal() -> Self {
        Self {
            name: "paper-literal".into(),
            eps_ab: 0.5,
            eps_bb: 1.5,
            sigma_ab: 0.88,
            sigma_bb: 0.8,
            ..Self::kob_andersen()
        }
    }

    /// A preset name or the path of a TOML file holding a `Mixture`.
    pub fn from_name_or_file(spec: &str) -> Result<Self, ConfigError> {
        match spec {
            "kob-andersen" | "ka" => Ok(Self::kob_andersen()),
            "paper-literal" => Ok(Self::paper_literal()),
            path if Path::new(path).exists() => Self::from_toml_file(Path::new(path)),
            other => Err(ConfigError::UnknownName {
                what: "mixture",
                found: other.to_string(),
                expected: "kob-andersen, paper-literal, or the path of a TOML file",
            }),
        }
    }

    /// Read a mixture from a TOML file (fields as in [`Mixture`]).
    pub fn from_toml_file(path: &Path) -> Result<Self, ConfigError> {
        let mut m: Mixture = crate::error::base::read_toml(path)?;
        if m.name.is_empty() {
            m.name = path.display().to_string();
        }
        m.validate().map_err(|e| ConfigError::Invalid {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Ok(m)
    }

    /// Check every parameter is finite and positive, naming it.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let fields = [
            ("eps_aa", self.eps_aa),
            ("eps_ab", self.eps_ab),
            ("eps_bb", self.eps_bb),
            ("sigma_aa", self.sigma_aa),
            ("sigma_ab", self.sigma_ab),
            ("sigma_bb", self.sigma_bb),
            ("cutoff", self.cutoff),
        ];
        for (name, v) in fields {
            if !(v.is_finite() && v > 0.0) {
                return Err(ConfigError::value(
                    name,
                    format!("must be finite and > 0, found {v}"),
                ));
            }
        }
        // The cutoff sizes the neighbour lists: at glass density (about 1.2) a cutoff of c
        // sigma gives about 5 c^3 neighbours per atom, so 10 sigma is thousands already.
        let sigma = self.sigma_aa.max(self.sigma_ab).max(self.sigma_bb);
        if self.cutoff > MAX_CUTOFF_SIGMAS * sigma {
            return Err(ConfigError::value(
                "cutoff",
                format!(
                    "{} is over {MAX_CUTOFF_SIGMAS} times the largest sigma ({sigma}): about {:.0e} neighbours per atom at glass density",
                    self.cutoff,
                    5.0 * (self.cutoff / sigma).powi(3)
                ),
            ));
        }
        if !(0.0..=1.0).contains(&self.fraction_b) {
            return Err(ConfigError::value(
                "fraction_b",
                format!("must be in [0, 1], found {}", self.fraction_b),
            ));
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
struct PairCoefficients {
    /// 4 eps sigma^12
    c12: f64,
    /// 4 eps sigma^6
    c6: f64,
    /// Energy shift subtracted inside the cutoff.
    e_shift: f64,
    /// V'(r_c), used by the force-shifted form.
    dv_cut: f64,
}

/// A Lennard-Jones mixture with one global cutoff and a cutoff treatment.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LennardJones {
    mixture: Mixture,
    kind: CutoffKind,
    cutoff: f64,
    cutoff_sq: f64,
    coeffs: [PairCoefficients; 3],
}

impl LennardJones {
    /// Build the tabulated pair coefficients for `mixture` cut with `kind`.
    pub fn new(mixture: Mixture, kind: CutoffKind) -> Self {
        let rc = mixture.cutoff;
        let make = |eps: f64, sig: f64| {
            let s6 = sig.powi(6);
            let c12 = 4.0 * eps * s6 * s6;
            let c6 = 4.0 * eps * s6;
            let ir6 = rc.powi(-6);
            let v_rc = ir6 * (c12 * ir6 - c6);
            let dv_rc = -ir6 * (12.0 * c12 * ir6 - 6.0 * c6) / rc;
            let (e_shift, dv_cut) = match kind {
                CutoffKind::Smooth => (v_rc, dv_rc),
                CutoffKind::Shifted => (v_rc, 0.0),
                CutoffKind::Truncated => (0.0, 0.0),
            };
            PairCoefficients {
                c12,
                c6,
                e_shift,
                dv_cut,
            }
        };
        let coeffs = [
            make(mixture.eps_aa, mixture.sigma_aa),
            make(mixture.eps_ab, mixture.sigma_ab),
            make(mixture.eps_bb, mixture.sigma_bb),
        ];
        Self {
            cutoff: rc,
            cutoff_sq: rc * rc,
            mixture,
            kind,
            coeffs,
        }
    }

    /// The default model: Kob–Andersen, force-shifted at 2.245.
    pub fn kob_andersen_smooth() -> Self {
        Self::new(Mixture::kob_andersen(), CutoffKind::Smooth)
    }

    pub fn mixture(&self) -> &Mixture {
        &self.mixture
    }

    pub fn cutoff_kind(&self) -> CutoffKind {
        self.kind
    }
}

impl PairPotential for LennardJones {
    fn ntypes(&self) -> usize {
        2
    }

    fn cutoff(&self) -> f64 {
        self.cutoff
    }

    #[inline(always)]
    fn pair_index(&self, ti: usize, tj: usize) -> usize {
        ti + tj
    }

    #[inline(always)]
    fn energy_fpair(&self, pair: usize, r_sq: f64) -> (f64, f64) {
        if r_sq >= self.cutoff_sq {
            return (0.0, 0.0);
        }
        let c = &self.coeffs[pair];
        let ir2 = 1.0 / r_sq;
        let ir6 = ir2 * ir2 * ir2;
        let lj = ir6 * (c.c12 * ir6 - c.c6);
        let mut fpair = ir6 * (12.0 * c.c12 * ir6 - 6.0 * c.c6) * ir2;
        let mut e = lj - c.e_shift;
        if self.kind == CutoffKind::Smooth {
            let r = r_sq.sqrt();
            e -= (r - self.cutoff) * c.dv_cut;
            fpair += c.dv_cut * r * ir2; // dv_cut / r without a second division
        }
        (e, fpair)
    }

    /// The one-pair arithmetic in the same order, with the coefficients picked by selects
    /// instead of an indexed load, so that the loop vectorises (divisions and square roots
    /// several pairs at a time).
    #[inline(always)]
    fn energy_fpair_many(&self, pairs: &[u8], r_sq: &[f64], e: &mut [f64], f: &mut [f64]) {
        let [a, b, c] = self.coeffs;
        let pick = |p: u8, x: f64, y: f64, z: f64| {
            if p == 0 {
                x
            } else if p == 1 {
                y
            } else {
                z
            }
        };
        let (rc, rc_sq) = (self.cutoff, self.cutoff_sq);
        let smooth = self.kind == CutoffKind::Smooth;
        let n = r_sq.len();
        let (pairs, e, f) = (&pairs[..n], &mut e[..n], &mut f[..n]);
        for k in 0..n {
            let (p, r2) = (pairs[k], r_sq[k]);
            let c12 = pick(p, a.c12, b.c12, c.c12);
            let c6 = pick(p, a.c6, b.c6, c.c6);
            let e_shift = pick(p, a.e_shift, b.e_shift, c.e_shift);
            let dv_cut = pick(p, a.dv_cut, b.dv_cut, c.dv_cut);
            let ir2 = 1.0 / r2;
            let ir6 = ir2 * ir2 * ir2;
            let lj = ir6 * (c12 * ir6 - c6);
            let mut fpair = ir6 * (12.0 * c12 * ir6 - 6.0 * c6) * ir2;
            let mut en = lj - e_shift;
            if smooth {
                let r = r2.sqrt();
                en -= (r - rc) * dv_cut;
                fpair += dv_cut * r * ir2;
            }
            let inside = r2 < rc_sq;
            e[k] = if inside { en } else { 0.0 };
            f[k] = if inside { fpair } else { 0.0 };
        }
    }

    #[inline]
    fn second_derivative(&self, pair: usize, r_sq: f64) -> f64 {
        if r_sq >= self.cutoff_sq {
            return 0.0;
        }
        // All three treatments differ from plain LJ by terms at most linear in r.
        let c = &self.coeffs[pair];
        let ir2 = 1.0 / r_sq;
        let ir6 = ir2 * ir2 * ir2;
        ir6 * ir2 * (156.0 * c.c12 * ir6 - 42.0 * c.c6)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The batched form is the one-pair form, bit for bit, for every cutoff treatment and
    /// pair type, at and beyond the cutoff too.
    #[test]
    fn batched_pairs_are_bitwise_the_single_ones() {
        for kind in [
            CutoffKind::Smooth,
            CutoffKind::Shifted,
            CutoffKind::Truncated,
        ] {
            let lj = LennardJones::new(Mixture::kob_andersen(), kind);
            let rc = lj.cutoff();
            let (pairs, r_sq): (Vec<u8>, Vec<f64>) = (0..300)
                .map(|k| {
                    (
                        (k % 3) as u8,
                        (0.7 + (rc + 0.2 - 0.7) * k as f64 / 299.0).powi(2),
                    )
                })
                .chain([(1, rc * rc), (2, rc * rc * (1.0 - 1e-15))])
                .unzip();
            let mut e = vec![f64::NAN; r_sq.len()];
            let mut f = vec![f64::NAN; r_sq.len()];
            lj.energy_fpair_many(&pairs, &r_sq, &mut e, &mut f);
            for k in 0..r_sq.len() {
                let (e1, f1) = lj.energy_fpair(pairs[k] as usize, r_sq[k]);
                assert_eq!(e[k].to_bits(), e1.to_bits(), "{kind:?} pair {k}: energy");
                assert_eq!(f[k].to_bits(), f1.to_bits(), "{kind:?} pair {k}: fpair");
            }
        }
    }

    #[test]
    fn fpair_is_minus_derivative_over_r() {
        for kind in [
            CutoffKind::Smooth,
            CutoffKind::Shifted,
            CutoffKind::Truncated,
        ] {
            let lj = LennardJones::new(Mixture::kob_andersen(), kind);
            for pair in 0..3 {
                for &r in &[0.8, 0.95, 1.1, 1.5, 2.0, 2.2] {
                    let h = 1e-6;
                    let (ep, _) = lj.energy_fpair(pair, (r + h) * (r + h));
                    let (em, _) = lj.energy_fpair(pair, (r - h) * (r - h));
                    let (_, fpair) = lj.energy_fpair(pair, r * r);
                    let fd = -(ep - em) / (2.0 * h) / r;
                    assert!(
                        (fd - fpair).abs() < 1e-6 * fpair.abs().max(1.0),
                        "{kind:?} pair {pair} r {r}: fd {fd} vs {fpair}"
                    );
                }
            }
        }
    }

    #[test]
    fn second_derivative_matches_finite_difference() {
        let lj = LennardJones::kob_andersen_smooth();
        for pair in 0..3 {
            for &r in &[0.85, 1.0, 1.3, 2.0] {
                let h = 1e-5;
                let dv = |x: f64| -lj.energy_fpair(pair, x * x).1 * x;
                let fd = (dv(r + h) - dv(r - h)) / (2.0 * h);
                let an = lj.second_derivative(pair, r * r);
                assert!(
                    (fd - an).abs() < 1e-5 * an.abs().max(1.0),
                    "{pair} {r}: {fd} {an}"
                );
            }
        }
    }

    #[test]
    fn smooth_vanishes_at_cutoff() {
        let lj = LennardJones::kob_andersen_smooth();
        let rc = PAPER_CUTOFF * (1.0 - 1e-12);
        for pair in 0..3 {
            let (e, f) = lj.energy_fpair(pair, rc * rc);
            assert!(e.abs() < 1e-12 && f.abs() < 1e-10, "pair {pair}: {e} {f}");
        }
        assert_eq!(lj.energy_fpair(0, PAPER_CUTOFF.powi(2)), (0.0, 0.0));
    }

    #[test]
    fn minimum_of_aa_at_two_to_the_sixth() {
        let lj = LennardJones::new(Mixture::kob_andersen(), CutoffKind::Truncated);
        let rmin = 2f64.powf(1.0 / 6.0);
        let (e, f) = lj.energy_fpair(0, rmin * rmin);
        assert!((e + 1.0).abs() < 1e-12);
        assert!(f.abs() < 1e-12);
    }
}
