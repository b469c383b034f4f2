//! Integration tests for `penumbra::formats::{raw, dng}`:
//! * real camera files decoded by rawler agree with LibRaw 0.22 (reference
//!   values in `../shared/data/raw/libraw-reference.json`, skipped with a
//!   printed reason when that directory is absent);
//! * DNG write -> decode round trips are bit-exact;
//! * bad inputs give a one-line error naming the file, never a panic.

use std::path::{Path, PathBuf};

use penumbra::formats::dng::write_dng;
use penumbra::formats::raw::{CfaFrame, RawError, bayer_from_rgb, decode_raw};

// ---------------------------------------------------------------------------
// Helpers.

/// The shared RAW test data directory, or `None` (with a printed reason).
fn raw_data_dir() -> Option<PathBuf> {
    let dir = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/raw"));
    if dir.join("libraw-reference.json").is_file() {
        Some(dir)
    } else {
        eprintln!(
            "SKIP: {} (with libraw-reference.json) is absent; real-file checks not run",
            dir.display()
        );
        None
    }
}

/// A scratch directory removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> TempDir {
        let dir = std::env::temp_dir().join(format!("penumbra-raw-formats-{}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }
    fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// LibRaw's reference decoding of one file.
struct Reference {
    width: usize,
    height: usize,
    black: [f64; 4],
    white: f64,
    pattern: [[u8; 2]; 2],
    mean: f64,
    sum: u64,
    first_row_16: Vec<u16>,
    center_8x8: Vec<Vec<u16>>,
}

fn reference(dir: &Path, name: &str) -> Reference {
    let text = std::fs::read_to_string(dir.join("libraw-reference.json")).unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    let r = &json[name];
    let u = |v: &serde_json::Value| v.as_u64().unwrap_or_else(|| panic!("{name}: not an integer: {v}"));
    let list = |v: &serde_json::Value| v.as_array().unwrap().iter().map(|x| u(x) as u16).collect::<Vec<u16>>();
    let black = list(&r["black"]);
    let pattern = r["pattern"].as_array().unwrap();
    let pat = |i: usize, j: usize| u(&pattern[i][j]) as u8;
    Reference {
        width: u(&r["width"]) as usize,
        height: u(&r["height"]) as usize,
        black: std::array::from_fn(|c| black[c] as f64),
        white: u(&r["white"]) as f64,
        pattern: [[pat(0, 0), pat(0, 1)], [pat(1, 0), pat(1, 1)]],
        mean: r["mean"].as_f64().unwrap(),
        sum: u(&r["sum"]),
        first_row_16: list(&r["first_row_16"]),
        center_8x8: r["center_8x8"].as_array().unwrap().iter().map(list).collect(),
    }
}

/// How our samples must relate to LibRaw's.
#[derive(Clone, Copy)]
enum Samples {
    /// Bit-identical.
    Exact,
    /// rawler's Kodak RADC decoder dithers its output curve, see [`dc50_dither`].
    Dc50Dither,
}

/// Decodes `name` and checks every number LibRaw gave for it.
fn check_against_libraw(name: &str, camera: &str, samples: Samples) -> Option<CfaFrame> {
    let dir = raw_data_dir()?;
    let want = reference(&dir, name);
    let frame = decode_raw(&dir.join(name)).unwrap_or_else(|e| panic!("{e}"));

    assert_eq!(
        (frame.width, frame.height),
        (want.width, want.height),
        "{name}: visible size"
    );
    assert_eq!(frame.data.len(), want.width * want.height);
    assert_eq!(
        frame.black_level, want.black,
        "{name}: black level per channel (R, G, B, G2)"
    );
    assert_eq!(frame.white_level, want.white, "{name}: white level");
    assert_eq!(frame.cfa, want.pattern, "{name}: CFA pattern");
    assert_eq!(frame.camera, camera, "{name}: camera");

    // The listed samples: row 0, and the 8x8 block at (height/2, width/2).
    let (r0, c0) = (frame.height / 2, frame.width / 2);
    let mut pairs: Vec<(u16, u16)> = frame.data[..16]
        .iter()
        .copied()
        .zip(want.first_row_16.iter().copied())
        .collect();
    for (i, want_row) in want.center_8x8.iter().enumerate() {
        let start = (r0 + i) * frame.width + c0;
        pairs.extend(
            frame.data[start..start + 8]
                .iter()
                .copied()
                .zip(want_row.iter().copied()),
        );
    }
    assert_eq!(pairs.len(), 16 + 64);
    let sum: u64 = frame.data.iter().map(|&v| v as u64).sum();
    let mean = sum as f64 / frame.data.len() as f64;
    match samples {
        Samples::Exact => {
            let ours: Vec<u16> = pairs.iter().map(|p| p.0).collect();
            let theirs: Vec<u16> = pairs.iter().map(|p| p.1).collect();
            assert_eq!(ours, theirs, "{name}: row 0 [..16] then the 8x8 block at ({r0}, {c0})");
            // The sum is an exact integer: exact match. The mean is that sum
            // over the count, computed in double precision by numpy.
            assert_eq!(sum, want.sum, "{name}: sum of visible CFA values");
            assert!(
                (mean - want.mean).abs() <= 1e-12 * want.mean,
                "{name}: mean {mean} vs LibRaw {}",
                want.mean
            );
        }
        Samples::Dc50Dither => dc50_dither(name, &frame, &pairs, sum, &want),
    }
    Some(frame)
}

/// Kodak DC50 (RADC): LibRaw maps the decoded 12-bit values `x` through
/// dcraw's curve (points 0:0 1280:1344 2320:3616 3328:8000 4095:16383) and
/// stores `curve[x]`; rawler 0.8 applies the same curve through a dithering
/// lookup (`LookupTable::dither`): `base + ((delta * (rand & 2047) + 1024) >> 12)`
/// with `delta = curve[x+1] - curve[x-1]`, `base = curve[x] - (delta + 2) / 4`.
/// So each of our samples must lie in that envelope around LibRaw's value,
/// and the sum must differ from LibRaw's by the dither's expected offset.
fn dc50_dither(name: &str, frame: &CfaFrame, pairs: &[(u16, u16)], sum: u64, want: &Reference) {
    let pt: [(usize, f32); 6] = [
        (0, 0.0),
        (1280, 1344.0),
        (2320, 3616.0),
        (3328, 8000.0),
        (4095, 16383.0),
        (65535, 16383.0),
    ];
    let mut curve = vec![0i64; 65536];
    for i in 1..pt.len() {
        let ((x0, y0), (x1, y1)) = (pt[i - 1], pt[i]);
        for (x, slot) in curve.iter_mut().enumerate().take(x1 + 1).skip(x0) {
            let t = (x - x0) as f32 / (x1 - x0) as f32;
            *slot = (t * (y1 - y0) + y0 + 0.5) as i64;
        }
    }
    // Dither offsets (ours - LibRaw's) possible for pre-curve value x:
    // (min, max, mean, variance) over the 2048 values of `rand & 2047`.
    let stats: Vec<(i64, i64, f64, f64)> = (0..4096)
        .map(|x: usize| {
            let (lower, upper) = (curve[x.saturating_sub(1)], curve[x + 1]);
            let delta = upper - lower;
            let base = if curve[x] == 0 { 0 } else { curve[x] - (delta + 2) / 4 };
            let offs: Vec<i64> = (0..2048)
                .map(|u| base + ((delta * u + 1024) >> 12) - curve[x])
                .collect();
            let mean = offs.iter().sum::<i64>() as f64 / 2048.0;
            let var = offs.iter().map(|&o| (o as f64 - mean).powi(2)).sum::<f64>() / 2048.0;
            (*offs.iter().min().unwrap(), *offs.iter().max().unwrap(), mean, var)
        })
        .collect();
    let mut exact = 0;
    for (i, &(ours, theirs)) in pairs.iter().enumerate() {
        let x = (0..4096)
            .find(|&x| curve[x] == theirs as i64)
            .unwrap_or_else(|| panic!("{name}: LibRaw value {theirs} is not on the curve"));
        let (lo, hi, _, _) = stats[x];
        let d = ours as i64 - theirs as i64;
        assert!(
            lo <= d && d <= hi,
            "{name}: sample {i}: ours {ours}, LibRaw {theirs}, outside the dither envelope {lo}..={hi}"
        );
        exact += (d == 0) as usize;
    }
    eprintln!(
        "{name}: {exact} of {} listed samples bit-identical to LibRaw, the rest within the dither envelope",
        pairs.len()
    );
    assert!(exact >= 10, "{name}: only {exact} identical samples");

    // Expected sum difference: the mean dither offset at each pixel's
    // pre-curve value x. We only know x to within the dither (we recover it
    // as the x whose curve value is nearest ours) and the mean offset jumps
    // between neighbouring x with the curve's rounding, so average it over
    // x-8..=x+8. Tolerance: 5 sigma, sigma from the sum of the offsets'
    // variances (sigma is about 570 here, the expected difference about
    // -103800 and the observed one -102648, i.e. 2 sigma off).
    let mut inverse = vec![0usize; 16384];
    let mut x = 0;
    for (v, slot) in inverse.iter_mut().enumerate() {
        while x < 4095 && (curve[x + 1] - v as i64).abs() <= (curve[x] - v as i64).abs() {
            x += 1;
        }
        *slot = x;
    }
    let smooth: Vec<(f64, f64)> = (0..4096usize)
        .map(|x| {
            let window = &stats[x.saturating_sub(8)..(x + 9).min(4096)];
            let n = window.len() as f64;
            (
                window.iter().map(|s| s.2).sum::<f64>() / n,
                window.iter().map(|s| s.3).sum::<f64>() / n,
            )
        })
        .collect();
    let (mut expected, mut variance) = (0.0, 0.0);
    for &v in &frame.data {
        let (m, var) = smooth[inverse[v as usize]];
        expected += m;
        variance += var;
    }
    let actual = sum as f64 - want.sum as f64;
    let tolerance = 5.0 * variance.sqrt();
    eprintln!(
        "{name}: sum {sum} vs LibRaw {}: difference {actual}, dither predicts {expected:.1} +- {tolerance:.1} (5 sigma)",
        want.sum
    );
    assert!(
        (actual - expected).abs() <= tolerance,
        "{name}: sum differs from LibRaw's by {actual}, dither predicts {expected:.1} +- {tolerance:.1}"
    );
    assert!(
        expected.abs() > 10.0 * tolerance,
        "the check must be able to tell dithered from undithered data"
    );
    let mean = sum as f64 / frame.data.len() as f64;
    assert!(
        (mean - want.mean - expected / frame.data.len() as f64).abs() < 0.01,
        "{name}: mean {mean} vs LibRaw {}",
        want.mean
    );
}

/// Asserts two frames are identical, with a short message (no 3 M-sample dump).
fn assert_same_frame(got: &CfaFrame, want: &CfaFrame, what: &str) {
    assert_eq!((got.width, got.height), (want.width, want.height), "{what}: size");
    assert_eq!(got.cfa, want.cfa, "{what}: cfa");
    assert_eq!(got.black_level, want.black_level, "{what}: black level");
    assert_eq!(got.white_level, want.white_level, "{what}: white level");
    assert_eq!(got.camera, want.camera, "{what}: camera");
    assert_eq!(got.data.len(), want.data.len(), "{what}: sample count");
    if let Some(i) = got.data.iter().zip(&want.data).position(|(a, b)| a != b) {
        panic!(
            "{what}: sample {i} (row {}, col {}) is {} instead of {}",
            i / want.width,
            i % want.width,
            got.data[i],
            want.data[i]
        );
    }
    assert!(got == want);
}

/// A deterministic synthetic frame covering the whole u16 range, odd values included.
fn synthetic(width: usize, height: usize, cfa: [[u8; 2]; 2], black: [f64; 4]) -> CfaFrame {
    let mut data: Vec<u16> = (0..width * height)
        .map(|i| ((i as u64 * 40503 + 17) % 65536) as u16)
        .collect();
    data[0] = 0;
    data[1] = 65535;
    data[2] = 1;
    data[width * height - 1] = 65534;
    CfaFrame {
        width,
        height,
        data,
        cfa,
        black_level: black,
        white_level: 65535.0,
        camera: "penumbra simulator".into(),
    }
}

const RGGB: [[u8; 2]; 2] = [[0, 1], [3, 2]];
const GRBG: [[u8; 2]; 2] = [[1, 0], [2, 3]];
const BGGR: [[u8; 2]; 2] = [[2, 3], [1, 0]];
const GBRG: [[u8; 2]; 2] = [[3, 2], [0, 1]];

/// Asserts `err` is a one-line message that names `path`.
fn assert_one_line_naming(err: &RawError, path: &Path) {
    let msg = err.to_string();
    assert!(!msg.contains('\n'), "error is not one line: {msg:?}");
    assert!(
        msg.starts_with(&path.display().to_string()),
        "error does not start with the path {}: {msg}",
        path.display()
    );
}

// ---------------------------------------------------------------------------
// Real files against LibRaw.

#[test]
fn canon_eos_d30_crw_matches_libraw() {
    let Some(frame) = check_against_libraw("imagemeta_CanonEOSD30.CRW", "Canon EOS D30", Samples::Exact) else {
        return;
    };
    // Half-size RGB: R, mean of greens, B of the top-left cell, by hand.
    let rgb = frame.bin_rgb();
    assert_eq!((rgb.width, rgb.height), (1088, 724));
    let w = frame.width;
    let norm = |v: u16, c: usize| (v as f64 - frame.black_level[c]) / (frame.white_level - frame.black_level[c]);
    let want = [
        norm(frame.data[0], 0),
        0.5 * (norm(frame.data[1], 1) + norm(frame.data[w], 3)),
        norm(frame.data[w + 1], 2),
    ];
    assert_eq!(rgb.data[0], want);
    assert_eq!(frame.data[0], 3043); // LibRaw's first value, an R pixel
    assert!((want[0] - (3043.0 - 127.0) / (4095.0 - 127.0)).abs() < 1e-15);
}

#[test]
fn kodak_dc50_kdc_matches_libraw() {
    check_against_libraw("rawpy_RAW_KODAK_DC50.KDC", "Kodak DC50", Samples::Dc50Dither);
}

#[test]
fn real_frame_survives_dng_round_trip() {
    let Some(dir) = raw_data_dir() else { return };
    let tmp = TempDir::new("real-dng");
    for name in ["imagemeta_CanonEOSD30.CRW", "rawpy_RAW_KODAK_DC50.KDC"] {
        let frame = decode_raw(&dir.join(name)).unwrap();
        let out = tmp.path(&format!("{name}.dng"));
        write_dng(&out, &frame).unwrap();
        assert_eq!(
            std::fs::metadata(&out).unwrap().len() as usize,
            frame.data.len() * 2 + first_strip_offset(&out)
        );
        assert_same_frame(&decode_raw(&out).unwrap(), &frame, &format!("{name}: DNG round trip"));
    }
}

/// StripOffsets of a DNG we wrote (entry 8 of the IFD at offset 8).
fn first_strip_offset(path: &Path) -> usize {
    let b = std::fs::read(path).unwrap();
    let e = 8 + 2 + 8 * 12;
    assert_eq!(u16::from_le_bytes([b[e], b[e + 1]]), 273, "entry 8 is StripOffsets");
    u32::from_le_bytes([b[e + 8], b[e + 9], b[e + 10], b[e + 11]]) as usize
}

// ---------------------------------------------------------------------------
// DNG round trips of synthetic frames.

#[test]
fn synthetic_dng_round_trip_is_bit_exact() {
    let tmp = TempDir::new("synthetic");
    let frame = synthetic(64, 48, RGGB, [100.0, 200.0, 300.0, 400.0]);
    assert!(frame.data.iter().any(|v| v % 2 == 1) && frame.data.contains(&0) && frame.data.contains(&65535));
    let path = tmp.path("frame.dng");
    write_dng(&path, &frame).unwrap();
    let back = decode_raw(&path).unwrap();
    assert_eq!((back.width, back.height), (64, 48));
    assert_eq!(back.cfa, RGGB);
    assert_eq!(back.black_level, [100.0, 200.0, 300.0, 400.0]);
    assert_eq!(back.white_level, 65535.0);
    assert_eq!(back.camera, "penumbra simulator");
    assert_same_frame(&back, &frame, "64x48 synthetic");
    // Exactly header + IFD + values + 64*48*2 bytes of samples.
    assert_eq!(
        std::fs::metadata(&path).unwrap().len() as usize,
        first_strip_offset(&path) + 64 * 48 * 2
    );
    // No temporary file left behind.
    let names: Vec<_> = std::fs::read_dir(&tmp.0)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("frame.dng")]);
}

