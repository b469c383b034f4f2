//! Unit tests of `raw_guard`: claims bounded by the file, and every format family's header checks.

use super::*;

#[test]
fn claims_are_bounded_by_the_file_size_and_the_coding() {
    // Uncompressed-or-vendor: 32 samples a byte; a 100 KB file can hold 3.2 M samples.
    assert!(check_claim("TIFF image", 2000, 1600, 1, 100_000, max_samples_per_byte(1), 1 << 30).is_ok());
    let e = check_claim("TIFF image", 4000, 1000, 1, 100_000, max_samples_per_byte(1), 1 << 30).unwrap_err();
    assert!(e.contains("4000 x 1000 is implausibly large: 4000000 samples") && e.contains("at most 3200000 samples"), "{e}");
    // JPEG: 256 a byte; deflate 1032; JPEG XL only the cap.
    assert_eq!(max_samples(1000, max_samples_per_byte(7), 1 << 30), 256_000);
    assert_eq!(max_samples(1000, max_samples_per_byte(8), 1 << 30), 1_032_000);
    assert_eq!(max_samples(1000, max_samples_per_byte(52546), 1 << 30), 1 << 30);
    let e = check_claim("TIFF image", 1 << 16, 1 << 16, 1, 1000, None, 1 << 30).unwrap_err();
    assert!(e.contains("far above any camera"), "{e}");
    // Samples per pixel count: an RGB thumbnail needs three.
    assert!(check_claim("TIFF image", 100, 100, 3, 1000, Some(32), 1 << 30).is_ok());
    assert!(check_claim("TIFF image", 200, 100, 3, 1000, Some(32), 1 << 30).is_err());
}

#[test]
fn kdc_ari_and_unchecked_formats() {
    // The Kodak DC50 records 756 x 504 (KdcWidth 676, KdcLength 434 + the fixed margins).
    assert!(check_kdc(676, 434, 571_536).is_ok());
    let e = check_kdc(60_000, 60_000, 92_675).unwrap_err();
    assert!(e.contains("60080 x 60070") && e.contains("92675 bytes"), "{e}");
    let mut ari = b"ARRI".to_vec();
    ari.resize(4096, 0);
    ari[20..24].copy_from_slice(&40u32.to_le_bytes());
    ari[24..28].copy_from_slice(&30u32.to_le_bytes());
    assert!(ari_check(&ari).is_ok(), "40 x 30 x 1.5 bytes fit in 4096");
    ari[20..24].copy_from_slice(&100_000u32.to_le_bytes());
    ari[24..28].copy_from_slice(&100_000u32.to_le_bytes());
    let e = ari_check(&ari).unwrap_err();
    assert!(e.contains("100000 x 100000") && e.contains("15000000000 bytes"), "{e}");
    assert_eq!(unchecked_format(b"FUJIFILMCCD-RAW 0201"), Some("a Fujifilm RAF"));
    assert_eq!(unchecked_format(b"FOVb\x00\x00"), Some("a Sigma X3F"));
    assert_eq!(unchecked_format(b"\x00\x00\x00\x18ftypcrx \x00\x00"), Some("a Canon CR3"));
    assert_eq!(unchecked_format(b"II*\x00\x08\x00\x00\x00"), None);
}

/// A little-endian TIFF of one IFD holding `entries` (tag, type, count, value), padded to
/// `len` bytes.
fn tiff(entries: &[(u16, u16, u32, u32)], len: usize) -> Vec<u8> {
    let mut b = b"II*\0".to_vec();
    b.extend(8u32.to_le_bytes());
    b.extend((entries.len() as u16).to_le_bytes());
    for &(tag, typ, n, v) in entries {
        b.extend(tag.to_le_bytes());
        b.extend(typ.to_le_bytes());
        b.extend(n.to_le_bytes());
        b.extend(v.to_le_bytes());
    }
    b.extend(0u32.to_le_bytes());
    b.resize(len.max(b.len()), 0);
    b
}

