//! Plastic events: every step that dissipates energy is flagged.
//!
//! Glasses quenched here (not the shipped one) are sheared and stretched for 250 AQS steps
//! by mstz and by LAMMPS (Debian package `lammps`, installed by scripts/test.sh), from the
//! same configuration, under the smooth cutoff. Up to the first step where the two codes'
//! stresses part (they fall into different minima after some event), the steps mstz flags
//! must be the steps LAMMPS's energy balance marks as dissipative: work (trapezoidal in P)
//! less the energy gained above `relaxation.plastic_dissipation` per atom. Every
//! disagreement is listed.
//!
//! The other cutoffs are left out, where the comparison means nothing. The truncated one's
//! energy jumps by V(r_c) ≈ −0.016 ε whenever a pair crosses the cutoff, so its energy
//! balance marks those steps whatever the glass does. The shifted one's force jumps there:
//! the minimum moves by a jump whenever a pair crosses, so nearly every step is
//! irreversible, dissipating 1e-7–1e-6 ε per atom, and the two codes part within the first
//! three steps (measured on two glasses: 248 and 249 of 250 steps irreversible).
//!
//! A second, code-independent reference is reversal: a step is irreversible when relaxing
//! its end state back at the step's first F does not return to the first energy. Every
//! irreversible step must be flagged; the reversible steps flagged are counted and listed.

mod common;

use nalgebra::Matrix3;

use common::{lammps_aqs, scratch};
use mstz::atomistic::minimise::MinimiserKind;
use mstz::atomistic::{CutoffKind, LennardJones, Mixture, System};
use mstz::io::lammps_data::{format_data, read_data_file};
use mstz::rs_cell::{Library, LibrarySpec};
use mstz::stress::aqs::AqsPath;
use mstz::stress::exact::DEFAULT_PLASTIC_DISSIPATION;
use mstz::stress::{ExactService, PointState, ServiceSettings, StressService};

const STEPS: usize = 250;
const STEP: f64 = 1e-3;
/// Stresses (reduced) or energies per atom further apart than these: the codes have parted.
const PART_STRESS: f64 = 1e-7;
const PART_ENERGY: f64 = 1e-9;
/// A reversed step that misses the first energy by more than this per atom was irreversible
/// (elastic steps return to ~1e-14; the smallest events here miss it by > 1e-8).
const IRREVERSIBLE: f64 = 1e-10;

/// One relaxed state of either code.
#[derive(Debug, Clone, Copy)]
struct State {
    energy_per_atom: f64,
    sigma: Matrix3<f64>,
}

/// What mstz says of one step.
#[derive(Debug, Clone, Copy)]
struct Step {
    state: State,
    dissipation: f64,
    flagged: bool,
    by_displacement: bool,
    by_dissipation: bool,
    irreversible: bool,
}

/// Two glasses quenched fast (0.01/τ) with the given cutoff, each in LAMMPS's frame (exported
/// and read back, so both codes start from the same numbers).
fn glasses(cutoff: CutoffKind, seed: u64, dir: &std::path::Path) -> Vec<System> {
    let mut spec = LibrarySpec {
        cells: 2,
        seed,
        cutoff,
        ..Default::default()
    };
    spec.protocol.quench_rate = 0.01;
    let lib = Library::build(&spec, false).expect("test glasses quench");
    lib.cells
        .iter()
        .enumerate()
        .map(|(k, cell)| {
            let path = dir.join(format!("glass{k}.data"));
            std::fs::write(&path, format_data(&cell.system(), "test glass", 2).text).unwrap();
            read_data_file(&path, 2).expect("exported glass reads back")
        })
        .collect()
}

/// mstz's AQS path, each step also reversed on a copy.
fn run_mstz(pot: &LennardJones, system: &System, path: AqsPath) -> Vec<Step> {
    let mut settings = ServiceSettings {
        minimiser: MinimiserKind::Newton,
        max_increment: 0.0,
        ..Default::default()
    };
    settings.minimise.ftol = 1e-10;
    settings.minimise.max_iterations = 20_000;
    settings.minimise.max_evaluations = 50_000;
    let service = ExactService::new(pot.clone(), settings);
    let mut state = PointState::from_system(0, 0, system);
    let mut steps = Vec::with_capacity(STEPS + 1);
    let mut last: Option<(Matrix3<f64>, f64)> = None;
    for i in 0..=STEPS {
        let f = path.deformation(i as f64 * STEP);
        let r = service.evaluate(&mut state, &f).expect("mstz relaxes");
        let irreversible = last.is_some_and(|(f0, e0)| {
            let mut back = state.clone();
            let b = service.evaluate(&mut back, &f0).expect("reversal relaxes");
            (b.energy_per_atom - e0).abs() > IRREVERSIBLE
        });
        steps.push(Step {
            state: State {
                energy_per_atom: r.energy_per_atom,
                sigma: r.sigma,
            },
            dissipation: r.dissipation_per_atom,
            flagged: r.plastic_event,
            by_displacement: r.events.displacement,
            by_dissipation: r.events.dissipation,
            irreversible,
        });
        last = Some((f, r.energy_per_atom));
    }
    steps
}

