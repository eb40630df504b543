//! `mstz stress-test`: the numerical-stability cases, as a table.

use std::path::PathBuf;

use anyhow::Result;

use mstz::rs_cell::Library;
use mstz::stability::{CASES, default_scratch, run_cases};

#[derive(Debug, Clone, clap::Args)]
pub struct StressTestArgs {
    /// Run only the cases whose names contain this (cases: see --list).
    #[arg(long)]
    pub case: Option<String>,
    /// List the cases and exit.
    #[arg(long)]
    pub list: bool,
    /// RS-cell library (default: the default library, built if missing); cell 0 is used.
    #[arg(long)]
    pub library: Option<PathBuf>,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: StressTestArgs) -> Result<()> {
    if args.list {
        for c in CASES {
            println!("{c}");
        }
        return Ok(());
    }
    let filter = args.case.clone().unwrap_or_default();
    if !CASES.iter().any(|c| c.contains(&filter)) {
        anyhow::bail!("--case {filter}: no such case (see mstz stress-test --list)");
    }
    let library: Library = match &args.library {
        Some(p) => Library::load(p)?,
        None => {
            let scene = mstz::scene::Scene::parse(
                "[mesh]\nkind = \"box\"\nsize = [1, 1, 1]\ndivisions = [1, 1, 1]\n[loading]\naxis = \"z\"\ncomponent = \"z\"\nrate = 1\nprogram = [{ strain = 0.1 }]\n",
                std::path::Path::new("stress-test"),
                &[],
            )?;
            super::run::scene_library(&scene)?
        }
    };
    let scratch = default_scratch();
    let results = run_cases(&library, &scratch, &filter);
    let _ = std::fs::remove_dir_all(&scratch);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&results)?);
    } else {
        println!("| case | expected | outcome | worst error | |\n|---|---|---|---|---|");
        for r in &results {
            println!(
                "| {} | {} | {} | {} | {} |",
                r.case,
                r.expected,
                r.outcome,
                r.worst_error.map_or("—".into(), |e| format!("{e:.2e}")),
                if r.passed { "ok" } else { "FAILED" }
            );
        }
    }
    let failed = results.iter().filter(|r| !r.passed).count();
    anyhow::ensure!(
        failed == 0,
        "{failed} of {} stress cases failed",
        results.len()
    );
    Ok(())
}