fn refused(bytes: Vec<u8>, name: &str) -> String {
    let e = crate::formats::raw::decode_raw_bytes(bytes, std::path::Path::new(name)).unwrap_err().to_string();
    assert!(e.starts_with(&format!("{name}: not a RAW file rawler can decode")) && !e.contains('\n'), "{e}");
    e
}

/// Crafted headers of each family claiming huge images in small files: one error naming the
/// file, before rawler allocates anything.
#[test]
fn crafted_headers_claiming_huge_images_are_refused_naming_the_file() {
    // DNG/TIFF: 20000 x 20000 lossless JPEG (0.4 G samples: under the old 2^30 cap, so it
    // passed the check before) in 4 KB.
    let e = refused(tiff(&[(256, 4, 1, 20000), (257, 4, 1, 20000), (259, 3, 1, 7)], 4096), "huge.dng");
    assert!(e.contains("TIFF image size 20000 x 20000 is implausibly large: 400000000 samples, but a 4096-byte file holds at most 1048576 samples even at 256 samples a byte"), "{e}");
    // Uncompressed (or a vendor code): 32 samples a byte.
    let e = refused(tiff(&[(256, 3, 1, 4000), (257, 3, 1, 3000), (259, 3, 1, 34713)], 100_000), "huge.nef");
    assert!(e.contains("4000 x 3000 is implausibly large") && e.contains("at most 3200000 samples even at 32"), "{e}");
    // Samples per pixel multiply: RGB 1000 x 1000 uncompressed in 40 KB is 3 M samples.
    let e = refused(tiff(&[(256, 3, 1, 1000), (257, 3, 1, 1000), (277, 3, 1, 3)], 40_000), "rgb.tif");
    assert!(e.contains("1000 x 1000 is implausibly large: 3000000 samples"), "{e}");
    // KDC: KdcWidth/KdcLength of 60000 in 92 KB (rawler would allocate 7.2 GB).
    let e = refused(tiff(&[(0xfd00, 4, 1, 60000), (0xfd01, 4, 1, 60000)], 92_675), "huge.kdc");
    assert!(e.contains("KDC image size 60080 x 60070 needs 5413508400 bytes"), "{e}");
    // MRW: a PRD block claiming 12000 x 12000 (under the 16384 side limit) in 2 KB.
    let mut mrw = b"\0MRM".to_vec();
    mrw.extend(64u32.to_be_bytes());
    mrw.extend(b"\0PRD");
    mrw.extend(24u32.to_be_bytes());
    mrw.extend([0u8; 8]);
    mrw.extend(12000u16.to_be_bytes());
    mrw.extend(12000u16.to_be_bytes());
    mrw.resize(2048, 0);
    let e = refused(mrw, "huge.mrw");
    assert!(e.contains("MRW image size 12000 x 12000 is implausibly large"), "{e}");
    // QuickTake: 16000 x 16000 (under the side limit) in 1 KB.
    let mut q = b"qktn\x08\0\0\0".to_vec();
    q.resize(1024, 0);
    q[544..548].copy_from_slice(&[0x3e, 0x80, 0x3e, 0x80]);
    let e = refused(q, "huge.qtk");
    assert!(e.contains("QuickTake image size 16000 x 16000 is implausibly large"), "{e}");
    // ARRI: 100000 x 100000 in 4 KB.
    let mut ari = b"ARRI".to_vec();
    ari.resize(4096, 0);
    ari[20..24].copy_from_slice(&100_000u32.to_le_bytes());
    ari[24..28].copy_from_slice(&100_000u32.to_le_bytes());
    assert!(refused(ari, "huge.ari").contains("ARRI image size 100000 x 100000"));
    // Formats penumbra does not parse: refused by name.
    let mut raf = b"FUJIFILMCCD-RAW 0201FF383501".to_vec();
    raf.resize(4096, 0);
    assert!(refused(raf, "x.raf").contains("a Fujifilm RAF file, a format whose header penumbra cannot check before decoding"));
}

