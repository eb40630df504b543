//! `mstz report clusters RUN_DIR`: rebuild a run's cluster report from its saved snapshots.

use std::path::PathBuf;

use anyhow::{Context, Result};

use mstz::diagnostics::report::write_report;
use mstz::diagnostics::snapshots::Snapshots;

#[derive(Debug, clap::Subcommand)]
pub enum ReportCommand {
    /// Rebuild clusters/index.html, clusters.csv, images and dumps from
    /// RUN_DIR/clusters/snapshots.mstzsnap, without rerunning the simulation.
    Clusters(ClustersArgs),
}

#[derive(Debug, Clone, clap::Args)]
pub struct ClustersArgs {
    /// A run folder of a scene with a [diagnostics] table.
    pub run_dir: PathBuf,
    /// Number of k-means clusters (default: the scene's).
    #[arg(long)]
    pub k: Option<usize>,
    /// k-means seed (default: the scene's).
    #[arg(long)]
    pub seed: Option<u64>,
}

pub fn run(command: ReportCommand) -> Result<()> {
    let ReportCommand::Clusters(args) = command;
    let path = args.run_dir.join("clusters").join("snapshots.mstzsnap");
    if !path.exists() {
        anyhow::bail!(
            "{}: no snapshots here; a run writes them only when its scene has a [diagnostics] table",
            path.display()
        );
    }
    let mut snapshots = Snapshots::load(&path)?;
    if let Some(k) = args.k {
        snapshots.spec.k = k;
    }
    if let Some(seed) = args.seed {
        snapshots.spec.seed = seed;
    }
    snapshots.spec.validate(None).context("--k / --seed")?;
    let summary = write_report(&snapshots, &args.run_dir)?;
    println!(
        "report of {} cells ({} recorded states): {}",
        summary.cells,
        summary.frames,
        args.run_dir.join("clusters").join("index.html").display()
    );
    Ok(())
}
