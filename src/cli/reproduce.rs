//! `mstz reproduce MANIFEST`: runs a reproduction's matrix (those not completed earlier;
//! an interrupted one resumes from its checkpoint) and writes its page.

use std::path::PathBuf;

use anyhow::{Context, Result};

use mstz::reproduce::manifest::RunSpec;
use mstz::reproduce::{Manifest, Reproduction, read_if_there, write_page};
use mstz::scene::Scene;
use mstz::scene::checkpoint::{Checkpoint, FILE_NAME as CHECKPOINT_FILE};

#[derive(Debug, Clone, clap::Args)]
pub struct ReproduceArgs {
    /// Reproduction manifest (TOML; see docs/reproduce.md and configs/reproduce-paper.toml).
    pub manifest: PathBuf,
    /// The mode (default: the manifest's `default_mode`).
    #[arg(long)]
    pub mode: Option<String>,
    /// Only this example's runs; only its sections of the page are rewritten.
    #[arg(long)]
    pub only: Option<String>,
    /// Write the page here instead of the manifest's page (its figures beside it).
    #[arg(long)]
    pub page: Option<PathBuf>,
    /// Run nothing: write the page from the run folders there are.
    #[arg(long)]
    pub no_run: bool,
    /// List the mode's runs and the state of their folders, and stop.
    #[arg(long, conflicts_with = "no_run")]
    pub list: bool,
    /// Worker threads of every run (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

fn say(message: &str) {
    let now = humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string();
    eprintln!("[reproduce {}] {message}", &now[11..19]);
}

pub fn run(args: ReproduceArgs) -> Result<()> {
    let manifest = Manifest::load(&args.manifest)?;
    let r = Reproduction::new(
        &manifest,
        &args.manifest,
        args.mode.as_deref(),
        args.page.clone(),
    )?;
    if let Some(x) = &args.only {
        check_example(&manifest, &args.manifest, x)?;
    }
    let runs: Vec<_> = r
        .runs()
        .filter(|run| args.only.as_ref().is_none_or(|x| &run.example == x))
        .collect();
    // Every scene with its overrides is checked before anything runs.
    let mut scenes = Vec::new();
    for run in &runs {
        let sets = run.overrides(r.mode());
        let scene = Scene::load(&r.scene(run), &sets).with_context(|| {
            format!(
                "{}: run '{}' (mode {})",
                args.manifest.display(),
                run.name,
                r.mode_name
            )
        })?;
        scenes.push(scene);
    }
    if args.list {
        return list(&r, &runs);
    }
    let mut failed = Vec::new();
    if !args.no_run {
        for (i, (run, scene)) in runs.iter().zip(&scenes).enumerate() {
            let at = format!("[{}/{}] {}", i + 1, runs.len(), run.name);
            let Some(result) = run_one(&r, run, scene, &at, args.threads)? else {
                continue;
            };
            if mstz::scene::run::stop_requested() {
                eprintln!(
                    "interrupted: run '{}' kept its checkpoint; `mstz reproduce {}` again resumes it",
                    run.name,
                    args.manifest.display()
                );
                std::process::exit(130);
            }
            if let Err(e) = result {
                say(&format!("{at}: failed: {e:#}"));
                failed.push(run.name.clone());
            }
        }
    }
    say(&format!("writing {}", r.page.display()));
    let page = write_page(&r, args.only.as_deref())?;
    println!("{}", page.display());
    anyhow::ensure!(
        failed.is_empty(),
        "runs failed (the page leaves them out; see each folder's summary.json): {}",
        failed.join(", ")
    );
    Ok(())
}

/// Runs (or resumes) one run of the reproduction into its folder; none where it completed
/// earlier and is kept.
fn run_one(
    r: &Reproduction,
    run: &RunSpec,
    scene: &Scene,
    at: &str,
    threads: Option<usize>,
) -> Result<Option<Result<mstz::output::summary::Summary>>> {
    let dir = r.dir(&run.name);
    Ok(Some(match read_if_there(&dir)? {
        Some(s) if s.completed() => {
            say(&format!("{at}: completed earlier, kept"));
            return Ok(None);
        }
        _ if dir.join(CHECKPOINT_FILE).is_file() => {
            say(&format!("{at}: resuming from its checkpoint"));
            let ck = Checkpoint::load(&dir)
                .with_context(|| format!("run '{}': cannot resume", run.name))?;
            let (scene, path) = (ck.scene.clone(), ck.scene_path.clone());
            let start = super::run::Start::Resume(Box::new(ck));
            super::run::run_loaded(&scene, &path, &dir, threads, true, start, false)
        }
        _ => {
            say(&format!(
                "{at}: running {} {}",
                run.scene.display(),
                run.overrides(r.mode()).join(" ")
            ));
            // (what is there did not complete and left no checkpoint: it is replaced)
            let start = super::run::Start::New { overwrite: true };
            super::run::run_loaded(scene, &r.scene(run), &dir, threads, true, start, false)
        }
    }))
}

/// `--list`: the runs, their folders and what each holds.
fn list(r: &Reproduction, runs: &[&RunSpec]) -> Result<()> {
    println!("| run | example | scene | folder | state |\n|---|---|---|---|---|");
    for run in runs {
        let dir = r.dir(&run.name);
        println!(
            "| {} | {} | {} | {} | {} |",
            run.name,
            run.example,
            run.scene.display(),
            dir.display(),
            state(&dir)?
        );
    }
    Ok(())
}

/// `--only x` names an example of the manifest (its runs' or its sections').
fn check_example(manifest: &Manifest, path: &std::path::Path, x: &str) -> Result<()> {
    let known = manifest.runs.iter().map(|r| &r.example);
    let mut examples: Vec<&String> = known
        .chain(manifest.sections.iter().filter_map(|s| s.example.as_ref()))
        .collect();
    examples.sort();
    examples.dedup();
    anyhow::ensure!(
        examples.iter().any(|e| e.as_str() == x),
        "--only {x}: {} has no example '{x}' (examples: {})",
        path.display(),
        examples
            .iter()
            .map(|e| e.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}

/// What a run folder holds, for `--list`.
fn state(dir: &std::path::Path) -> Result<String> {
    Ok(match read_if_there(dir)? {
        Some(s) if s.completed() => format!("completed ({:.1} min)", s.wall_seconds / 60.0),
        _ if dir.join(CHECKPOINT_FILE).is_file() => "checkpoint: resumes".into(),
        Some(s) => format!("{}: runs again", s.status),
        None => "not run".into(),
    })
}
