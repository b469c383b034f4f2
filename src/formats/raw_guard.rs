//! Allocation bounds for RAW decoding: rawler allocates the image a header claims (width x
//! height x 2 bytes) before it reads any pixel, and an allocation that fails aborts the process.
//! Each format family rawler dispatches to is checked here against the file's own size before
//! rawler runs: the samples a header claims must fit in the bytes the file has, at the best
//! compression that format's coding can reach ([`max_samples`]); a claim beyond that is one
//! error naming the file ([`super::raw::RawError::Decode`]). Formats whose headers penumbra does
//! not parse (Fujifilm RAF, Sigma X3F, Canon CR3) are refused up front ([`unchecked_format`]), as
//! are the EXIF JPEGs and ISO media files that rawler would parse unbounded (`jpeg_check`,
//! `bmff_check`).

/// Runs every family's check on the bytes of a RAW file (each passes files not of its family).
pub(crate) fn check(bytes: &[u8]) -> Result<(), String> {
    jpeg_check(bytes)
        .and_then(|()| bmff_check(bytes))
        .and_then(|()| tiff_sanity_check(bytes))
        .and_then(|()| ciff_sanity_check(bytes))
        .and_then(|()| qtk_sanity_check(bytes))
        .and_then(|()| mrw_sanity_check(bytes))
        .and_then(|()| ari_check(bytes))
}

/// EXIF JPEGs (`FF D8 FF E1`): rawler parses every one (to find a Konica Minolta DiMAGE G600,
/// the one camera it reads from a JPEG container), with a segment reader that retries a cut-off
/// APP1 segment forever (five bytes, `FF D8 FF E1` and one more, never return) and a TIFF reader
/// that allocates what the EXIF directory claims. Refused: a JPEG picture loads as one under its
/// `.jpg` name, and a G600 RAW can be converted to DNG.
fn jpeg_check(buf: &[u8]) -> Result<(), String> {
    if buf.starts_with(&[0xff, 0xd8, 0xff, 0xe1]) {
        return Err("a JPEG file (EXIF), which rawler reads only as a Konica Minolta DiMAGE G600 RAW and whose \
            JPEG reader can loop forever on a damaged one; name a picture .jpg to load it as a picture, or convert the RAW to DNG"
            .to_string());
    }
    Ok(())
}

/// ISO media (BMFF) files: rawler parses every file that no magic number claimed (TIFF-based
/// files included) as BMFF before it looks at the brand, and inside a `moov` box allocates the
/// sample tables (`stsz`, `stsc`, `stts`, `co64`: up to 2^32 entries of 16 bytes) that a count
/// claims. Walks the top-level boxes as rawler does and refuses a file in which rawler would
/// reach a `moov` box (a CR3 or a video: penumbra does not parse those), and a box size that
/// wraps rawler's offset round (an endless walk in a release build).
fn bmff_check(buf: &[u8]) -> Result<(), String> {
    // Files claimed by a magic number before rawler tries BMFF.
    if buf.get(..4).is_some_and(|m| matches!(m, b"\0MRM" | b"ARRI" | b"qktk" | b"qktn" | b"FOVb"))
        || buf.get(6..14) == Some(b"HEAPCCDR")
        || buf.starts_with(b"FUJIFILM")
    {
        return Ok(());
    }
    let u32_at = |o: u64| buf.get(o as usize..(o as usize).checked_add(4)?).map(|b| u32::from_be_bytes([b[0], b[1], b[2], b[3]]));
    let len = buf.len() as u64;
    let mut at = 0u64;
    while at < len {
        // Anything cut off here is an error in rawler's walk: nothing allocated.
        let (Some(size), Some(typ)) = (u32_at(at), u32_at(at + 4)) else { return Ok(()) };
        let size = match size {
            1 => match (u32_at(at + 8), u32_at(at + 12)) {
                (Some(hi), Some(lo)) => u64::from(hi) << 32 | u64::from(lo),
                _ => return Ok(()),
            },
            s => u64::from(s),
        };
        if &typ.to_be_bytes() == b"moov" {
            return Err(format!(
                "an ISO media (BMFF) file with a moov box at byte {at} (a Canon CR3 or a video), whose sample tables rawler \
                 allocates as claimed and penumbra cannot check before decoding; convert it to DNG"
            ));
        }
        // Every other top-level box is skipped: rawler seeks to its end and stops on no progress.
        let Some(end) = at.checked_add(size) else {
            return Err(format!("ISO media box at byte {at} claims {size} bytes, past the largest file offset (corrupt file)"));
        };
        if end == at {
            return Ok(());
        }
        at = end;
    }
    Ok(())
}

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

/// Largest image (pixels) accepted in a TIFF-based file: 2^30, far above
/// any camera sensor, far below what would exhaust memory by accident.
const MAX_TIFF_PIXELS: u64 = 1 << 30;

