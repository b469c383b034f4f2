//! File formats and output handling at the edge of the pipeline: .npy arrays, pictures (PNG, GIF)
//! and output folders that are written atomically.

pub mod figure;
pub mod npy;
pub mod output;
pub mod picture;
pub mod plot;
