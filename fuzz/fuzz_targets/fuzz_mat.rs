//! MATLAB .mat arrays (level 5 and v7.3/HDF5): `mat::from_bytes` must return Ok or Err, never
//! panic, and never allocate more than the file can fill; an Err is one line naming the file.
//! Every input also goes through the session frame loader for .mat frames.
#![no_main]

use libfuzzer_sys::fuzz_target;
use penumbra::io::mat;
use penumbra::session::frames;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let path = common::origin("array.mat");
    for variable in [None, Some("obs")] {
        match mat::from_bytes(data, &path, variable) {
            Ok(a) => assert!(a.data.is_empty() || a.data.len() == a.shape.iter().product::<usize>()),
            Err(e) => common::check_error(&e, &path),
        }
    }
    let frame = common::origin("frame.mat");
    match frames::from_bytes(data.to_vec(), &frame) {
        Ok(f) => assert_eq!((f.rgb.len(), f.saturated.len()), (f.width * f.height, f.width * f.height)),
        Err(e) => common::check_error(&e, &frame),
    }
});
