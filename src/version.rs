//! Which build this is: the package version and the git commit it was built from
//! (build.rs embeds the commit; "unknown" outside a git checkout).

/// The git commit this build was made from.
pub const COMMIT: &str = env!("MSTZ_COMMIT");

/// This build's version and commit, as `mstz --version`, `summary.json`'s `written_by` and
/// the generated reports state it.
pub const VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (commit ",
    env!("MSTZ_COMMIT"),
    ")"
);
