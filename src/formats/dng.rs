//! A minimal hand-written DNG writer for [`CfaFrame`]s (e.g. simulated sensor
//! frames), readable by rawler and therefore by [`decode_raw`].
//!
//! The file is a little-endian TIFF with a single IFD holding the whole frame
//! as one uncompressed strip of 16-bit CFA samples
//! (PhotometricInterpretation 32803), with the DNG tags a raw decoder needs:
//! DNGVersion 1.4, CFARepeatPatternDim / CFAPattern, BlackLevelRepeatDim /
//! BlackLevel (per 2x2 position), WhiteLevel, ColorMatrix1 (identity),
//! AsShotNeutral, Make / Model and UniqueCameraModel `"penumbra simulator"`.
//! There is no ActiveArea or DefaultCrop: the whole image is the visible area.
//!
//! Round trip: `decode_raw(write_dng(frame))` gives back the same size,
//! samples, CFA pattern, black levels, white level (bit-exact) and camera
//! string, provided the black levels are multiples of 1/256 (integers are
//! stored as SHORT, others as RATIONAL with denominator 256).
//!
//! [`decode_raw`]: crate::formats::raw::decode_raw

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::formats::raw::{CfaFrame, RawError};

/// UniqueCameraModel written into every DNG.
pub const UNIQUE_CAMERA_MODEL: &str = "penumbra simulator";

/// A TIFF field value.
enum Value {
    Byte(Vec<u8>),
    Ascii(String),
    Short(Vec<u16>),
    Long(Vec<u32>),
    Rational(Vec<(u32, u32)>),
    SRational(Vec<(i32, i32)>),
}

impl Value {
    /// TIFF field type code and number of values.
    fn type_and_count(&self) -> (u16, u32) {
        match self {
            Value::Byte(v) => (1, v.len() as u32),
            Value::Ascii(s) => (2, s.len() as u32 + 1),
            Value::Short(v) => (3, v.len() as u32),
            Value::Long(v) => (4, v.len() as u32),
            Value::Rational(v) => (5, v.len() as u32),
            Value::SRational(v) => (10, v.len() as u32),
        }
    }

    /// Little-endian bytes of the value.
    fn bytes(&self) -> Vec<u8> {
        let mut out = Vec::new();
        match self {
            Value::Byte(v) => out.extend_from_slice(v),
            Value::Ascii(s) => {
                out.extend_from_slice(s.as_bytes());
                out.push(0);
            }
            Value::Short(v) => v.iter().for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
            Value::Long(v) => v.iter().for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
            Value::Rational(v) => v.iter().for_each(|(n, d)| {
                out.extend_from_slice(&n.to_le_bytes());
                out.extend_from_slice(&d.to_le_bytes());
            }),
            Value::SRational(v) => v.iter().for_each(|(n, d)| {
                out.extend_from_slice(&n.to_le_bytes());
                out.extend_from_slice(&d.to_le_bytes());
            }),
        }
        out
    }
}

// TIFF / DNG tag numbers.
const NEW_SUBFILE_TYPE: u16 = 254;
const IMAGE_WIDTH: u16 = 256;
const IMAGE_LENGTH: u16 = 257;
const BITS_PER_SAMPLE: u16 = 258;
const COMPRESSION: u16 = 259;
const PHOTOMETRIC: u16 = 262;
const MAKE: u16 = 271;
const MODEL: u16 = 272;
const STRIP_OFFSETS: u16 = 273;
const ORIENTATION: u16 = 274;
const SAMPLES_PER_PIXEL: u16 = 277;
const ROWS_PER_STRIP: u16 = 278;
const STRIP_BYTE_COUNTS: u16 = 279;
const PLANAR_CONFIGURATION: u16 = 284;
const SOFTWARE: u16 = 305;
const SAMPLE_FORMAT: u16 = 339;
const CFA_REPEAT_PATTERN_DIM: u16 = 33421;
const CFA_PATTERN: u16 = 33422;
const DNG_VERSION: u16 = 50706;
const DNG_BACKWARD_VERSION: u16 = 50707;
const UNIQUE_CAMERA_MODEL_TAG: u16 = 50708;
const CFA_PLANE_COLOR: u16 = 50710;
const CFA_LAYOUT: u16 = 50711;
const BLACK_LEVEL_REPEAT_DIM: u16 = 50713;
const BLACK_LEVEL: u16 = 50714;
const WHITE_LEVEL: u16 = 50717;
const COLOR_MATRIX_1: u16 = 50721;
const AS_SHOT_NEUTRAL: u16 = 50728;
const CALIBRATION_ILLUMINANT_1: u16 = 50778;

