//! A scene's run from start to end, everything built before its first step made in one
//! place: the scene's inputs checked (on a resume, that they are where the checkpoint says),
//! the library loaded (the default one built where it is missing; under several ranks rank 0
//! first), the stress service built with its cache file and the checkpoint's state put
//! back, then the run (scene/run/mod.rs) and the scene's cache file saved. The command line
//! parses its arguments, chooses the threads and calls [`launch`]; the walk of a parameter
//! from the scene to the outputs goes one way.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::Scene;
use super::checkpoint::Checkpoint;
use super::error::{NoRecord, RunError, SetupError};
use super::run::{RunOptions, run_scene};
use crate::output::summary::Summary;
use crate::parallel::Ranks;
use crate::rs_cell::{Library, LibrarySpec, default_library_path};
use crate::stress::cache::CacheFileError;
use crate::stress::{RunService, Service};

/// How a run starts in its folder.
pub enum Start {
    /// Afresh; `overwrite` deletes an earlier run's outputs there instead of refusing them.
    New { overwrite: bool },
    /// From the folder's checkpoint.
    Resume(Box<Checkpoint>),
}

/// The run folder of a scene file when none is given: `runs/<the file's name without .toml>`.
pub fn default_run_folder(scene_file: &Path) -> PathBuf {
    let stem = scene_file
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "scene".into());
    Path::new("runs").join(stem)
}

/// What a run needs besides its scene.
pub struct Launch<'a> {
    pub scene: &'a Scene,
    /// The scene file (relative mesh paths resolve against it).
    pub scene_path: &'a Path,
    pub out: &'a Path,
    pub start: Start,
    /// Draw a progress bar.
    pub progress: bool,
    /// Run even when the memory estimate exceeds the memory available.
    pub allow_memory: bool,
}

/// Runs `launch.scene` into `launch.out`. A failure before the run took its folder is
/// returned as [`RunError::NotRecorded`]: the folder is as it was.
pub fn launch(launch: Launch<'_>) -> Result<Summary, RunError> {
    crate::output::memory::return_large_blocks();
    let ranks = crate::parallel::world();
    let Launch { scene, start, .. } = launch;
    let before_start = |e: RunError| {
        e.unrecorded(match start {
            Start::New { .. } => NoRecord::FolderNotTaken,
            Start::Resume(_) => NoRecord::EarlierKept,
        })
    };
    if let Start::Resume(ck) = &start {
        inputs_in_place(launch.out, &ck.scene, &ck.scene_path)
            .map_err(|e| before_start(e.into()))?;
    }
    let library = scene_library(scene, ranks).map_err(|e| before_start(e.into()))?;
    let service = super::build::service(scene, &library).map_err(|e| before_start(e.into()))?;
    let service = prepared(scene, service, &start, ranks).map_err(|e| before_start(e.into()))?;
    let (resume, overwrite) = match start {
        Start::New { overwrite } => (None, overwrite),
        Start::Resume(ck) => (Some(Arc::new(*ck)), false),
    };
    let options = RunOptions {
        out_dir: launch.out.to_path_buf(),
        progress: launch.progress,
        resume,
        overwrite,
        allow_memory: launch.allow_memory,
    };
    let result = run_scene(scene, launch.scene_path, &library, &service, &options);
    save_cache(&service, scene, &result);
    result
}

/// The service with the scene's cache file loaded and the checkpoint's state put back.
fn prepared(
    scene: &Scene,
    service: Service,
    start: &Start,
    ranks: &dyn Ranks,
) -> Result<Service, SetupError> {
    // (each rank keeps the branches of its own cells: one file would need them merged)
    let saves_cache = scene.cache.enabled && scene.cache.file.is_some() && scene.cache.save;
    if ranks.size() > 1 && saves_cache {
        return Err(SetupError::NotOnRanks {
            what: "cache.save",
            hint: ", or set cache.save = false (cache.load works)",
        });
    }
    load_cache_file(scene, &service, ranks.is_root())?;
    if let Start::Resume(ck) = start {
        service.restore(&ck.service).map_err(SetupError::Restore)?;
    }
    Ok(service)
}

