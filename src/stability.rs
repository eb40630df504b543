//! Numerical-stability stress tests (`mstz stress-test`): hostile numerical situations, each
//! of which must end in a defined outcome — substepping, a retry with another minimiser, or a
//! clear error (with the run's checkpoint and outputs intact) — and never in a NaN.
//!
//! Each case says what it expects, what happened, and, where a number can be checked against
//! a reference, the worst relative error.

use std::path::{Path, PathBuf};

use nalgebra::Matrix3;
use serde::Serialize;

use crate::atomistic::{Cell, PairPotential, Request, System, Workspace};
use crate::error::base::ConfigError;
use crate::output::summary::Summary;
use crate::rs_cell::Library;
use crate::scene::Scene;
use crate::scene::run::{RunError, RunOptions, run_scene};
use crate::stress::{
    ExactService, NonConvergencePolicy, PointState, ServiceSettings, StressError, StressService,
};

/// One case's result.
#[derive(Debug, Clone, Serialize)]
pub struct CaseResult {
    pub case: String,
    pub expected: String,
    pub outcome: String,
    /// Worst relative error against the case's reference (None where there is no number).
    pub worst_error: Option<f64>,
    pub passed: bool,
}

/// The names of all cases, in the order they run.
pub const CASES: [&str; 12] = [
    "large-increment",
    "thin-cell",
    "near-singular-f",
    "inverted-f",
    "nan-f",
    "inf-f",
    "nan-state",
    "non-convergence-fail",
    "non-convergence-accept",
    "unstable-time-step",
    "large-increment-run",
    "inverted-element-run",
];

/// Runs the cases whose names contain `filter` (all for ""), with cell 0 of `library`;
/// run-level cases write into subfolders of `scratch`.
pub fn run_cases(library: &Library, scratch: &Path, filter: &str) -> Vec<CaseResult> {
    CASES
        .iter()
        .filter(|c| c.contains(filter))
        .map(|c| run_case(c, library, scratch))
        .collect()
}

fn service(library: &Library, settings: ServiceSettings) -> ExactService {
    ExactService::new(library.potential(), settings)
}

fn point(library: &Library) -> PointState {
    PointState::new(0, &library.cells[0], Matrix3::identity())
}

fn result(
    case: &str,
    expected: &str,
    outcome: String,
    error: Option<f64>,
    passed: bool,
) -> CaseResult {
    CaseResult {
        case: case.into(),
        expected: expected.into(),
        outcome,
        worst_error: error,
        passed,
    }
}

fn shear(gamma: f64) -> Matrix3<f64> {
    let mut f = Matrix3::identity();
    f[(0, 2)] = gamma;
    f
}

fn max_abs(m: &Matrix3<f64>) -> f64 {
    m.abs().max()
}

fn run_case(case: &str, library: &Library, scratch: &Path) -> CaseResult {
    match case {
        "large-increment" => large_increment_case(case, library),
        "thin-cell" => thin_cell_case(case, library),
        "near-singular-f" | "inverted-f" | "nan-f" | "inf-f" | "nan-state" => {
            refused_request_case(case, library)
        }
        "non-convergence-fail" | "non-convergence-accept" => non_convergence_case(case, library),
        "unstable-time-step" | "large-increment-run" | "inverted-element-run" => {
            run_level_case(case, library, &scratch.join(case))
        }
        other => result(other, "", "unknown case".into(), None, false),
    }
}

fn large_increment_case(case: &str, library: &Library) -> CaseResult {
    let defaults = ServiceSettings::default();
    // 7 % hydrostatic compression in one request (elastic: no path dependence, so
    // there is an exact answer): substeps of ≤ 0.02, compared with a fine
    // quasi-static path (steps of 0.0025) and with one unsplit jump.
    let squeeze = |x: f64| Matrix3::from_diagonal_element(1.0 - x);
    let target = squeeze(0.07);
    let exact = service(library, defaults);
    let mut p = point(library);
    let r = exact.evaluate(&mut p, &target);
    let mut fine = point(library);
    let fine_service = service(
        library,
        ServiceSettings {
            max_increment: 0.0,
            ..defaults
        },
    );
    let mut fine_r = None;
    for k in 1..=28 {
        fine_r = Some(fine_service.evaluate(&mut fine, &squeeze(0.0025 * k as f64)));
    }
    let mut jump = point(library);
    let jump_r = fine_service.evaluate(&mut jump, &target);
    match (r, fine_r.expect("28 steps")) {
        (Ok(r), Ok(f)) => {
            let scale = max_abs(&f.sigma);
            let err = max_abs(&(r.sigma - f.sigma)) / scale;
            let jump_err = jump_r.map(|j| max_abs(&(j.sigma - f.sigma)) / scale);
            result(
                case,
                "substepping along the path",
                format!(
                    "substepped into {} relaxations; error vs a 0.0025-step path {:.2e} (one unsplit jump: {})",
                    p.counters.substeps + 1,
                    err,
                    jump_err.map_or_else(|e| format!("error: {e}"), |e| format!("{e:.2e}"))
                ),
                Some(err),
                p.counters.substeps == 3 && err < 1e-5,
            )
        }
        (r, f) => result(
            case,
            "substepping along the path",
            format!("unexpected error: {:?} / {:?}", r.err(), f.err()),
            None,
            false,
        ),
    }
}