/// Splits `"Make Model words"` into Make and Model so that rawler's
/// `"{make} {model}"` gives the same string back.
fn make_and_model(camera: &str) -> (String, String) {
    let camera = camera.trim();
    let camera = if camera.is_empty() { UNIQUE_CAMERA_MODEL } else { camera };
    match camera.split_once(' ') {
        Some((make, model)) => (make.to_string(), model.trim().to_string()),
        None => (camera.to_string(), String::new()),
    }
}

/// BlackLevel tag value (per 2x2 position, row-major) for the frame.
fn black_level_value(frame: &CfaFrame) -> Result<Value, String> {
    let mut by_position = [0.0f64; 4];
    for r in 0..2 {
        for c in 0..2 {
            by_position[r * 2 + c] = frame.black_level[frame.cfa[r][c] as usize];
        }
    }
    for &b in &by_position {
        if !(b.is_finite() && b >= 0.0 && b < frame.white_level) {
            return Err(format!(
                "black level {b} must be finite, >= 0 and below the white level {}",
                frame.white_level
            ));
        }
    }
    if by_position.iter().all(|b| b.fract() == 0.0 && *b <= u16::MAX as f64) {
        Ok(Value::Short(by_position.map(|b| b as u16).to_vec()))
    } else {
        Ok(Value::Rational(
            by_position.map(|b| ((b * 256.0).round() as u32, 256)).to_vec(),
        ))
    }
}