/// Before a resume: the scene's mesh file and library file are where the checkpoint says,
/// or the error names the missing one (and, for a path relative to the working directory
/// the run started in, says to resume from there).
fn inputs_in_place(dir: &Path, scene: &Scene, scene_path: &Path) -> Result<(), SetupError> {
    let mesh = scene.mesh_file(scene_path).map(|p| ("mesh", p));
    let library = (scene.library != "default").then(|| ("library", PathBuf::from(&scene.library)));
    match [mesh, library]
        .into_iter()
        .flatten()
        .find(|(_, path)| !path.is_file())
    {
        None => Ok(()),
        Some((what, path)) => Err(SetupError::InputMoved {
            dir: dir.display().to_string(),
            what,
            relative: path.is_relative(),
            path: path.display().to_string(),
        }),
    }
}

/// Loads the scene's library (building the default one when it is missing). Under several
/// ranks rank 0 loads or builds it first and the others load it after.
pub fn scene_library(scene: &Scene, ranks: &dyn Ranks) -> Result<Library, SetupError> {
    if ranks.size() == 1 {
        return load_or_build(scene, true);
    }
    let first = ranks.is_root().then(|| load_or_build(scene, true));
    let failure = match &first {
        Some(Err(e)) => Some(e.to_string()),
        _ => None,
    };
    if let Some((rank, message)) = ranks.agree(failure) {
        return match first {
            Some(Err(e)) => Err(e),
            _ => Err(SetupError::LibraryOnRank { rank, message }),
        };
    }
    match first {
        Some(library) => library,
        None => load_or_build(scene, false),
    }
}

fn load_or_build(scene: &Scene, say: bool) -> Result<Library, SetupError> {
    if scene.library != "default" {
        let path = PathBuf::from(&scene.library);
        return Library::load(&path).map_err(|source| SetupError::Library {
            path: path.display().to_string(),
            source,
        });
    }
    let path = default_library_path();
    match Library::load(&path) {
        Ok(lib) => {
            if say {
                eprintln!("using the library at {}", path.display());
            }
            Ok(lib)
        }
        Err(e) => {
            if path.exists() {
                eprintln!("warning: {e}; rebuilding");
            }
            Library::build_and_save(&LibrarySpec::default(), &path)
                .map_err(SetupError::DefaultLibrary)
        }
    }
}

/// Loads the scene's cache file into the service's cache, when the scene asks for it.
fn load_cache_file(scene: &Scene, service: &Service, root: bool) -> Result<(), SetupError> {
    let (Some(c), Some(file), true) = (service.cache(), &scene.cache.file, scene.cache.load) else {
        return Ok(());
    };
    let path = Path::new(file);
    if !path.exists() {
        return Ok(());
    }
    match c.load(path) {
        Ok(n) if root => eprintln!("loaded {n} cache entries from {}", path.display()),
        Ok(_) => {}
        Err(e @ CacheFileError::Stale { .. }) => {
            if root {
                eprintln!("warning: {e}; starting with an empty cache")
            }
        }
        Err(e) => return Err(SetupError::CacheFile(e)),
    }
    Ok(())
}

/// Saves the cache file a scene names (`cache.save`), unless the run did not start: then the
/// file is left to whoever holds the run folder.
fn save_cache(service: &Service, scene: &Scene, result: &Result<Summary, RunError>) {
    let started = !matches!(
        result.as_ref().err().and_then(RunError::missing_record),
        Some(NoRecord::FolderNotTaken | NoRecord::EarlierKept)
    );
    if let (Some(c), Some(file), true, true) = (
        service.cache(),
        &scene.cache.file,
        scene.cache.save,
        started,
    ) {
        match c.save(Path::new(file)) {
            Ok(()) => eprintln!("saved the cache to {file}"),
            Err(e) => eprintln!("warning: cannot save the cache: {e}"),
        }
    }
}
