//! MATLAB .mat arrays (level 5: the files MATLAB's `save -v6`/`-v7` and `scipy.io.savemat`
//! write), read through the matfile crate as f64 in C order, like [`super::npy`].
//!
//! penumbra walks the file's top-level variables itself (bounds-checked, so a truncated or
//! corrupt file is an error naming it) and hands matfile one numeric variable at a time. That
//! way non-numeric variables (char, cell, struct, sparse, object), which matfile skips without
//! a word, can be refused by name, and a variable's claimed size is checked against the bytes
//! that hold it before anything is decoded. A compressed variable (`save -v7`'s default) is
//! inflated whole in memory by matfile (deflate bounds it at about 1000 times its stored
//! size); its name and class are known only once it is decoded. MATLAB v7.3 files (HDF5) are
//! read by [`super::mat73`].

use std::path::Path;

use super::npy::{fortran_to_c, Array};
use crate::error::{Error, Result};
use super::mat_vars::{choose, State, WHAT};

/// The MATLAB top-level data element types penumbra reads.
const MI_MATRIX: u32 = 14;
const MI_COMPRESSED: u32 = 15;

/// Reads the numeric variable `variable` of a .mat file (or, with `None`, its only numeric
/// variable) as f64 in C (row-major) order of its MATLAB size: element (i, j, k) of a
/// MATLAB array is `data[(i * d1 + j) * d2 + k]`. Numeric classes (double, single, the
/// integer types, logical) are read; complex, char, cell, struct, sparse and object variables
/// are refused, naming the file and the variable. v7.3 (HDF5) files are read the same way
/// (`mat73`).
pub fn read(path: &Path, variable: Option<&str>) -> Result<Array> {
    let bytes = crate::input::read(path).map_err(|e| Error::io(path, "reading", e))?;
    if is_v73(&bytes) {
        // The HDF5 reader owns its buffer: handed over, not copied (v7.3 files can be large).
        return super::mat73::from_vec(bytes, path, variable);
    }
    from_bytes(&bytes, path, variable)
}

/// Whether `bytes` are a v7.3 file (HDF5 behind the MAT header, or bare HDF5).
fn is_v73(bytes: &[u8]) -> bool {
    const HDF: &[u8] = b"\x89HDF\r\n\x1a\n";
    let header_text = bytes.get(..116).map(|t| String::from_utf8_lossy(t).into_owned()).unwrap_or_default();
    header_text.contains("MATLAB 7.3") || bytes.get(512..520) == Some(HDF) || bytes.get(..8) == Some(HDF)
}

/// One top-level variable of the file, before decoding.
struct Entry<'a> {
    /// Position among the file's variables, from 1.
    index: usize,
    /// The name, when it can be read without decoding (uncompressed variables).
    name: Option<String>,
    /// Why it cannot be read (its class), when that is known without decoding.
    refused: Option<&'static str>,
    /// The whole data element (tag included).
    bytes: &'a [u8],
    compressed: bool,
}