/// For TIFF-based files (`II`/`MM` header and TIFF magic: DNG, CR2, NEF, KDC,
/// ARW, RW2, ORF, ...) walks the
/// IFD chain, SubIFDs and the EXIF IFD the way rawler will, and rejects any
/// entry whose data would be larger than the whole file, and any image larger
/// than [`MAX_TIFF_PIXELS`]. Other files pass unchecked.
fn tiff_sanity_check(buf: &[u8]) -> Result<(), String> {
    let le = match buf.get(..2) {
        Some(b"II") => true,
        Some(b"MM") => false,
        _ => return Ok(()),
    };
    tiff_ifds_check(buf, le, None)
}

/// The walk of [`tiff_sanity_check`] on `buf` in the given byte order; `root` overrides the
/// header's first-IFD offset (and its magic check), for TIFF blocks embedded in other formats.
fn tiff_ifds_check(buf: &[u8], le: bool, root: Option<u32>) -> Result<(), String> {
    let u16_at = |o: usize| {
        buf.get(o..o + 2).map(|b| {
            if le {
                u16::from_le_bytes([b[0], b[1]])
            } else {
                u16::from_be_bytes([b[0], b[1]])
            }
        })
    };
    let u32_at = |o: usize| {
        buf.get(o..o + 4).map(|b| {
            if le {
                u32::from_le_bytes([b[0], b[1], b[2], b[3]])
            } else {
                u32::from_be_bytes([b[0], b[1], b[2], b[3]])
            }
        })
    };
    // TIFF magic 42; Panasonic RW2 0x55; Olympus ORF "RO"/"RS". (Canon CIFF
    // files also start with "II" but have 26 here.)
    if root.is_none() && !matches!(u16_at(2), Some(42 | 0x55 | 0x4f52 | 0x5352)) {
        return Ok(());
    }
    // Bytes per value of TIFF types 0..=13 (unknown types count as bytes).
    const SIZE: [u64; 14] = [1, 1, 1, 2, 4, 8, 1, 1, 2, 4, 8, 4, 8, 4];
    let len = buf.len() as u64;
    let embedded = root.is_some();
    let root = match root {
        Some(r) => r,
        None => u32_at(4).ok_or("TIFF header is truncated")?,
    };
    // rawler follows the chain of next-IFD pointers with no loop check: a chain that comes back
    // to a directory it has passed never ends (fuzzing found a file whose first IFD points to
    // itself: rawler looped, its memory growing, until killed). Real files chain a few IFDs.
    let mut chain = std::collections::HashSet::new();
    let mut at = root;
    while at != 0 {
        if !chain.insert(at) {
            return Err(format!("TIFF directory chain loops back to the directory at byte {at} (corrupt file)"));
        }
        if chain.len() > 256 {
            return Err("TIFF directory chain is more than 256 directories long (corrupt file)".to_string());
        }
        let Some(next) = u16_at(at as usize).and_then(|n| u32_at(at as usize + 2 + 12 * n as usize)) else {
            break; // the walk below says what is cut off
        };
        at = next;
    }
    let mut pending = vec![root];
    let mut seen = std::collections::HashSet::new();
    let mut phase_one = false;
    while let Some(offset) = pending.pop() {
        if offset == 0 || seen.len() >= 256 || !seen.insert(offset) {
            continue;
        }
        let ifd = offset as usize;
        let count = u16_at(ifd)
            .ok_or_else(|| format!("TIFF directory at byte {ifd} is beyond the end of the file ({len} bytes)"))?
            as usize;
        let (mut width, mut height, mut spp, mut compression, mut kdc) = (None, None, 1u64, 1u32, (None, None));
        for i in 0..count.min(4096) {
            let e = ifd + 2 + 12 * i;
            let (Some(tag), Some(typ), Some(n)) = (u16_at(e), u16_at(e + 2), u32_at(e + 4)) else {
                return Err(format!(
                    "TIFF directory at byte {ifd} is cut off by the end of the file ({len} bytes)"
                ));
            };
            let bytes = n as u64 * SIZE.get(typ as usize).copied().unwrap_or(1);
            if bytes > len {
                return Err(format!(
                    "TIFF tag {tag:#06x} claims {bytes} bytes of data, more than the whole file ({len} bytes)"
                ));
            }
            // The first value: inline when the values fit in 4 bytes, else at the offset given.
            let at = if bytes <= 4 { Some(e + 8) } else { u32_at(e + 8).map(|o| o as usize) };
            let value = at.and_then(|at| match typ {
                1 | 6 | 7 => buf.get(at).map(|&b| u32::from(b)),
                3 | 8 => u16_at(at).map(u32::from),
                _ => u32_at(at),
            });
            match (tag, n) {
                // Any count: rawler takes the first value (fuzzing found ImageWidth as 3 LONGs,
                // out of line, whose first is 16646173: a 699 GB allocation).
                (256, 1..) => width = value,
                (257, 1..) => height = value,
                (259, 1..) => compression = value.unwrap_or(1),
                (277, 1..) => spp = value.map_or(1, u64::from),
                (0xfd00, 1..) => kdc.0 = value,
                (0xfd01, 1..) => kdc.1 = value,
                (271, 1..) => {
                    let make = at.and_then(|a| buf.get(a..a.checked_add(n as usize)?)).unwrap_or_default();
                    phase_one |= make.starts_with(b"Phase One") || make.starts_with(b"Leaf");
                }
                (330 | 34665, 1) => pending.extend(value),
                (330, n) if typ == 4 || typ == 13 => {
                    let at = u32_at(e + 8).unwrap_or(0) as usize;
                    pending.extend((0..n.min(64) as usize).filter_map(|k| u32_at(at + 4 * k)));
                }
                _ => {}
            }
        }
        // The samples claimed must fit the file at the coding's best ratio (raw_guard).
        if let (Some(w), Some(h)) = (width, height) {
            check_claim("TIFF image", w.into(), h.into(), spp, len, max_samples_per_byte(compression), MAX_TIFF_PIXELS)?;
        }
        if let (Some(w), Some(h)) = kdc {
            check_kdc(w.into(), h.into(), len)?;
        }
        pending.extend(u32_at(ifd + 2 + 12 * count));
    }
    if phase_one && !embedded {
        iiq_makernote_check(buf)?;
    }
    Ok(())
}