// Moved from raw.rs with the checks they test.
use super::super::raw::decode_raw_bytes;
use std::path::Path;

/// A little-endian TIFF with one IFD of one entry (ImageWidth) whose next-IFD pointer is `next`.
fn one_ifd_tiff(next: u32) -> Vec<u8> {
    let mut b = b"II*\0".to_vec();
    b.extend(8u32.to_le_bytes());
    b.extend(1u16.to_le_bytes());
    b.extend([0, 1, 3, 0, 1, 0, 0, 0, 8, 0, 0, 0]); // tag 256, SHORT, count 1, value 8
    b.extend(next.to_le_bytes());
    b
}

/// Regression (the raw fuzz target): an IFD chain that loops (here the first IFD names itself
/// as the next) made rawler loop forever; it is refused before rawler sees it.
#[test]
fn looping_ifd_chain_is_refused() {
    let t = std::time::Instant::now();
    let e = decode_raw_bytes(one_ifd_tiff(8), Path::new("loop.dng")).unwrap_err().to_string();
    assert!(e.starts_with("loop.dng: not a RAW file") && e.contains("loops back to the directory at byte 8"), "{e}");
    assert!(t.elapsed().as_secs_f64() < 5.0);
    // The same file without the loop passes the check (and rawler then refuses it).
    assert!(tiff_sanity_check(&one_ifd_tiff(0)).is_ok());
    assert!(decode_raw_bytes(one_ifd_tiff(0), Path::new("one.dng")).is_err());
}

/// Regression (the raw fuzz target): ImageWidth given as 3 LONGs (so stored out of line)
/// whose first value is 16646173, with ImageLength 20998: rawler allocated 699 GB for it.
#[test]
fn image_size_stored_out_of_line_is_checked() {
    let mut b = b"II*\0".to_vec();
    b.extend(8u32.to_le_bytes());
    b.extend(2u16.to_le_bytes());
    b.extend([0, 1, 4, 0, 3, 0, 0, 0, 38, 0, 0, 0]); // ImageWidth: 3 LONGs at byte 38
    b.extend([1, 1, 4, 0, 1, 0, 0, 0, 0x06, 0x52, 0, 0]); // ImageLength: 20998
    b.extend(0u32.to_le_bytes());
    b.extend([0x1d, 0, 0xfe, 0, 0, 0, 0, 0, 0, 0, 0, 0]);
    let e = tiff_sanity_check(&b).unwrap_err();
    assert!(e.contains("16646173 x 20998 is implausibly large"), "{e}");
    b[38..42].copy_from_slice(&6000u32.to_le_bytes());
    // 6000 x 20998 is a plausible sensor, once the file is large enough to hold it (at the
    // 32 samples a byte of raw_guard's bound).
    assert!(tiff_sanity_check(&b).unwrap_err().contains("6000 x 20998 is implausibly large"));
    b.resize(6000 * 20998 / 32 + 64, 0);
    assert!(tiff_sanity_check(&b).is_ok());
}

/// Regression (the raw fuzz target): the 520-byte MRW the fuzzer saved, whose TIFF block has
/// an entry claiming 9.4 GB of values: rawler's allocation aborted the process.
#[test]
fn mrw_with_a_huge_tiff_entry_is_refused() {
    let bytes = include_bytes!("../../fixtures/fuzz/mrw-tiff-entry-9gb.raw");
    let e = decode_raw_bytes(bytes[1..].to_vec(), Path::new("big.mrw")).unwrap_err().to_string();
    assert!(e.starts_with("big.mrw: not a RAW file") && e.contains("in its TIFF block: TIFF tag"), "{e}");
}

