//! File formats and output handling at the edge of the pipeline: .npy and MATLAB .mat arrays, pictures (PNG, GIF),
//! input files refused unless regular, and output folders that are written atomically.

pub mod figure;
pub mod input;
pub mod mat;
pub mod mat73;
pub mod mosaic;
pub mod npy;
pub mod orientation;
pub mod output;
pub mod picture;
pub mod quiet;
pub mod plot;
pub mod text;