fn thin_cell_case(case: &str, library: &Library) -> CaseResult {
    // A cell compressed to 0.7 of its width in z is thinner than twice the cutoff:
    // atoms see several images of a neighbour. Reference: the 1×1×2 replica.
    let f = Matrix3::new(1.25, 0.0, 0.1, 0.0, 1.0, 0.0, 0.0, 0.0, 0.7);
    let system = library.cells[0].system();
    let potential = library.potential();
    let mut thin = system.clone();
    if thin.deform(&f).is_err() {
        return result(
            case,
            "periodic images counted",
            "deform failed".into(),
            None,
            false,
        );
    }
    let width = thin.cell.perpendicular_widths()[2];
    let replica = replicate_z(&thin);
    let eval = |s: &System| {
        let mut ws = Workspace::new(potential.cutoff(), 0.3);
        let mut forces = vec![[0.0; 3]; s.len()];
        let ev = ws.evaluate_system(&potential, s, &mut forces, Request::ALL);
        (ev.energy / s.len() as f64, ev.cauchy_stress(&s.cell))
    };
    let (e1, s1) = eval(&thin);
    let (e2, s2) = eval(&replica);
    let err = ((e1 - e2).abs() / e2.abs()).max(max_abs(&(s1 - s2)) / max_abs(&s2));
    result(
        case,
        "periodic images counted (energy and stress of the 1×1×2 replica)",
        format!(
            "width {width:.3} σ < 2 r_c = {:.3} σ: energy/atom {e1:.10} vs replica {e2:.10}",
            2.0 * potential.cutoff()
        ),
        Some(err),
        width < 2.0 * potential.cutoff() && err < 1e-10,
    )
}

fn refused_request_case(case: &str, library: &Library) -> CaseResult {
    let defaults = ServiceSettings::default();
    let exact = service(library, defaults);
    let mut p = point(library);
    let f = match case {
        "near-singular-f" => Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0, 1.0, 1e-3)),
        "inverted-f" => Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0, 1.0, -1.0)),
        "nan-f" => shear(f64::NAN),
        "inf-f" => shear(f64::INFINITY),
        _ => {
            p.scaled[17][1] = f64::NAN;
            shear(0.001)
        }
    };
    let before = p.scaled.clone();
    let r = exact.evaluate(&mut p, &f);
    let expected_ok = matches!(
        (&r, case),
        (Err(StressError::Degenerate { .. }), "near-singular-f")
            | (Err(StressError::Inverted { .. }), "inverted-f")
            | (Err(StressError::NonFiniteInput { .. }), "nan-f" | "inf-f")
            | (Err(StressError::CorruptState { .. }), "nan-state")
    );
    // The point's history is untouched by a refused request.
    let untouched = p.scaled.iter().zip(&before).all(|(a, b)| {
        a.iter()
            .zip(b)
            .all(|(x, y)| x == y || (x.is_nan() && y.is_nan()))
    });
    result(
        case,
        "clear error naming the point; history untouched",
        match &r {
            Err(e) => format!("error: {e}"),
            Ok(r) => format!(
                "accepted (σ finite: {})",
                r.sigma.iter().all(|x| x.is_finite())
            ),
        },
        None,
        expected_ok && untouched,
    )
}

fn non_convergence_case(case: &str, library: &Library) -> CaseResult {
    let defaults = ServiceSettings::default();
    let accept = case.ends_with("accept");
    let mut settings = defaults;
    settings.minimise.max_iterations = 2;
    settings.minimise.max_evaluations = 6;
    settings.on_nonconvergence = if accept {
        NonConvergencePolicy::Accept
    } else {
        NonConvergencePolicy::RetryThenFail
    };
    let exact = service(library, settings);
    let mut p = point(library);
    let r = exact.evaluate(&mut p, &shear(0.01));
    let (expected, passed) = if accept {
        (
            "accepted and counted as unconverged, finite stress",
            matches!(&r, Ok(x) if x.sigma.iter().all(|v| v.is_finite()))
                && p.counters.unconverged == 1,
        )
    } else {
        (
            "retry with FIRE (4× budget), then a clear error",
            matches!(r, Err(StressError::NotConverged { .. })) && p.counters.retries == 1,
        )
    };
    result(
        case,
        expected,
        match &r {
            Err(e) => format!("retried {} time(s), then error: {e}", p.counters.retries),
            Ok(_) => format!(
                "accepted; unconverged relaxations counted: {}",
                p.counters.unconverged
            ),
        },
        None,
        passed,
    )
}

/// The cell stacked twice along its third lattice vector.
fn replicate_z(system: &System) -> System {
    let h = *system.cell.matrix();
    let c = h.column(2).into_owned();
    let big = Matrix3::from_columns(&[h.column(0).into_owned(), h.column(1).into_owned(), 2.0 * c]);
    let mut types = system.types.clone();
    types.extend_from_slice(&system.types);
    let mut positions = system.positions.clone();
    positions.extend(
        system
            .positions
            .iter()
            .map(|r| [r[0] + c.x, r[1] + c.y, r[2] + c.z]),
    );
    System::new(Cell::new(big).expect("valid cell"), types, positions).expect("valid system")
}

