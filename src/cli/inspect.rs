//! `mstz mesh info FILE.msh` and `mstz cache info FILE`: read a file, check it, summarise it.

use std::path::PathBuf;

use anyhow::Result;

use mstz::stress::CachedService;

#[derive(Debug, clap::Subcommand)]
pub enum MeshCommand {
    /// Read a Gmsh .msh 4.1 file (ASCII or binary) and print its size, volume and
    /// physical groups (the node sets a scene's grips can name).
    Info {
        file: PathBuf,
        /// Metres per mesh unit, as the scene's mesh.scale: 1 reads the mesh in metres,
        /// 1e-3 a mesh drawn in millimetres.
        #[arg(long, default_value = "1")]
        scale: f64,
    },
}

#[derive(Debug, clap::Subcommand)]
pub enum CacheCommand {
    /// Check a saved stress cache (magic, version, checksum, contents) and print its size.
    Info { file: PathBuf },
}

pub fn mesh(command: MeshCommand) -> Result<()> {
    let MeshCommand::Info { file, scale } = command;
    anyhow::ensure!(
        scale > 0.0 && scale.is_finite(),
        "--scale must be finite and > 0, found {scale}"
    );
    let mesh = mstz::io::gmsh::read_msh(&file, scale)?;
    let volume: f64 = (0..mesh.element_count()).map(|e| mesh.volume(e)).sum();
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for node in &mesh.nodes {
        for i in 0..3 {
            lo[i] = lo[i].min(node[i]);
            hi[i] = hi[i].max(node[i]);
        }
    }
    let extent: Vec<String> = (0..3).map(|i| format!("{:.4e}", hi[i] - lo[i])).collect();
    println!(
        "{}: {} nodes, {} tetrahedra",
        file.display(),
        mesh.nodes.len(),
        mesh.element_count()
    );
    println!(
        "  lengths in metres: one mesh unit = {scale:e} m (--scale; the default 1 reads the \
         mesh in metres, 1e-3 in millimetres)"
    );
    println!("  extent   {} m", extent.join(" x "));
    println!("  volume   {volume:.4e} m³");
    for (name, nodes) in &mesh.node_sets {
        println!("  node set '{name}': {} nodes", nodes.len());
    }
    Ok(())
}

pub fn cache(command: CacheCommand) -> Result<()> {
    let CacheCommand::Info { file } = command;
    let info = CachedService::inspect(&file)?;
    println!(
        "{}: {} entries on {} branches, made for library fingerprint {:08x}",
        file.display(),
        info.entries,
        info.branches,
        info.library_fingerprint
    );
    Ok(())
}