#[test]
fn every_bayer_pattern_and_odd_sizes_round_trip() {
    let tmp = TempDir::new("patterns");
    // Even sizes that are not multiples of 16 (or 4), plus the smallest CFA.
    for (w, h) in [(38, 30), (2, 2), (126, 10), (6, 250)] {
        for (i, cfa) in [RGGB, GRBG, BGGR, GBRG].into_iter().enumerate() {
            let mut frame = synthetic(w, h, cfa, [64.0, 65.0, 66.0, 67.0]);
            frame.white_level = 4095.0 + i as f64;
            frame.data.iter_mut().for_each(|v| *v %= 4096);
            let path = tmp.path(&format!("{w}x{h}-{i}.dng"));
            write_dng(&path, &frame).unwrap();
            assert_same_frame(&decode_raw(&path).unwrap(), &frame, &format!("{w}x{h} cfa {cfa:?}"));
        }
    }
}

#[test]
fn fractional_black_levels_and_overwrite() {
    let tmp = TempDir::new("fractional");
    let path = tmp.path("frac.dng");
    let frame = synthetic(16, 8, GBRG, [127.5, 128.25, 2047.00390625, 0.0]);
    write_dng(&path, &frame).unwrap();
    assert_eq!(
        decode_raw(&path).unwrap().black_level,
        [127.5, 128.25, 2047.00390625, 0.0]
    );
    // Writing again replaces the file atomically.
    let mut other = synthetic(8, 4, RGGB, [1.0; 4]);
    other.camera = "Acme Sensor 3000".into();
    write_dng(&path, &other).unwrap();
    let back = decode_raw(&path).unwrap();
    assert_same_frame(&back, &other, "overwritten file");
    assert_eq!(back.camera, "Acme Sensor 3000");
}