/// [`read`] on the bytes of a .mat file already in memory; `path` names it in error messages.
pub fn from_bytes(bytes: &[u8], path: &Path, variable: Option<&str>) -> Result<Array> {
    let bad = |m: String| Error::bad_array(path, m);
    if is_v73(bytes) {
        return super::mat73::from_bytes(bytes, path, variable);
    }
    if bytes.len() < 128 {
        return Err(bad(format!("not a MATLAB .mat file: {} bytes, shorter than the 128-byte header", bytes.len())));
    }
    let little = match &bytes[126..128] {
        b"IM" => true,
        b"MI" => false,
        _ => return Err(bad("not a MATLAB v5/v7 .mat file (no `IM`/`MI` endian mark at byte 126; a v4 file or another format); re-save it with `save -v7` in MATLAB or with scipy.io.savemat".into())),
    };
    let u32_at = |b: &[u8], at: usize| -> Option<u32> {
        let w: [u8; 4] = b.get(at..at.checked_add(4)?)?.try_into().ok()?;
        Some(if little { u32::from_le_bytes(w) } else { u32::from_be_bytes(w) })
    };
    let version = if little { u16::from_le_bytes([bytes[124], bytes[125]]) } else { u16::from_be_bytes([bytes[124], bytes[125]]) };
    if version != 0x0100 {
        return Err(bad(format!("not a MATLAB v5/v7 .mat file (header version {version:#06x}, expected 0x0100)")));
    }

    // The top-level data elements: tag (type, byte count), then the data, padded to 8 bytes.
    let mut entries = Vec::new();
    let mut at = 128usize;
    while at < bytes.len() {
        let index = entries.len() + 1;
        let (Some(kind), Some(size)) = (u32_at(bytes, at), u32_at(bytes, at + 4)) else {
            return Err(bad(format!("truncated: variable {index} at byte {at} has an incomplete tag")));
        };
        if kind >> 16 != 0 {
            at += 8; // a small data element: not a variable
            continue;
        }
        let end = (at + 8).checked_add(size as usize).filter(|&e| e <= bytes.len()).ok_or_else(|| {
            bad(format!("truncated: variable {index} at byte {at} claims {size} bytes but only {} remain", bytes.len() - at - 8))
        })?;
        let element = &bytes[at..end];
        match kind {
            MI_MATRIX => {
                let (name, refused) = inspect_matrix(&element[8..], &u32_at).map_err(|m| bad(format!("variable {index} at byte {at} is corrupt: {m}")))?;
                entries.push(Entry { index, name: Some(name), refused, bytes: element, compressed: false });
            }
            MI_COMPRESSED => entries.push(Entry { index, name: None, refused: None, bytes: element, compressed: true }),
            _ => {} // not a variable
        }
        at = if kind == MI_COMPRESSED { end } else { end.next_multiple_of(8).min(bytes.len()) };
    }

    // Decode what can be chosen: every numeric variable when none is named (to count them),
    // else the named one; compressed ones always, as their names are known only when decoded.
    let mut vars = Vec::new();
    for e in &entries {
        let state = if let Some(why) = e.refused {
            State::Refused(why)
        } else if variable.is_some() && e.name.is_some() && variable != e.name.as_deref() {
            State::Numeric(None)
        } else {
            match decode(&bytes[..128], e, little).map_err(|m| bad(format!("{}: {m}", describe(e))))? {
                Some((name, Ok(a))) => {
                    vars.push((Some(name), State::Numeric(Some(a))));
                    continue;
                }
                Some((name, Err(why))) => {
                    vars.push((Some(name), State::Refused(why)));
                    continue;
                }
                None => State::Hidden,
            }
        };
        vars.push((e.name.clone(), state));
    }
    let (name, state) = choose(vars, variable, path)?;
    match state {
        State::Numeric(Some(a)) => Ok(a),
        State::Refused(why) => Err(bad(format!("variable `{name}` is a {why} array; {WHAT}"))),
        State::Numeric(None) | State::Hidden => Err(bad(format!("variable `{name}` could not be decoded"))),
    }
}

/// How an entry is named in messages.
fn describe(e: &Entry) -> String {
    match &e.name {
        Some(n) => format!("variable `{n}`"),
        None => format!("variable {} (compressed)", e.index),
    }
}

