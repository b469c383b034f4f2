//! File formats and output handling at the edge of the pipeline: .npy and MATLAB .mat arrays, pictures (PNG, GIF),
//! and output folders that are written atomically.

pub mod figure;
pub mod mat;
pub mod mat73;
mod mat_vars;
pub mod mosaic;
pub mod npy;
pub mod orientation;
pub mod output;
pub mod picture;
pub mod quiet;
pub mod plot;
pub mod text;