#[test]
fn invalid_frames_are_rejected_without_writing() {
    let tmp = TempDir::new("invalid");
    let good = synthetic(8, 4, RGGB, [0.0; 4]);
    let mut short = good.clone();
    short.data.pop();
    let mut bad_cfa = good.clone();
    bad_cfa.cfa = [[0, 3], [1, 2]]; // G2 in the red row: not the LibRaw convention
    let mut bad_white = good.clone();
    bad_white.white_level = 70000.0;
    let mut bad_black = good.clone();
    bad_black.black_level[2] = 65535.0;
    for (i, frame) in [short, bad_cfa, bad_white, bad_black].iter().enumerate() {
        let path = tmp.path(&format!("bad{i}.dng"));
        let err = write_dng(&path, frame).unwrap_err();
        assert!(matches!(err, RawError::InvalidFrame { .. }), "{i}: {err}");
        assert_one_line_naming(&err, &path);
        assert!(!path.exists(), "{i}: file written despite the error");
    }
    let missing_dir = tmp.path("no/such/dir/x.dng");
    let err = write_dng(&missing_dir, &good).unwrap_err();
    assert!(matches!(err, RawError::Write { .. }), "{err}");
    assert_one_line_naming(&err, &missing_dir);
}

#[test]
fn bayer_convention_helpers() {
    assert_eq!(bayer_from_rgb([[0, 1], [1, 2]]), Some(RGGB));
    assert_eq!(bayer_from_rgb([[1, 0], [2, 1]]), Some(GRBG));
    assert_eq!(bayer_from_rgb([[2, 1], [1, 0]]), Some(BGGR));
    assert_eq!(bayer_from_rgb([[1, 2], [0, 1]]), Some(GBRG));
    assert_eq!(bayer_from_rgb([[1, 1], [0, 2]]), None);
    assert_eq!(bayer_from_rgb([[0, 1], [1, 1]]), None);

    // normalized / bin_rgb on a 4x2 GRBG frame with known values.
    let frame = CfaFrame {
        width: 4,
        height: 2,
        data: vec![300, 1100, 500, 100, 2100, 680, 100, 4100],
        cfa: GRBG,
        black_level: [100.0, 100.0, 100.0, 300.0],
        white_level: 4100.0,
        camera: String::new(),
    };
    let n = frame.normalized();
    assert_eq!(n, vec![0.05, 0.25, 0.1, 0.0, 0.5, 0.1, 0.0, 1.0]);
    let rgb = frame.bin_rgb();
    assert_eq!((rgb.width, rgb.height), (2, 1));
    assert_eq!(
        rgb.data,
        vec![[0.25, 0.5 * (0.05 + 0.1), 0.5], [0.0, 0.5 * (0.1 + 1.0), 0.0]]
    );
}