/// The name of an uncompressed miMATRIX element (its data, `m`) and, for a class penumbra does
/// not read, that class's name. Reads the array-flags, dimensions and name sub-elements.
fn inspect_matrix(m: &[u8], u32_at: &impl Fn(&[u8], usize) -> Option<u32>) -> std::result::Result<(String, Option<&'static str>), String> {
    if m.is_empty() {
        return Err("it holds no data".into());
    }
    let (flags, at) = sub_element(m, 0, u32_at).ok_or("its array flags are cut short")?;
    let word = u32_at(flags, 0).ok_or("its array flags are cut short")?;
    let class = word & 0xff;
    let complex = word & 0x0800 != 0;
    let (_dims, at) = sub_element(m, at, u32_at).ok_or("its dimensions are cut short")?;
    let (name, _) = sub_element(m, at, u32_at).ok_or("its name is cut short")?;
    let name = String::from_utf8_lossy(name).into_owned();
    let refused = match class {
        1 => Some("cell"),
        2 => Some("struct"),
        3 => Some("object"),
        4 => Some("char"),
        5 => Some("sparse"),
        6..=15 if complex => Some("complex"),
        6..=15 => None,
        _ => Some("unknown-class"),
    };
    Ok((name, refused))
}

/// The data of the sub-element at `at` of `m` and where the next one starts (small and long
/// element formats).
fn sub_element<'a>(m: &'a [u8], at: usize, u32_at: &impl Fn(&[u8], usize) -> Option<u32>) -> Option<(&'a [u8], usize)> {
    let first = u32_at(m, at)?;
    if first >> 16 != 0 {
        let size = (first >> 16) as usize;
        return (size <= 4).then(|| m.get(at + 4..at + 4 + size)).flatten().map(|d| (d, at + 8));
    }
    let size = u32_at(m, at + 4)? as usize;
    let start = at + 8;
    let data = m.get(start..start.checked_add(size)?)?;
    Some((data, (start + size).next_multiple_of(8)))
}

/// Bytes per element of a numeric MATLAB class as stored at its smallest (MATLAB may store
/// doubles as uint8): 1, the least a stored element can take.
const MIN_BYTES_PER_ELEMENT: usize = 1;

/// Decodes one numeric variable through matfile: `None` when matfile finds none in it (a
/// compressed variable of a class it skips).
fn decode(header: &[u8], e: &Entry, little: bool) -> std::result::Result<Option<(String, std::result::Result<Array, &'static str>)>, String> {
    let mut buf = Vec::with_capacity(128 + e.bytes.len() + 8);
    buf.extend_from_slice(header);
    buf.extend_from_slice(e.bytes);
    buf.resize(buf.len().next_multiple_of(8), 0);
    buf[..4].copy_from_slice(b"MATL"); // matfile wants a non-null start of the header text
    let mut int32 = false;
    if !e.compressed {
        // The claimed size must fit in the bytes that hold the values (checked before matfile
        // allocates or multiplies anything).
        let u32_at = |b: &[u8], at: usize| -> Option<u32> {
            let w: [u8; 4] = b.get(at..at.checked_add(4)?)?.try_into().ok()?;
            Some(if little { u32::from_le_bytes(w) } else { u32::from_be_bytes(w) })
        };
        let m = &e.bytes[8..];
        let (_, at) = sub_element(m, 0, &u32_at).ok_or("its array flags are cut short")?;
        let (dims, _) = sub_element(m, at, &u32_at).ok_or("its dimensions are cut short")?;
        let dims: Vec<i64> = dims.chunks_exact(4).map(|c| u32_at(c, 0).unwrap_or(0) as i32 as i64).collect();
        if dims.len() < 2 || dims.iter().any(|&d| d < 0) {
            return Err(format!("its dimensions {dims:?} are not a MATLAB size"));
        }
        let count = dims.iter().try_fold(1u64, |a, &d| a.checked_mul(d as u64)).unwrap_or(u64::MAX);
        let room = (e.bytes.len() / MIN_BYTES_PER_ELEMENT) as u64;
        if count > room || count > i32::MAX as u64 {
            return Err(format!("its size {dims:?} needs {count} values but it holds only {} bytes; the file is truncated or corrupt", e.bytes.len()));
        }
        // matfile 0.5 expects int32 values stored as uint32 (a bug); read int32 as int64, which
        // accepts them: the values are the same.
        let class_byte = 128 + 8 + 8 + if little { 0 } else { 3 };
        if u32_at(e.bytes, 8) == Some(6) && u32_at(e.bytes, 12) == Some(8) && buf[class_byte] == 12 {
            buf[class_byte] = 14;
            int32 = true;
        }
    }
    let parsed = std::panic::catch_unwind(|| matfile::MatFile::parse(&buf[..])).map_err(|_| "matfile failed on it (the file is corrupt)".to_string())?;
    let parsed = parsed.map_err(|err| format!("cannot be decoded ({err}); the file is corrupt or the variable is of a kind matfile does not read"))?;
    let Some(a) = parsed.arrays().first() else {
        return if e.compressed { Ok(None) } else { Err("cannot be decoded: the file is corrupt".into()) };
    };
    let mut array = to_array(a)?;
    if let (true, Ok(a)) = (int32, &mut array) {
        a.dtype = "int32".into();
    }
    Ok(Some((a.name().to_string(), array)))
}

