//! Everything written for the user: CSV tables, frames, checkpoints and
//! JSON summaries.

pub mod checkpoint;
pub mod csv;
pub mod diagnostics;
pub mod frames;
pub mod summary;
