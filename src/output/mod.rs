//! Run outputs: plots.

pub mod plots;