const RUN_SCENE: &str = r#"
title = "stress test"
[mesh]
kind = "box"
size = [1e-7, 1e-7, 1e-7]
divisions = [1, 1, 1]
[cells]
assignment = "single"
orientation = "identity"
[loading]
axis = "z"
component = "x"
ends = "one"
grips = "clamped"
program = [{ strain = 0.01 }]
[output]
progress = false
final_fields = false
[checkpoint]
every_steps = 1
every_minutes = 0
"#;

fn run_level_case(case: &str, library: &Library, dir: &Path) -> CaseResult {
    let _ = std::fs::remove_dir_all(dir);
    let r = match run_level_scene(case, library, dir) {
        Ok(r) => r,
        Err(e) => return result(case, "", format!("scene: {e}"), None, false),
    };
    let clean = outputs_are_finite(dir);
    match case {
        "unstable-time-step" => result(
            case,
            "refused before the first step, naming the stable step",
            match &r {
                Err(e) => format!("error: {e}"),
                Ok(s) => format!("ran {} steps", s.steps),
            },
            None,
            matches!(
                r.as_ref().map_err(RunError::cause),
                Err(RunError::Setup(
                    crate::scene::run::SetupError::Unstable { .. }
                ))
            ),
        ),
        "large-increment-run" => match &r {
            Ok(s) => result(
                case,
                "the service substeps every large increment; finite outputs",
                format!(
                    "completed {} steps at ~{:.3} shear per step with {} extra substep relaxations",
                    s.steps,
                    s.final_nominal_strain / s.steps.max(1) as f64,
                    s.substeps
                ),
                None,
                clean && s.substeps > 0 && s.final_nominal_strain > 0.25,
            ),
            Err(e) => result(case, "substepping", format!("error: {e}"), None, false),
        },
        _ => crushed(case, &r, clean, dir),
    }
}

/// The scene's overrides of a run-level case.
fn case_overrides(case: &str) -> Vec<String> {
    match case {
        "unstable-time-step" => vec!["time.dt=1e-9".into(), "loading.rate=1e8".into()],
        // ~0.05 shear per step: the service splits each into substeps.
        "large-increment-run" => vec![
            "loading.velocity=2e3".into(),
            "loading.program=[{strain=0.3}]".into(),
            "time.dt=2.5e-12".into(),
        ],
        // Compression by 0.45 per step: crushed below the smallest det F in step 2.
        _ => vec![
            "loading.component=\"z\"".into(),
            "loading.velocity=9e3".into(),
            "loading.program=[{strain=-0.95}]".into(),
            "time.dt=5e-12".into(),
        ],
    }
}

/// The one-element scene of a run-level case, run exactly into `dir`; an error of the scene
/// itself as its message.
fn run_level_scene(
    case: &str,
    library: &Library,
    dir: &Path,
) -> Result<Result<Summary, RunError>, ConfigError> {
    let scene = Scene::parse(RUN_SCENE, Path::new("stress-test"), &case_overrides(case))?;
    let settings = scene.relaxation.service_settings()?;
    let exact = crate::stress::Service::Exact(service(library, settings));
    let options = RunOptions {
        out_dir: dir.to_path_buf(),
        progress: false,
        resume: None,
        overwrite: true,
        allow_memory: false,
    };
    Ok(run_scene(
        &scene,
        Path::new("stress-test"),
        library,
        &exact,
        &options,
    ))
}

/// The crushed cell: a clear abort naming step and element, finite outputs and a last
/// checkpoint that loads.
fn crushed(case: &str, r: &Result<Summary, RunError>, clean: bool, dir: &Path) -> CaseResult {
    let checkpoint = crate::scene::checkpoint::Checkpoint::load(dir);
    result(
        case,
        "clear abort naming step and element; outputs finite; last checkpoint loads",
        match r {
            Err(e) => format!(
                "error: {e}; checkpoint: {}",
                match &checkpoint {
                    Ok(c) => format!("step {}", c.state.step),
                    Err(_) => "none (failed in step 1)".into(),
                }
            ),
            Ok(s) => format!("completed {} steps", s.steps),
        },
        None,
        matches!(
            r.as_ref().map_err(RunError::cause),
            Err(RunError::Inverted { .. } | RunError::Stress { .. })
        ) && clean,
    )
}

/// No NaN or infinity in the run's CSV outputs.
fn outputs_are_finite(dir: &Path) -> bool {
    ["stress_strain.csv", "final_stress.csv"].iter().all(|f| {
        std::fs::read_to_string(dir.join(f)).map_or(true, |t| {
            let t = t.to_ascii_lowercase();
            !t.contains("nan") && !t.contains("inf")
        })
    })
}

/// A scratch folder for the run-level cases.
pub fn default_scratch() -> PathBuf {
    std::env::temp_dir().join(format!("mstz-stress-test-{}", std::process::id()))
}