/// Builds the complete DNG file in memory.
fn dng_bytes(frame: &CfaFrame) -> Result<Vec<u8>, String> {
    frame.validate()?;
    let white = frame.white_level;
    if !(white.fract() == 0.0 && (1.0..=65535.0).contains(&white)) {
        return Err(format!("white level {white} must be an integer in 1..=65535"));
    }
    let strip_bytes = frame.data.len() as u64 * 2;
    if strip_bytes > u32::MAX as u64 / 2 {
        return Err(format!(
            "frame {}x{} is too large for a single-strip TIFF",
            frame.width, frame.height
        ));
    }
    let (make, model) = make_and_model(&frame.camera);
    // DNG CFAPattern uses 0=R 1=G 2=B: both greens are 1.
    let pattern: Vec<u8> = frame
        .cfa
        .iter()
        .flatten()
        .map(|&c| if c == 3 { 1 } else { c })
        .collect();
    let identity: Vec<(i32, i32)> = (0..9).map(|i| (if i % 4 == 0 { 1 } else { 0 }, 1)).collect();

    // Entries sorted by tag, as TIFF requires. StripOffsets is patched below.
    let mut entries: Vec<(u16, Value)> = vec![
        (NEW_SUBFILE_TYPE, Value::Long(vec![0])),
        (IMAGE_WIDTH, Value::Long(vec![frame.width as u32])),
        (IMAGE_LENGTH, Value::Long(vec![frame.height as u32])),
        (BITS_PER_SAMPLE, Value::Short(vec![16])),
        (COMPRESSION, Value::Short(vec![1])),
        (PHOTOMETRIC, Value::Short(vec![32803])),
        (MAKE, Value::Ascii(make)),
        (MODEL, Value::Ascii(model)),
        (STRIP_OFFSETS, Value::Long(vec![0])),
        (ORIENTATION, Value::Short(vec![1])),
        (SAMPLES_PER_PIXEL, Value::Short(vec![1])),
        (ROWS_PER_STRIP, Value::Long(vec![frame.height as u32])),
        (STRIP_BYTE_COUNTS, Value::Long(vec![strip_bytes as u32])),
        (PLANAR_CONFIGURATION, Value::Short(vec![1])),
        (SOFTWARE, Value::Ascii("penumbra".to_string())),
        (SAMPLE_FORMAT, Value::Short(vec![1])),
        (CFA_REPEAT_PATTERN_DIM, Value::Short(vec![2, 2])),
        (CFA_PATTERN, Value::Byte(pattern)),
        (DNG_VERSION, Value::Byte(vec![1, 4, 0, 0])),
        (DNG_BACKWARD_VERSION, Value::Byte(vec![1, 1, 0, 0])),
        (UNIQUE_CAMERA_MODEL_TAG, Value::Ascii(UNIQUE_CAMERA_MODEL.to_string())),
        (CFA_PLANE_COLOR, Value::Byte(vec![0, 1, 2])),
        (CFA_LAYOUT, Value::Short(vec![1])),
        (BLACK_LEVEL_REPEAT_DIM, Value::Short(vec![2, 2])),
        (BLACK_LEVEL, black_level_value(frame)?),
        (WHITE_LEVEL, Value::Long(vec![white as u32])),
        (COLOR_MATRIX_1, Value::SRational(identity)),
        (AS_SHOT_NEUTRAL, Value::Rational(vec![(1, 1); 3])),
        (CALIBRATION_ILLUMINANT_1, Value::Short(vec![21])),
    ];
    debug_assert!(entries.windows(2).all(|w| w[0].0 < w[1].0));

    // Layout: header (8) | IFD | out-of-line values | strip.
    let ifd_size = 2 + 12 * entries.len() + 4;
    let extra_size: usize = entries
        .iter()
        .map(|(_, v)| v.bytes().len())
        .filter(|&n| n > 4)
        .map(|n| n + (n & 1))
        .sum();
    let strip_offset = 8 + ifd_size + extra_size;
    let strip_offset = strip_offset + (strip_offset & 1);
    if let Some((_, v)) = entries.iter_mut().find(|(t, _)| *t == STRIP_OFFSETS) {
        *v = Value::Long(vec![strip_offset as u32]);
    }

    let mut out = Vec::with_capacity(strip_offset + strip_bytes as usize);
    out.extend_from_slice(b"II");
    out.extend_from_slice(&42u16.to_le_bytes());
    out.extend_from_slice(&8u32.to_le_bytes());
    out.extend_from_slice(&(entries.len() as u16).to_le_bytes());
    let mut extra = Vec::with_capacity(extra_size);
    for (tag, value) in &entries {
        let (ty, count) = value.type_and_count();
        let bytes = value.bytes();
        out.extend_from_slice(&tag.to_le_bytes());
        out.extend_from_slice(&ty.to_le_bytes());
        out.extend_from_slice(&count.to_le_bytes());
        if bytes.len() <= 4 {
            let mut inline = [0u8; 4];
            inline[..bytes.len()].copy_from_slice(&bytes);
            out.extend_from_slice(&inline);
        } else {
            let offset = 8 + ifd_size + extra.len();
            out.extend_from_slice(&(offset as u32).to_le_bytes());
            extra.extend_from_slice(&bytes);
            if extra.len() & 1 == 1 {
                extra.push(0);
            }
        }
    }
    out.extend_from_slice(&0u32.to_le_bytes()); // no next IFD
    out.extend_from_slice(&extra);
    out.resize(strip_offset, 0);
    for v in &frame.data {
        out.extend_from_slice(&v.to_le_bytes());
    }
    Ok(out)
}

/// Writes `frame` as an uncompressed 16-bit CFA DNG to `path`, atomically:
/// the bytes go to a temporary file in the same directory, which is synced
/// and then renamed over `path`, so readers never see a partial file.
///
/// Fails with [`RawError::InvalidFrame`] if the frame is inconsistent (see
/// [`CfaFrame::validate`]), the white level is not an integer in
/// `1..=65535`, or a black level is negative or not below the white level;
/// with [`RawError::Write`] on I/O errors (the temporary file is removed).
pub fn write_dng(path: &Path, frame: &CfaFrame) -> Result<(), RawError> {
    let bytes = dng_bytes(frame).map_err(|reason| RawError::InvalidFrame {
        path: path.to_owned(),
        reason,
    })?;
    let tmp = temp_path(path);
    let result = (|| {
        let mut file = std::fs::File::create(&tmp)?;
        file.write_all(&bytes)?;
        file.sync_all()?;
        drop(file);
        std::fs::rename(&tmp, path)
    })();
    result.map_err(|source| {
        let _ = std::fs::remove_file(&tmp);
        RawError::Write {
            path: path.to_owned(),
            source,
        }
    })
}

/// A temporary file name next to `path`, unique within this process.
fn temp_path(path: &Path) -> PathBuf {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let name = path
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "frame.dng".to_string());
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    dir.join(format!(".{name}.{}.{n}.tmp", std::process::id()))
}