/// Regression (the raw fuzz target): a QuickTake header claiming 37623 x 62895 pixels made
/// rawler allocate 4.7 GB (an abort no panic handler catches); refused before rawler runs.
#[test]
fn huge_quicktake_header_is_refused() {
    let mut b = b"qktn\x08\0\0\0".to_vec();
    b.resize(1024, 0);
    b[544..548].copy_from_slice(&[0xf5, 0xaf, 0x92, 0xf7]);
    let e = decode_raw_bytes(b.clone(), Path::new("big.qtk")).unwrap_err().to_string();
    assert!(e.starts_with("big.qtk: not a RAW file") && e.contains("37623 x 62895 is implausibly large"), "{e}");
    b[544..548].copy_from_slice(&[0x01, 0xe0, 0x02, 0x80]); // 480 x 640 passes the check
    assert!(qtk_sanity_check(&b).unwrap_err().contains("at most 32768 samples"), "not in 1 KB");
    b.resize(10_000, 0);
    assert!(qtk_sanity_check(&b).is_ok());
}

/// A CIFF heap whose directory names itself `n` times (rawler would parse it n^10 times) or a
/// SensorInfo record claiming 65535 x 65535 pixels is refused; a plain heap passes.
#[test]
fn ciff_bombs_are_refused() {
    let heap = |records: &[[u8; 10]]| {
        let mut b = b"II\x1a\0\0\0HEAPCCDR\x02\0\x01\0\0\0\0\0\0\0\0\0".to_vec();
        b.extend([0u8; 6]); // value data: 6 bytes of sensor info
        b.extend((records.len() as u16).to_le_bytes());
        for r in records {
            b.extend(r);
        }
        b.extend(6u32.to_le_bytes()); // the directory follows the 6 value bytes
        b
    };
    let sub = |size: u32| {
        let mut r = [0u8; 10];
        r[..2].copy_from_slice(&0x300au16.to_le_bytes()); // a sub-heap: the whole heap again
        r[2..6].copy_from_slice(&size.to_le_bytes());
        r
    };
    let n = 40;
    let size = 6 + 2 + 10 * n as u32 + 4;
    let e = ciff_sanity_check(&heap(&vec![sub(size); n])).unwrap_err();
    assert!(e.contains("more than 4096 records"), "{e}");
    let mut sensor = [0u8; 10];
    sensor[..2].copy_from_slice(&0x1031u16.to_le_bytes());
    sensor[2..6].copy_from_slice(&6u32.to_le_bytes());
    let mut b = heap(&[sensor]);
    b[28..32].copy_from_slice(&[0xff, 0xff, 0xff, 0xff]);
    assert!(ciff_sanity_check(&b).unwrap_err().contains("65535 x 65535"));
    b[28..32].copy_from_slice(&[0x80, 0x08, 0xb0, 0x05]); // 2176 x 1456: not in 48 bytes
    assert!(ciff_sanity_check(&b).unwrap_err().contains("2176 x 1456 is implausibly large"));
    b[28..32].copy_from_slice(&[0x40, 0, 0x30, 0]); // 64 x 48
    assert!(ciff_sanity_check(&b).is_ok());
}

/// An ISO media box: big-endian size (header included), type, payload.
fn bmff_box(typ: &[u8; 4], payload: &[u8]) -> Vec<u8> {
    let mut b = (8 + payload.len() as u32).to_be_bytes().to_vec();
    b.extend(typ);
    b.extend(payload);
    b
}