// ---------------------------------------------------------------------------
// Bad inputs: errors, never panics.

fn expect_decode_error(path: &Path) -> RawError {
    let err = match decode_raw(path) {
        Ok(f) => panic!(
            "{}: decoded as a {}x{} frame, expected an error",
            path.display(),
            f.width,
            f.height
        ),
        Err(e) => e,
    };
    assert_one_line_naming(&err, path);
    err
}

#[test]
fn truncated_real_files_are_errors() {
    let Some(dir) = raw_data_dir() else { return };
    let tmp = TempDir::new("truncated");
    for name in ["imagemeta_CanonEOSD30.CRW", "rawpy_RAW_KODAK_DC50.KDC"] {
        let bytes = std::fs::read(dir.join(name)).unwrap();
        let path = tmp.path(&format!("truncated-{name}"));
        std::fs::write(&path, &bytes[..1000]).unwrap();
        let err = expect_decode_error(&path);
        assert!(matches!(err, RawError::Decode { .. } | RawError::Panic { .. }), "{err}");
        assert!(err.to_string().contains("not a RAW file rawler can decode"), "{err}");
    }
}

#[test]
fn garbage_empty_png_and_missing_files_are_errors() {
    let tmp = TempDir::new("garbage");

    let random = tmp.path("random.cr2");
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    let bytes: Vec<u8> = (0..65536)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 24) as u8
        })
        .collect();
    std::fs::write(&random, &bytes).unwrap();
    assert!(matches!(
        expect_decode_error(&random),
        RawError::Decode { .. } | RawError::Panic { .. }
    ));

    let empty = tmp.path("empty.nef");
    std::fs::write(&empty, b"").unwrap();
    assert!(matches!(expect_decode_error(&empty), RawError::Empty { .. }));

    let png = tmp.path("picture.dng");
    image::RgbImage::from_fn(32, 16, |x, y| image::Rgb([x as u8 * 8, y as u8 * 16, 7]))
        .save_with_format(&png, image::ImageFormat::Png)
        .unwrap();
    assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");
    assert!(matches!(expect_decode_error(&png), RawError::Decode { .. }));

    let missing = tmp.path("does-not-exist.crw");
    assert!(matches!(expect_decode_error(&missing), RawError::Io { .. }));
}