/// Phase One and Leaf (IIQ) files, which rawler picks by Make: before anything else it reads the
/// makernote directory named at byte 16 and allocates 16 bytes for each entry its (little-endian)
/// count at byte 8 + that offset claims (fuzzing found a 298-byte TIFF naming Phase One whose
/// count asked for 11.5 GB). The entries must fit in the file.
fn iiq_makernote_check(buf: &[u8]) -> Result<(), String> {
    let u32_at = |o: u64| buf.get(o as usize..(o as usize).checked_add(4)?).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as u64);
    let Some(dir) = u32_at(16).map(|o| o + 8) else { return Ok(()) }; // rawler says it is cut off
    let Some(count) = u32_at(dir) else { return Ok(()) };
    if count * 16 > buf.len() as u64 {
        return Err(format!(
            "IIQ makernote directory at byte {dir} claims {count} entries, more than the whole file ({} bytes; corrupt file)",
            buf.len()
        ));
    }
    Ok(())
}

/// Largest side (pixels) accepted from a CRW or QuickTake header: no camera recording these
/// formats exceeds 4000 pixels on a side (QuickTake: 640 x 480).
const MAX_HEADER_SIDE: u64 = 16384;

/// Canon CIFF (CRW) files: rawler walks the heap tree (sub-heaps up to 10 deep, every record of
/// a sub-heap parsed again wherever it points, so a directory naming itself many times costs
/// records^10) and allocates the SensorInfo width x height before decoding. Walks the tree the
/// way rawler does and refuses more than 4096 records in all, records outside the file, and a
/// sensor larger than [`MAX_HEADER_SIDE`] on a side. (Written after the QuickTake finding below,
/// for the same kind of header; not itself found by the fuzzer.)
fn ciff_sanity_check(buf: &[u8]) -> Result<(), String> {
    if buf.get(6..14) != Some(b"HEAPCCDR") {
        return Ok(());
    }
    let u16_at = |o: usize| buf.get(o..o + 2).map(|b| u16::from_le_bytes([b[0], b[1]]) as usize);
    let u32_at = |o: usize| buf.get(o..o + 4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize);
    let start = u32_at(2).ok_or("CIFF header is truncated")?;
    let mut pending = vec![(start, buf.len(), 1u32)];
    let mut records = 0usize;
    while let Some((start, end, depth)) = pending.pop() {
        let bad = || format!("CIFF heap at bytes {start}..{end} is cut off or points outside the file ({} bytes)", buf.len());
        let dir = end.checked_sub(4).and_then(u32_at).and_then(|v| start.checked_add(v)).ok_or_else(bad)?;
        let count = u16_at(dir).ok_or_else(bad)?;
        records += count;
        if records > 4096 {
            return Err("CIFF directories hold more than 4096 records in all (corrupt file)".to_string());
        }
        for i in 0..count {
            let e = dir + 2 + 10 * i;
            let p = u16_at(e).ok_or_else(bad)?;
            let (size, offset) = match p & 0xc000 {
                0x0000 => (u32_at(e + 2).ok_or_else(bad)?, u32_at(e + 6).ok_or_else(bad)?.checked_add(start).ok_or_else(bad)?),
                0x4000 => (8, e + 2),
                _ => continue, // rawler refuses it
            };
            let data_end = offset.checked_add(size).filter(|&x| x <= buf.len()).ok_or_else(bad)?;
            if (p & 0x3800 == 0x2800 || p & 0x3800 == 0x3000) && depth < 10 {
                pending.push((offset, data_end, depth + 1));
            } else if p & 0x3fff == 0x1031 && size >= 6 {
                let (w, h) = (u16_at(offset + 2).unwrap_or(0) as u64, u16_at(offset + 4).unwrap_or(0) as u64);
                if w > MAX_HEADER_SIDE || h > MAX_HEADER_SIDE {
                    return Err(format!("CRW sensor size {w} x {h} is implausibly large (corrupt header?)"));
                }
                // Canon's CRW coding: at best two codes per 8 x 8 block, 256 samples a byte.
                check_claim("CRW sensor", w, h, 1, buf.len() as u64, Some(256), MAX_TIFF_PIXELS)?;
            }
        }
    }
    Ok(())
}

