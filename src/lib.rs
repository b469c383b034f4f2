//! penumbra: recovers the 4-D light field of a hidden scene from the shadows that a known occluder
//! casts on a white wall (after "Inferring Light Fields from Shadows", Baradad et al., CVPR 2018).
//!
//! The data's path reads left to right: [`rig`] (geometry and occluders) → [`transport`]
//! (visibility and weights) → [`prior`] (the dimensionality-gap spectrum and the kept components)
//! → [`basis`] (the FFT-structured matrix B) → [`solve`] (the MAP estimate) → [`views`] (light
//! field synthesis and pictures). [`sim`] makes ground truth; [`io`] and [`formats`] (camera RAW,
//! DNG) are the file adapters; [`pipeline`] runs the stages and [`app`] holds the commands.

pub mod error;
pub mod input;
pub mod memory;
pub mod rig;
pub mod transport;

pub use error::{Error, Result};
pub mod prior;
pub mod basis;
pub mod solve;
pub mod sim;
pub mod io;
pub mod views;
pub mod pipeline;
pub mod fit;
pub mod app;
pub mod formats;
pub mod stability;
pub mod session;
pub mod progress;

/// The shared test data at `../shared/data/<rel>` beside the checkout, or None with a printed
/// reason (tests that use it skip cleanly where it is absent).
#[cfg(test)]
pub(crate) fn shared_data(rel: &str) -> Option<std::path::PathBuf> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data").join(rel);
    if path.exists() {
        Some(path)
    } else {
        eprintln!("skipped: {} is not here (the shared test data)", path.display());
        None
    }
}
