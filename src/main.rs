//! The `mstz` command line. Parsing and reporting only; the work is in the library.

// `!(x > 0.0)` is deliberate: it also rejects NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod cli;

use clap::Parser;

fn main() {
    // Die quietly on a closed pipe (`mstz library list | head`), like other Unix tools.
    // SAFETY: resetting a signal disposition to its default before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let args = cli::Cli::parse();
    // (with the `mpi` feature a command that runs scenes, started by mpirun or srun, is one of
    // its ranks; MPI is finalised when `universe` is dropped, before the process exits. The
    // other commands do not pay MPI's start-up)
    #[cfg(feature = "mpi")]
    let universe = args
        .uses_ranks()
        .then(mstz::parallel::mpi::initialise)
        .flatten();
    let code = match cli::run(args) {
        Ok(()) => 0,
        // an interrupted run wrote its checkpoint: 130, as after SIGINT
        Err(e) if cli::run::interrupted(&e) => {
            if mstz::parallel::world().is_root() {
                eprintln!("{e:#}");
            }
            130
        }
        // (under several ranks every rank holds the error; rank 0 says it)
        Err(_) if !mstz::parallel::world().is_root() => 1,
        Err(e) => {
            eprintln!("error: {e}");
            let mut source = e.source();
            while let Some(s) = source {
                eprintln!("  caused by: {s}");
                source = s.source();
            }
            1
        }
    };
    #[cfg(feature = "mpi")]
    drop(universe);
    std::process::exit(code);
}
