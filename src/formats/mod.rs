//! File formats: camera RAW input (`raw`) and minimal DNG output (`dng`).

pub mod raw;
pub mod raw_guard;
pub mod dng;
