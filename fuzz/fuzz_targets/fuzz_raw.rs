//! Camera RAW: every input goes through the session ingestion path for a RAW frame:
//! `decode_raw_bytes` (rawler decoding from the buffer, penumbra's TIFF sanity check, panics
//! caught at the boundary), `CfaFrame::validate`, normalisation by black/white levels and
//! `frames::from_raw` (2 x 2 Bayer binning, saturation mask). The first byte of the input picks
//! the file name's extension, which the messages show (rawler 0.8 picks its decoder by the content
//! alone, so every family is reachable whatever the name; the byte is kept for the corpus). Ok or
//! Err, never a panic escaping, never an abort; an Err is one line naming the file.
#![no_main]

use libfuzzer_sys::fuzz_target;
use penumbra::formats::raw::decode_raw_bytes;
use penumbra::session::frames;

#[path = "common.rs"]
mod common;

/// Extensions of the seed formats.
const EXT: [&str; 4] = ["CRW", "KDC", "dng", "CR2"];

fuzz_target!(|data: &[u8]| {
    let Some((&pick, bytes)) = data.split_first() else { return };
    let path = common::origin(&format!("frame.{}", EXT[pick as usize % EXT.len()]));
    let f = match decode_raw_bytes(bytes.to_vec(), &path) {
        Ok(f) => f,
        Err(e) => return common::check_error(&e, &path),
    };
    f.validate().expect("a decoded frame is a valid CFA frame");
    assert_eq!(f.normalized().len(), f.width * f.height);
    match frames::from_raw(f, &path) {
        Ok(img) => assert_eq!((img.rgb.len(), img.saturated.len()), (img.width * img.height, img.width * img.height)),
        Err(e) => common::check_error(&e, &path),
    }
});