/// Minolta MRW files: rawler parses the TIFF block (TTW) inside with the same TIFF reader, whose
/// value allocations [`tiff_sanity_check`] guards (fuzzing found a 520-byte MRW whose TIFF entry
/// claimed 9.4 GB), and allocates the PRD block's height x width. Walks the blocks as rawler does.
fn mrw_sanity_check(buf: &[u8]) -> Result<(), String> {
    if !buf.starts_with(b"\0MRM") {
        return Ok(());
    }
    let u32_at = |o: usize| buf.get(o..o + 4).map(|b| u32::from_be_bytes([b[0], b[1], b[2], b[3]]) as usize);
    let u16_at = |o: usize| buf.get(o..o + 2).map(|b| u16::from_be_bytes([b[0], b[1]]) as u64);
    // rawler adds 8 to the header's data offset and to each block's length in 32 bits: a value
    // that wraps round walks the blocks differently (a length of 2^32 - 8 makes no progress, an
    // endless loop in a release build).
    let wraps = |v: usize| v > u32::MAX as usize - 8;
    let data_offset = u32_at(4).ok_or("MRW header is truncated")?;
    if wraps(data_offset) {
        return Err(format!("MRW data offset {data_offset} is implausibly large (corrupt header?)"));
    }
    let data_offset = data_offset + 8;
    // Without a TTW block rawler reads the TIFF directory at byte 8 of the file itself.
    let mut tiff_at = 0usize;
    let mut at = 8usize;
    while at.saturating_add(20) < data_offset {
        let (Some(tag), Some(len)) = (u32_at(at), u32_at(at + 4)) else { break };
        if wraps(len) {
            return Err(format!("MRW block at byte {at} claims {len} bytes, more than the whole file (corrupt file)"));
        }
        match tag {
            0x505244 => {
                let (h, w) = (u16_at(at + 16).unwrap_or(0), u16_at(at + 18).unwrap_or(0));
                if w.max(h) > MAX_HEADER_SIDE {
                    return Err(format!("MRW image size {w} x {h} is implausibly large (corrupt header?)"));
                }
                // MRW data is uncompressed, 12 or 16 bits a sample.
                check_claim("MRW image", w, h, 1, buf.len() as u64, Some(1), MAX_TIFF_PIXELS)?;
            }
            0x545457 => tiff_at = at + 8,
            _ => {}
        }
        at = at.saturating_add(len.saturating_add(8));
    }
    let block = buf.get(tiff_at..).unwrap_or_default();
    tiff_ifds_check(block, false, Some(8)).map_err(|e| format!("in its TIFF block: {e}"))
}

/// Apple QuickTake (QTK) files: rawler allocates the height x width of the header (two
/// big-endian u16 at byte 544) before decoding. Fuzzing found a 54 KB file claiming 37623 x 62895
/// pixels, a 4.7 GB allocation; refuse more than [`MAX_HEADER_SIDE`] on a side.
fn qtk_sanity_check(buf: &[u8]) -> Result<(), String> {
    if !(buf.starts_with(b"qktk") || buf.starts_with(b"qktn")) {
        return Ok(());
    }
    let Some(d) = buf.get(544..548) else { return Ok(()) }; // rawler says it is truncated
    let (h, w) = (u16::from_be_bytes([d[0], d[1]]) as u64, u16::from_be_bytes([d[2], d[3]]) as u64);
    if w.max(h) > MAX_HEADER_SIDE {
        return Err(format!("QuickTake image size {w} x {h} is implausibly large (the cameras record 640 x 480; corrupt header?)"));
    }
    // QuickTake 100 and 150 codings spend bits on every pixel: 32 samples a byte at best.
    check_claim("QuickTake image", w, h, 1, buf.len() as u64, Some(32), MAX_TIFF_PIXELS)?;
    Ok(())
}

#[cfg(test)]
#[path = "raw_guard_tests.rs"]
mod tests;