/// Work along step i (trapezoidal in P = Jσ F⁻ᵀ) less the energy gained, per atom.
fn dissipation(states: &[State], i: usize, path: AqsPath, v0_per_atom: f64) -> f64 {
    let pk1 = |k: usize| {
        let f = path.deformation(k as f64 * STEP);
        f.determinant() * states[k].sigma * f.try_inverse().unwrap().transpose()
    };
    let df = path.deformation(i as f64 * STEP) - path.deformation((i - 1) as f64 * STEP);
    let work = 0.5 * (pk1(i - 1) + pk1(i)).dot(&df) * v0_per_atom;
    work - (states[i].energy_per_atom - states[i - 1].energy_per_atom)
}

/// What one path found, for the closing table.
#[derive(Default)]
struct Tally {
    compared: usize,
    dissipative: usize,
    disagreements: Vec<String>,
    irreversible: usize,
    missed_irreversible: Vec<String>,
    reversible_flagged: Vec<String>,
    flagged: usize,
}

fn compare(
    name: &str,
    pot: &LennardJones,
    system: &System,
    path: AqsPath,
    dir: &std::path::Path,
) -> Tally {
    let ours = run_mstz(pot, system, path);
    let strains: Vec<f64> = (0..=STEPS).map(|i| i as f64 * STEP).collect();
    let theirs: Vec<State> = lammps_aqs(system, pot, path, &strains, dir)
        .into_iter()
        .map(|(energy_per_atom, sigma)| State {
            energy_per_atom,
            sigma,
        })
        .collect();
    let v0 = system.cell.volume() / system.len() as f64;
    let parted = (0..=STEPS)
        .find(|&i| {
            let (a, b) = (ours[i].state, theirs[i]);
            (a.sigma - b.sigma).abs().max() > PART_STRESS
                || (a.energy_per_atom - b.energy_per_atom).abs() > PART_ENERGY
        })
        .unwrap_or(STEPS + 1);
    let mut t = Tally::default();
    let mut worst = 0.0f64;
    for (i, s) in ours.iter().enumerate().take(parted).skip(1) {
        let d = dissipation(&theirs, i, path, v0);
        worst = worst.max((d - s.dissipation).abs());
        let dissipative = d > DEFAULT_PLASTIC_DISSIPATION;
        t.compared += 1;
        t.dissipative += usize::from(dissipative);
        if dissipative != s.flagged || dissipative != s.by_dissipation {
            t.disagreements.push(format!(
                "{name} step {i}: LAMMPS dissipates {d:.3e}/atom, mstz {:.3e}; mstz flags it {} \
                 (displacement {}, dissipation {}); reversal: {}",
                s.dissipation,
                s.flagged,
                s.by_displacement,
                s.by_dissipation,
                if s.irreversible {
                    "irreversible"
                } else {
                    "reversible"
                }
            ));
        }
    }
    for (i, s) in ours.iter().enumerate().skip(1) {
        t.flagged += usize::from(s.flagged);
        t.irreversible += usize::from(s.irreversible);
        let line = format!(
            "{name} step {i}: dissipation {:.3e}/atom, displacement {}",
            s.dissipation, s.by_displacement
        );
        if s.irreversible && !s.flagged {
            t.missed_irreversible.push(line);
        } else if s.flagged && !s.irreversible {
            t.reversible_flagged.push(line);
        }
    }
    println!(
        "{name}: codes agree to step {}; {} dissipative steps in {} compared; largest \
         difference of the two dissipations {worst:.1e}/atom; mstz flags {} of 250 steps, {} \
         irreversible by reversal",
        parted - 1,
        t.dissipative,
        t.compared,
        t.flagged,
        t.irreversible
    );
    assert!(
        worst < 1e-9,
        "{name}: the energy balances of mstz and LAMMPS differ by {worst:e}/atom before they part"
    );
    t
}