/// EXIF JPEGs and ISO media files reach rawler readers that allocate what a count claims or
/// never return: refused, naming the file, before rawler runs.
#[test]
fn jpeg_and_iso_media_files_are_refused() {
    // `FF D8 FF E1` and one byte: rawler's JPEG reader retries the cut-off APP1 segment forever.
    let t = std::time::Instant::now();
    let e = refused(vec![0xff, 0xd8, 0xff, 0xe1, 0], "cut.nef");
    assert!(e.contains("a JPEG file (EXIF)") && t.elapsed().as_secs_f64() < 5.0, "{e}");
    // A JPEG without EXIF (JFIF) is no family of rawler's: it passes the check.
    assert!(check(&[0xff, 0xd8, 0xff, 0xe0, 0, 16]).is_ok());
    // moov > trak > mdia > minf > stbl > co64 claiming 2^32 - 1 offsets (a 34 GB allocation).
    let mut co64 = vec![0u8; 4];
    co64.extend(u32::MAX.to_be_bytes());
    let stbl = bmff_box(b"stbl", &bmff_box(b"co64", &co64));
    let moov = bmff_box(b"moov", &bmff_box(b"trak", &bmff_box(b"mdia", &bmff_box(b"minf", &stbl))));
    let e = refused(moov.clone(), "big.cr2");
    assert!(e.contains("ISO media (BMFF) file with a moov box at byte 0"), "{e}");
    // ... also behind an ftyp of another brand (rawler parses the boxes before the brand).
    let mut b = bmff_box(b"ftyp", b"isom\0\0\0\0isom");
    b.extend(&moov);
    assert!(refused(b, "v.mov").contains("moov box at byte 20"));
    // A 64-bit box size that wraps the offset round to 0: rawler's walk (without overflow
    // checks) would go back to the first box, for ever.
    let mut b = bmff_box(b"ftyp", b"isom\0\0\0\0");
    b.extend(1u32.to_be_bytes());
    b.extend(b"free");
    b.extend((u64::MAX - 15).to_be_bytes());
    let e = bmff_check(&b).unwrap_err();
    assert!(e.contains("box at byte 16 claims 18446744073709551600 bytes"), "{e}");
    // TIFF-based files are walked as BMFF too (as rawler does) and pass.
    assert!(bmff_check(&one_ifd_tiff(0)).is_ok() && bmff_check(&tiff(&[(256, 3, 1, 8)], 4096)).is_ok());
}

/// An MRW block length that rawler's 32-bit `len + 8` wraps to 0 (an endless walk in a release
/// build) or a data offset that wraps: refused.
#[test]
fn mrw_lengths_that_wrap_are_refused() {
    let mut mrw = b"\0MRM".to_vec();
    mrw.extend(64u32.to_be_bytes());
    mrw.extend(b"\0WBG");
    mrw.extend((u32::MAX - 7).to_be_bytes());
    mrw.resize(128, 0);
    let e = refused(mrw.clone(), "loop.mrw");
    assert!(e.contains("MRW block at byte 8 claims 4294967288 bytes"), "{e}");
    mrw[4..8].copy_from_slice(&(u32::MAX - 3).to_be_bytes());
    assert!(mrw_sanity_check(&mrw).unwrap_err().contains("MRW data offset 4294967292"));
}

/// Regression (the raw fuzz target, TIFF-based run): the 298-byte TIFF the fuzzer saved, whose
/// Make is "Phase One A/S" and whose IIQ makernote count (at byte 8 + the offset at byte 16)
/// asked rawler for 11.5 GB: the allocation aborted the process.
#[test]
fn iiq_makernote_count_is_checked() {
    let bytes = include_bytes!("../../fixtures/fuzz/iiq-makernote-11gb.raw");
    let e = decode_raw_bytes(bytes[1..].to_vec(), Path::new("big.iiq")).unwrap_err().to_string();
    assert!(e.starts_with("big.iiq: not a RAW file") && e.contains("IIQ makernote directory at byte 8 claims"), "{e}");
    let mut b = vec![0u8; 64];
    b[16..20].copy_from_slice(&24u32.to_le_bytes());
    b[32..36].copy_from_slice(&4u32.to_le_bytes()); // 4 entries of 16 bytes fit in 64
    assert!(iiq_makernote_check(&b).is_ok());
    b[32..36].copy_from_slice(&5u32.to_le_bytes());
    assert!(iiq_makernote_check(&b).unwrap_err().contains("at byte 32 claims 5 entries"));
}