#[test]
fn truncated_and_corrupt_dngs_are_errors() {
    let tmp = TempDir::new("bad-dng");
    let frame = synthetic(32, 16, RGGB, [0.0; 4]);
    let good = tmp.path("good.dng");
    write_dng(&good, &frame).unwrap();
    let bytes = std::fs::read(&good).unwrap();

    // Strip cut short: rawler reports the short buffer.
    let cut = tmp.path("cut.dng");
    std::fs::write(&cut, &bytes[..bytes.len() - 100]).unwrap();
    assert!(matches!(
        expect_decode_error(&cut),
        RawError::Decode { .. } | RawError::Panic { .. }
    ));

    // Unknown PhotometricInterpretation (entry 5): rawler 0.8 hits a
    // `todo!()` there, i.e. panics; we must turn it into an error.
    let mut corrupt = bytes.clone();
    let e = 8 + 2 + 5 * 12;
    assert_eq!(u16::from_le_bytes([corrupt[e], corrupt[e + 1]]), 262);
    corrupt[e + 8..e + 10].copy_from_slice(&12345u16.to_le_bytes());
    let path = tmp.path("photometric.dng");
    std::fs::write(&path, &corrupt).unwrap();
    let err = expect_decode_error(&path);
    assert!(matches!(err, RawError::Panic { .. }), "{err}");
    assert!(err.to_string().contains("not yet implemented"), "{err}");

    // A value count far beyond the file (ColorMatrix1, entry 26): rawler
    // would try to allocate 16 GiB and abort; the pre-scan rejects it.
    let mut count = bytes.clone();
    let e = 8 + 2 + 26 * 12;
    assert_eq!(u16::from_le_bytes([count[e], count[e + 1]]), 50721);
    count[e + 4..e + 8].copy_from_slice(&0x7fff_ffffu32.to_le_bytes());
    let path = tmp.path("count.dng");
    std::fs::write(&path, &count).unwrap();
    let err = expect_decode_error(&path);
    assert!(
        err.to_string().contains("TIFF tag 0xc621 claims 17179869176 bytes"),
        "{err}"
    );

    // Image size far beyond the data.
    let mut huge = bytes.clone();
    let e = 8 + 2 + 12; // entry 1, ImageWidth
    huge[e + 8..e + 12].copy_from_slice(&60000u32.to_le_bytes());
    let path = tmp.path("huge.dng");
    std::fs::write(&path, &huge).unwrap();
    expect_decode_error(&path);
}