#[test]
fn flagged_steps_are_the_dissipative_steps_of_lammps_and_every_irreversible_step() {
    let dir = scratch("events");
    let mut total = Tally::default();
    let cutoff = CutoffKind::Smooth;
    let pot = LennardJones::new(Mixture::kob_andersen(), cutoff);
    let glasses = glasses(cutoff, 9101, &dir);
    // the four comparisons side by side (each mstz run and LAMMPS run is serial)
    let tallies: Vec<Tally> = std::thread::scope(|scope| {
        let jobs: Vec<_> = glasses
            .iter()
            .enumerate()
            .flat_map(|(k, system)| {
                [AqsPath::ShearXz, AqsPath::UniaxialX].map(|path| (k, system, path))
            })
            .map(|(k, system, path)| {
                let (pot, dir) = (&pot, &dir);
                scope.spawn(move || {
                    let name = format!("glass {k} {path:?}");
                    let sub = dir.join(format!("glass{k}-{path:?}"));
                    std::fs::create_dir_all(&sub).unwrap();
                    compare(&name, pot, system, path, &sub)
                })
            })
            .collect();
        jobs.into_iter()
            .map(|j| j.join().expect("comparison"))
            .collect()
    });
    {
        for t in tallies {
            total.compared += t.compared;
            total.dissipative += t.dissipative;
            total.flagged += t.flagged;
            total.irreversible += t.irreversible;
            total.disagreements.extend(t.disagreements);
            total.missed_irreversible.extend(t.missed_irreversible);
            total.reversible_flagged.extend(t.reversible_flagged);
        }
    }
    println!(
        "disagreements with LAMMPS's energy balance ({}):\n  {}",
        total.disagreements.len(),
        total.disagreements.join("\n  ")
    );
    println!(
        "reversible steps flagged ({} of {} flagged):\n  {}",
        total.reversible_flagged.len(),
        total.flagged,
        total.reversible_flagged.join("\n  ")
    );
    assert!(
        total.dissipative >= 5,
        "too few dissipative steps before the codes part to test anything ({} in {} steps)",
        total.dissipative,
        total.compared
    );
    assert!(
        total.disagreements.is_empty(),
        "mstz's flags differ from LAMMPS's energy balance:\n  {}",
        total.disagreements.join("\n  ")
    );
    assert!(
        total.missed_irreversible.is_empty(),
        "irreversible steps not flagged:\n  {}",
        total.missed_irreversible.join("\n  ")
    );
    // false alarms cost an exact relaxation in a cached run, not a wrong answer; they stay rare
    assert!(
        total.reversible_flagged.len() * 10 <= total.flagged,
        "{} of {} flagged steps are reversible",
        total.reversible_flagged.len(),
        total.flagged
    );
}

/// The survey behind docs/model.md's figures (not part of the suite: about a minute):
/// `cargo test --release --test events -- --ignored --nocapture`. Six glasses, shear and
/// uniaxial, 250 steps: how many irreversible steps each criterion finds, and the false
/// alarms.
#[test]
#[ignore]
fn survey_of_the_event_criteria_against_reversal() {
    let dir = scratch("events-survey");
    let pot = LennardJones::new(Mixture::kob_andersen(), CutoffKind::Smooth);
    let mut spec = LibrarySpec {
        cells: 6,
        seed: 77,
        ..Default::default()
    };
    spec.protocol.quench_rate = 0.01;
    let lib = Library::build(&spec, false).expect("survey glasses quench");
    let (mut steps, mut irreversible, mut by_disp, mut by_diss, mut both) = (0, 0, 0, 0, 0);
    let (mut false_disp, mut false_diss, mut missed) = (0, 0, 0);
    let mut smallest_event = f64::INFINITY;
    let mut largest_elastic = f64::NEG_INFINITY;
    for cell in &lib.cells {
        let path = dir.join("glass.data");
        std::fs::write(&path, format_data(&cell.system(), "survey glass", 2).text).unwrap();
        let system = read_data_file(&path, 2).unwrap();
        for aqs in [AqsPath::ShearXz, AqsPath::UniaxialX] {
            for s in run_mstz(&pot, &system, aqs).iter().skip(1) {
                steps += 1;
                irreversible += usize::from(s.irreversible);
                if s.irreversible {
                    by_disp += usize::from(s.by_displacement);
                    by_diss += usize::from(s.by_dissipation);
                    both += usize::from(s.by_displacement && s.by_dissipation);
                    missed += usize::from(!s.flagged);
                    smallest_event = smallest_event.min(s.dissipation);
                } else {
                    false_disp += usize::from(s.by_displacement);
                    false_diss += usize::from(s.by_dissipation);
                    largest_elastic = largest_elastic.max(s.dissipation);
                }
            }
        }
    }
    println!(
        "{steps} steps, {irreversible} irreversible: displacement finds {by_disp}, dissipation \
         {by_diss}, both {both}, neither {missed}; false alarms: displacement {false_disp}, \
         dissipation {false_diss}; smallest irreversible dissipation {smallest_event:.2e}, \
         largest reversible {largest_elastic:.2e} per atom"
    );
}