/// A matfile array as an [`Array`] in C order, or the class that keeps it from being one
/// (inner error), or why it is corrupt (outer error).
fn to_array(a: &matfile::Array) -> std::result::Result<std::result::Result<Array, &'static str>, String> {
    use matfile::NumericData as N;
    macro_rules! real {
        ($($variant:ident => $class:literal),*) => {
            match a.data() {
                $(N::$variant { real, imag } => {
                    if imag.is_some() {
                        return Ok(Err("complex"));
                    }
                    (real.iter().map(|&v| v as f64).collect::<Vec<f64>>(), $class)
                })*
            }
        };
    }
    let (data, class) = real!(Double => "double", Single => "single", Int8 => "int8", UInt8 => "uint8", Int16 => "int16", UInt16 => "uint16",
        Int32 => "int32", UInt32 => "uint32", Int64 => "int64", UInt64 => "uint64");
    let shape = a.size().clone();
    let count = shape.iter().try_fold(1usize, |x, &d| x.checked_mul(d));
    if count != Some(data.len()) {
        return Err(format!("its size {shape:?} does not match its {} values; the file is corrupt", data.len()));
    }
    Ok(Ok(Array { data: fortran_to_c(&shape, &data), shape, dtype: class.to_string() }))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A level-5 .mat file built by hand: `le` little endian, of the given data elements.
    fn file(le: bool, elements: &[Vec<u8>]) -> Vec<u8> {
        let mut b = format!("{:<116}", "MATLAB 5.0 MAT-file, written by penumbra's tests").into_bytes();
        b.extend([0u8; 8]);
        b.extend(if le { [0x00, 0x01] } else { [0x01, 0x00] });
        b.extend(if le { b"IM" } else { b"MI" });
        elements.iter().for_each(|e| b.extend(e));
        b
    }

    fn word(le: bool, v: u32) -> [u8; 4] {
        if le { v.to_le_bytes() } else { v.to_be_bytes() }
    }

    /// A data element: tag (type, size), data, padding to 8 bytes.
    fn element(le: bool, kind: u32, data: &[u8]) -> Vec<u8> {
        let mut e = word(le, kind).to_vec();
        e.extend(word(le, data.len() as u32));
        e.extend(data);
        e.resize(e.len().next_multiple_of(8), 0);
        e
    }

    /// An uncompressed miMATRIX variable: `class` (6 double, 7 single, 12 int32, 4 char, 1 cell),
    /// `complex`, MATLAB size `dims`, values stored as data type `kind` (9 double, 7 single,
    /// 5 int32, 4 uint16) in `values` bytes (column-major), optional imaginary part.
    fn matrix(le: bool, class: u32, dims: &[i32], name: &str, kind: u32, values: &[u8], imag: Option<&[u8]>) -> Vec<u8> {
        let flags = class | if imag.is_some() { 0x0800 } else { 0 };
        let mut m = element(le, 6, &[word(le, flags), word(le, 0)].concat());
        m.extend(element(le, 5, &dims.iter().flat_map(|&d| word(le, d as u32)).collect::<Vec<u8>>()));
        m.extend(element(le, 1, name.as_bytes()));
        m.extend(element(le, kind, values));
        if let Some(im) = imag {
            m.extend(element(le, kind, im));
        }
        element(le, MI_MATRIX, &m)
    }

    /// A little-endian .mat file of one double variable `name` of MATLAB size `dims`, values
    /// column-major (for other modules' tests).
    pub(crate) fn one_double(name: &str, dims: &[i32], column_major: &[f64]) -> Vec<u8> {
        doubles_file(&[(name, dims, column_major)])
    }

    /// A little-endian v5 file of double variables (name, MATLAB size, column-major values).
    pub(crate) fn doubles_file(vars: &[(&str, &[i32], &[f64])]) -> Vec<u8> {
        file(true, &vars.iter().map(|(name, dims, v)| matrix(true, 6, dims, name, 9, &doubles(true, v), None)).collect::<Vec<_>>())
    }

    fn doubles(le: bool, v: &[f64]) -> Vec<u8> {
        v.iter().flat_map(|x| if le { x.to_le_bytes() } else { x.to_be_bytes() }).collect()
    }

    /// MATLAB's column-major values come back in C order (both endiannesses), with the class as
    /// dtype; the only numeric variable is taken when none is named.
    #[test]
    fn numeric_variables_read_in_c_order() {
        let (d0, d1, d2) = (2usize, 3usize, 4usize);
        let value = |i: usize, j: usize, k: usize| (100 * i + 10 * j + k) as f64;
        let stored: Vec<f64> = (0..d2).flat_map(|k| (0..d1).flat_map(move |j| (0..d0).map(move |i| value(i, j, k)))).collect();
        let want: Vec<f64> = (0..d0).flat_map(|i| (0..d1).flat_map(move |j| (0..d2).map(move |k| value(i, j, k)))).collect();
        for le in [true, false] {
            let text = matrix(le, 4, &[1, 2], "label", 4, &[word(le, 0x0061_0062)[..4].to_vec()].concat(), None);
            let f = file(le, &[text, matrix(le, 6, &[2, 3, 4], "cube", 9, &doubles(le, &stored), None)]);
            let a = from_bytes(&f, Path::new("c.mat"), None).unwrap();
            assert_eq!((a.shape.clone(), a.dtype.as_str()), (vec![2, 3, 4], "double"));
            assert_eq!(a.data, want, "little endian: {le}");
            assert_eq!(from_bytes(&f, Path::new("c.mat"), Some("cube")).unwrap().data, want);
        }
    }

    /// Several variables: naming one picks it (int32 included, which matfile 0.5 cannot read as
    /// such); complex, char and cell variables are refused by name; a missing name or an
    /// ambiguous choice lists the variables.
    #[test]
    fn variables_are_chosen_and_refused_by_name() {
        let le = true;
        let ints: Vec<u8> = [1i32, -4, 2, 5, 3, 6].iter().flat_map(|v| v.to_le_bytes()).collect();
        let f = file(le, &[
            matrix(le, 7, &[1, 2], "s", 7, &[1.5f32.to_le_bytes(), 2.5f32.to_le_bytes()].concat(), None),
            matrix(le, 12, &[2, 3], "m", 5, &ints, None),
            matrix(le, 4, &[1, 2], "txt", 4, &[0x61, 0, 0x62, 0], None),
            matrix(le, 6, &[1, 1], "z", 9, &doubles(le, &[1.0]), Some(&doubles(le, &[2.0]))),
            element(le, MI_MATRIX, &[element(le, 6, &[word(le, 1), word(le, 0)].concat()), element(le, 5, &[word(le, 1), word(le, 1)].concat()), element(le, 1, b"cel")].concat()),
        ]);
        let p = Path::new("many.mat");
        let m = from_bytes(&f, p, Some("m")).unwrap();
        assert_eq!((m.shape.clone(), m.data.clone(), m.dtype.as_str()), (vec![2, 3], vec![1.0, 2.0, 3.0, -4.0, 5.0, 6.0], "int32"));
        assert_eq!(from_bytes(&f, p, Some("s")).unwrap().data, vec![1.5, 2.5]);
        let e = from_bytes(&f, p, None).unwrap_err().to_string();
        assert_eq!(e, "many.mat: holds several numeric variables (`s`, `m`); pass the name of the one to read");
        let e = from_bytes(&f, p, Some("txt")).unwrap_err().to_string();
        assert!(e.starts_with("many.mat: variable `txt` is a char array; penumbra reads real numeric arrays"), "{e}");
        assert!(from_bytes(&f, p, Some("z")).unwrap_err().to_string().contains("variable `z` is a complex array"));
        assert!(from_bytes(&f, p, Some("cel")).unwrap_err().to_string().contains("variable `cel` is a cell array"));
        let e = from_bytes(&f, p, Some("nope")).unwrap_err().to_string();
        assert_eq!(e, "many.mat: has no variable `nope`; its variables: `s`, `m`, `txt` (char), `z` (complex), `cel` (cell)");
        let only_text = file(le, &[matrix(le, 4, &[1, 1], "t", 4, &[0x61, 0], None)]);
        let e = from_bytes(&only_text, p, None).unwrap_err().to_string();
        assert!(e.contains("holds no numeric variable") && e.contains("`t` (char)"), "{e}");
    }

    /// A compressed file as scipy.io.savemat(..., do_compression=True) writes it: a 2 x 3 x 4
    /// double `cube` (value 100 i + 10 j + k), a char `label` and a struct `info`.
    #[test]
    fn compressed_variables_are_inflated() {
        let hex = concat!(
            "0f0000006f000000789ce3636060f801c46c40cc01a5418015887980980988998198052ace0864259726a57202d90718",
            "d041a403845681d00dd150be09948e83d21fecc194034cbd1a843e00536f0aa11d60ea19a0e6c1d46b40e918286d0695",
            "87a9e7809a0753af05350fa6de1c2a1fe70000d92f14950f0000002e000000789ce36360607000623620e60062160608",
            "6085f219a16c189d9398949a03a405a0fc8cd49c9c7c200d0056eb04a30f0000003d000000789ce3636060a800623620",
            "e600622606086085f219e1988521332f2d9f15483381f94c0cd9409a0f882d90f4b3e1d40f019c507108f8600f001517",
            "047a",
        );
        let body: Vec<u8> = (0..hex.len()).step_by(2).map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap()).collect();
        let mut f = file(true, &[]);
        f.extend(body);
        let a = from_bytes(&f, Path::new("z.mat"), None).unwrap();
        assert_eq!(a.shape, vec![2, 3, 4]);
        assert_eq!(a.data[..6], [0.0, 1.0, 2.0, 3.0, 10.0, 11.0]);
        assert_eq!(a.data[23], 123.0);
        let e = from_bytes(&f, Path::new("z.mat"), Some("label")).unwrap_err().to_string();
        assert!(e.starts_with("z.mat: has no variable `label`; its variables: `cube`, 2 compressed variable(s) of a non-numeric class"), "{e}");
        // Corrupt compressed data: errors (or another reading), never panics.
        let mut seed = 5u64;
        for _ in 0..2000 {
            let mut bad = f.clone();
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let at = 128 + (seed >> 33) as usize % (f.len() - 128);
            bad[at] ^= 1 << ((seed >> 20) % 8);
            if let Err(e) = from_bytes(&bad, Path::new("z.mat"), None) {
                assert!(e.to_string().starts_with("z.mat: "), "{e}");
            }
        }
    }

    /// v7.3 (HDF5) files go to `mat73` (a header with no HDF5 file behind it is an error naming
    /// the file); truncated, corrupt and oversized files are errors naming the file, never
    /// panics or huge allocations.
    #[test]
    fn hdf5_corrupt_and_oversized_files_are_refused() {
        let mut h5 = format!("{:<116}", "MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: today HDF5 schema 1.00 .").into_bytes();
        h5.resize(512, 0);
        h5.extend(b"\x89HDF\r\n\x1a\n");
        let e = from_bytes(&h5, Path::new("new.mat"), None).unwrap_err().to_string();
        assert!(e.starts_with("new.mat: is a MATLAB v7.3 (HDF5) .mat file that cannot be read") && e.ends_with("the file is truncated or corrupt"), "{e}");
        h5[..116].fill(b' ');
        assert!(from_bytes(&h5, Path::new("new.mat"), None).unwrap_err().to_string().contains("v7.3"));
        assert!(from_bytes(b"not a mat file", Path::new("x.mat"), None).unwrap_err().to_string().starts_with("x.mat: not a MATLAB .mat file"));

        // A size far beyond the bytes that hold it is refused before decoding.
        let big = file(true, &[matrix(true, 6, &[100_000, 100_000], "a", 9, &doubles(true, &[1.0]), None)]);
        let e = from_bytes(&big, Path::new("big.mat"), None).unwrap_err().to_string();
        assert!(e.contains("variable `a`: its size [100000, 100000] needs 10000000000 values"), "{e}");
        let neg = file(true, &[matrix(true, 6, &[-1, -1], "a", 9, &doubles(true, &[1.0]), None)]);
        assert!(from_bytes(&neg, Path::new("neg.mat"), None).unwrap_err().to_string().contains("not a MATLAB size"));

        // Every truncation and many corruptions of a valid file: errors, no panics.
        let good = file(true, &[
            matrix(true, 6, &[2, 2], "a", 9, &doubles(true, &[1.0, 2.0, 3.0, 4.0]), None),
            matrix(true, 12, &[1, 2], "b", 5, &[7i32.to_le_bytes(), 8i32.to_le_bytes()].concat(), None),
        ]);
        assert!(from_bytes(&good, Path::new("g.mat"), Some("a")).is_ok());
        for n in 0..good.len() {
            let _ = from_bytes(&good[..n], Path::new("g.mat"), None);
        }
        for bad in corruptions(&good, 128, 3000, 11) {
            if let Err(e) = from_bytes(&bad, Path::new("g.mat"), None) {
                assert!(e.to_string().starts_with("g.mat: "), "{e}");
            }
        }
    }

    /// `count` copies of `good`, each with three bytes past its `header` overwritten at places
    /// and with values drawn from a fixed LCG seeded by `seed` (the same copies every run).
    pub(crate) fn corruptions(good: &[u8], header: usize, count: usize, mut seed: u64) -> impl Iterator<Item = Vec<u8>> + '_ {
        (0..count).map(move |_| {
            let mut bad = good.to_vec();
            for _ in 0..3 {
                seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let at = header + (seed >> 33) as usize % (good.len() - header);
                bad[at] = (seed >> 20) as u8;
            }
            bad
        })
    }

    /// The real dataset's `measurement` (float32, MATLAB size 1 x 128 x 128 x 3), when present.
    #[test]
    fn real_dataset_measurement() {
        let Some(path) = crate::shared_data("real/snlls/real.mat") else { return };
        let a = read(&path, None).unwrap();
        assert_eq!((a.shape.clone(), a.dtype.as_str()), (vec![1, 128, 128, 3], "single"));
        let (lo, hi) = a.data.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| (l.min(v), h.max(v)));
        assert!((lo - 18.7).abs() < 0.1 && (hi - 270.4).abs() < 0.1, "{lo} {hi}");
        assert_eq!(read(&path, Some("measurement")).unwrap().data, a.data);
    }
}
