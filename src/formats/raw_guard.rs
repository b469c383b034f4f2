//! Allocation bounds for RAW decoding: rawler allocates the image a header claims (width x
//! height x 2 bytes) before it reads any pixel, and an allocation that fails aborts the process.
//! Each format family rawler dispatches to is checked here against the file's own size before
//! rawler runs: the samples a header claims must fit in the bytes the file has, at the best
//! compression that format's coding can reach ([`max_samples`]); a claim beyond that is one
//! error naming the file ([`super::raw::RawError::Decode`]). Formats whose headers penumbra does
//! not parse (Fujifilm RAF, Sigma X3F, Canon CR3) are refused up front ([`unchecked_format`]).

/// Samples per byte of file that a coding can reach at best, by TIFF compression code:
/// * uncompressed (1) and the vendors' lossless codes (Nikon, Sony, Pentax, Samsung, Panasonic,
///   Olympus data labelled 1, Kodak): entropy or fixed-rate codes spend at least a bit per
///   sample; 32 a byte (a quarter bit a sample) leaves room for run-length tricks;
/// * JPEG (6, 7, 34892: lossless or lossy): at best one DC code and one end-of-block code, two
///   bits, per 8 x 8 block, i.e. 256 samples a byte;
/// * Deflate (8, 32946): zlib's largest ratio is 1032 : 1, and a sample is at least a byte;
/// * JPEG XL (52546) can code a flat image in a few bytes: no ratio; only the absolute cap holds.
pub fn max_samples_per_byte(compression: u32) -> Option<u64> {
    match compression {
        6 | 7 | 34892 => Some(256),
        8 | 32946 => Some(1032),
        52546 => None,
        _ => Some(32),
    }
}

/// Largest sample count a header of this family may claim for a file of `file_len` bytes:
/// `file_len` x `per_byte`, never above `cap`.
pub fn max_samples(file_len: u64, per_byte: Option<u64>, cap: u64) -> u64 {
    per_byte.map_or(cap, |r| file_len.saturating_mul(r).min(cap))
}

/// Checks one claim: `what` (e.g. "TIFF image") of `w` x `h` x `spp` samples in a file of
/// `file_len` bytes against [`max_samples`].
pub fn check_claim(what: &str, w: u64, h: u64, spp: u64, file_len: u64, per_byte: Option<u64>, cap: u64) -> Result<(), String> {
    let samples = w.saturating_mul(h).saturating_mul(spp.max(1));
    let limit = max_samples(file_len, per_byte, cap);
    if samples > limit {
        let why = match per_byte {
            Some(r) if file_len.saturating_mul(r) < cap => format!("a {file_len}-byte file holds at most {limit} samples even at {r} samples a byte"),
            _ => format!("more than {cap} samples, far above any camera"),
        };
        return Err(format!("{what} size {w} x {h} is implausibly large: {samples} samples, but {why} (corrupt header?)"));
    }
    Ok(())
}

/// Kodak KDC: rawler decodes `(KdcWidth + 80) x (KdcLength + 70)` uncompressed 12-bit samples,
/// so the file must hold 1.5 bytes for each.
pub fn check_kdc(kdc_w: u64, kdc_h: u64, file_len: u64) -> Result<(), String> {
    let (w, h) = (kdc_w.saturating_add(80), kdc_h.saturating_add(70));
    let need = w.saturating_mul(h).saturating_mul(3) / 2;
    if need > file_len {
        return Err(format!("KDC image size {w} x {h} needs {need} bytes of 12-bit samples, more than the whole file ({file_len} bytes; corrupt header?)"));
    }
    Ok(())
}

/// ARRI (ARI): a little-endian header with width at byte 20 and height at byte 24, then 12-bit
/// uncompressed samples.
pub fn ari_check(buf: &[u8]) -> Result<(), String> {
    if !buf.starts_with(b"ARRI") {
        return Ok(());
    }
    let u32_at = |o: usize| buf.get(o..o + 4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as u64);
    let (Some(w), Some(h)) = (u32_at(20), u32_at(24)) else { return Err("ARRI header is truncated".to_string()) };
    let need = w.saturating_mul(h).saturating_mul(3) / 2;
    if need > buf.len() as u64 {
        return Err(format!("ARRI image size {w} x {h} needs {need} bytes of 12-bit samples, more than the whole file ({} bytes; corrupt header?)", buf.len()));
    }
    Ok(())
}

/// Formats rawler decodes whose headers penumbra does not check: the name of the format, to be
/// refused before rawler allocates what the header says.
pub fn unchecked_format(buf: &[u8]) -> Option<&'static str> {
    if buf.starts_with(b"FUJIFILM") {
        Some("a Fujifilm RAF")
    } else if buf.starts_with(b"FOVb") {
        Some("a Sigma X3F")
    } else if buf.get(4..12) == Some(b"ftypcrx ") {
        Some("a Canon CR3")
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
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
}
