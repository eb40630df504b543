//! `run`: a scene run from Python into its folder, as `mstz run` runs it, with the GIL
//! released while it runs and Ctrl-C asking it to checkpoint and stop.

use std::path::PathBuf;
use std::time::Duration;

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

use mstz::scene::Scene;
use mstz::scene::launch::{Launch, Start, default_run_folder, launch};

use crate::to_py;

/// Runs the scene file `scene` (with `set`'s overrides, `KEY=VALUE` as `mstz run --set`) into
/// `out` (default `runs/<the file's name without .toml>`) on `threads` worker threads (default
/// all cores); returns the run folder as `dir`. With `resume`, continues the run in `out` from
/// its checkpoint instead. Ctrl-C (KeyboardInterrupt) stops it at the end of its step with a
/// checkpoint, and is raised once the run has stopped.
#[pyfunction]
#[pyo3(signature = (scene, set=Vec::new(), out=None, threads=None, progress=false, overwrite=false, resume=false))]
#[allow(clippy::too_many_arguments)]
pub fn run(
    py: Python<'_>,
    scene: PathBuf,
    set: Vec<String>,
    out: Option<PathBuf>,
    threads: Option<usize>,
    progress: bool,
    overwrite: bool,
    resume: bool,
) -> PyResult<PathBuf> {
    let out = out.unwrap_or_else(|| default_run_folder(&scene));
    let (parsed, scene_path, start) = if resume {
        let ck = mstz::scene::checkpoint::Checkpoint::load(&out).map_err(to_py)?;
        (
            ck.scene.clone(),
            ck.scene_path.clone(),
            Start::Resume(Box::new(ck)),
        )
    } else {
        let parsed = Scene::load(&scene, &set).map_err(to_py)?;
        (parsed, scene, Start::New { overwrite })
    };
    if threads == Some(0) {
        return Err(PyValueError::new_err("threads must be at least 1"));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    mstz::stop::clear_stop();
    let (result, interrupt) = py.detach(|| {
        std::thread::scope(|s| {
            let worker = s.spawn(|| {
                pool.install(|| {
                    launch(Launch {
                        scene: &parsed,
                        scene_path: &scene_path,
                        out: &out,
                        start,
                        progress,
                        allow_memory: false,
                    })
                })
            });
            // (Python's signal handlers run on the main thread, with the GIL: look every
            // tenth of a second while the run goes on)
            let mut interrupt = None;
            while !worker.is_finished() {
                std::thread::sleep(Duration::from_millis(100));
                if interrupt.is_none()
                    && let Err(e) = Python::attach(|py| py.check_signals())
                {
                    mstz::stop::request_stop();
                    interrupt = Some(e);
                }
            }
            (worker.join(), interrupt)
        })
    });
    mstz::stop::clear_stop();
    if let Some(e) = interrupt {
        return Err(e);
    }
    match result {
        Ok(Ok(_summary)) => Ok(out),
        Ok(Err(e)) => Err(to_py(e)),
        Err(_) => Err(PyRuntimeError::new_err("the run panicked")),
    }
}
