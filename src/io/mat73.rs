//! MATLAB v7.3 .mat arrays (`save -v7.3`, MATLAB's format for variables over 2 GB and a common
//! default): HDF5 files behind a 512-byte MAT header, read through the pure-Rust hdf5-pure
//! crate as f64 in C order of the MATLAB size, like [`super::mat`] reads level-5 files.
//!
//! MATLAB stores an array of size (d0, d1, ..., dn) as an HDF5 dataset of shape (dn, ..., d0)
//! (its column-major values are the dataset's C-order values), each with a `MATLAB_class`
//! attribute; empty arrays are a uint64 dataset of the size with `MATLAB_empty`; complex
//! values are a compound {real, imag}; structs and sparse matrices are groups, cells datasets
//! of references; `#refs#` and `#subsystem#` hold what those refer to. Numeric classes (double,
//! single, the integer types, logical) are read; the rest are refused by name. A dataset's
//! claimed size is checked against the file's bytes before it is decoded. A numeric dataset
//! without `MATLAB_class` (a plain HDF5 file, as h5py writes one) keeps its own shape and C order:
//! only MATLAB's writer reverses the axes.

use std::collections::HashMap;
use std::path::Path;

use hdf5_pure::{AttrValue, DType, File};

use super::mat_vars::{choose, State, WHAT};
use super::npy::{fortran_to_c, Array};
use crate::error::{Error, Result};

/// Values a dataset may claim per byte of the file: deflate expands at most about 1032-fold, so
/// a dataset claiming more than this many values per stored byte is corrupt.
const MAX_EXPANSION: u64 = 1100;

/// The MATLAB classes read as numbers.
const NUMERIC: [&str; 11] = ["double", "single", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64", "logical"];

/// Reads variable `variable` (or, with `None`, the only numeric one) of a v7.3 .mat file held in
/// `bytes`; `path` names it in error messages.
pub fn from_bytes(bytes: &[u8], path: &Path, variable: Option<&str>) -> Result<Array> {
    from_vec(bytes.to_vec(), path, variable)
}

/// [`from_bytes`] of a buffer the reader may keep (no copy of a large file).
pub fn from_vec(bytes: Vec<u8>, path: &Path, variable: Option<&str>) -> Result<Array> {
    // A panic inside hdf5-pure on a corrupt file is that file's error, not a crash (the error
    // type keeps whatever the decoder says on one line).
    super::quiet::run_quietly(move || read_checked(bytes, path, variable))
        .unwrap_or_else(|why| Err(Error::bad_array(path, format!("is a MATLAB v7.3 (HDF5) .mat file that cannot be read (the decoder failed: {why}); the file is corrupt"))))
}

/// [`from_vec`] without the guard against panics.
fn read_checked(bytes: Vec<u8>, path: &Path, variable: Option<&str>) -> Result<Array> {
    let bad = |m: String| Error::bad_array(path, m);
    let file_bytes = bytes.len() as u64;
    let file = File::from_bytes(bytes).map_err(|e| bad(format!("is a MATLAB v7.3 (HDF5) .mat file that cannot be read ({e}); the file is truncated or corrupt")))?;
    let vars = list(&file).map_err(|m| bad(format!("is a MATLAB v7.3 (HDF5) .mat file whose variables cannot be listed ({m}); the file is truncated or corrupt")))?;
    let (name, state) = choose(vars, variable, path)?;
    match state {
        State::Numeric(_) => decode(&file, &name, file_bytes, crate::memory::memory_budget_bytes()).map_err(|m| bad(format!("variable `{name}`: {m}"))),
        State::Refused(why) => Err(bad(format!("variable `{name}` is a {why} array; {WHAT}"))),
        State::Hidden => Err(bad(format!("variable `{name}` could not be decoded"))),
    }
}

/// The file's top-level variables: datasets and groups, with what each is (not yet decoded).
fn list(file: &File) -> std::result::Result<Vec<(Option<String>, State)>, String> {
    let root = file.root();
    let mut vars = Vec::new();
    let mut datasets = root.datasets().map_err(|e| e.to_string())?;
    datasets.sort();
    for name in datasets.into_iter().filter(|n| !n.starts_with('#')) {
        let ds = file.dataset(&name).map_err(|e| e.to_string())?;
        let attrs = ds.attrs().map_err(|e| e.to_string())?;
        let class = class_of(&attrs);
        let dtype = ds.dtype().map_err(|e| e.to_string())?;
        let state = match class.as_deref() {
            Some(c) if NUMERIC.contains(&c) && matches!(dtype, DType::Compound(_)) => State::Refused("complex"),
            Some(c) if NUMERIC.contains(&c) => State::Numeric(None),
            Some(c) => State::Refused(refused_class(c)),
            // Without the attribute (an HDF5 file not written as a .mat): a plain numeric dataset.
            None if numeric_dtype(&dtype) => State::Numeric(None),
            None => State::Refused("non-numeric"),
        };
        vars.push((Some(name), state));
    }
    let mut groups = root.groups().map_err(|e| e.to_string())?;
    groups.sort();
    for name in groups.into_iter().filter(|n| !n.starts_with('#')) {
        let attrs = root.group(&name).and_then(|g| g.attrs()).map_err(|e| e.to_string())?;
        let why = if attrs.contains_key("MATLAB_sparse") { "sparse" } else { class_of(&attrs).as_deref().map_or("struct", refused_class) };
        vars.push((Some(name), State::Refused(why)));
    }
    Ok(vars)
}

/// The `MATLAB_class` attribute's value.
fn class_of(attrs: &HashMap<String, AttrValue>) -> Option<String> {
    match attrs.get("MATLAB_class")? {
        AttrValue::AsciiString(s) | AttrValue::String(s) => Some(s.trim_end_matches('\0').to_string()),
        _ => None,
    }
}

/// The name a refused MATLAB class goes by in messages.
fn refused_class(class: &str) -> &'static str {
    match class {
        "char" => "char",
        "cell" => "cell",
        "struct" => "struct",
        "function_handle" => "function-handle",
        "string" => "string",
        _ => "object",
    }
}

/// Whether an HDF5 element type is a real number.
fn numeric_dtype(d: &DType) -> bool {
    matches!(d, DType::F32 | DType::F64 | DType::I8 | DType::I16 | DType::I32 | DType::I64 | DType::U8 | DType::U16 | DType::U32 | DType::U64)
}

/// Decodes dataset `name` as an [`Array`] of its MATLAB size in C order, or why it cannot be:
/// refused before decoding when its stored and f64 values together would need more than
/// `budget` bytes (a deflated dataset may claim about a thousand times the file's size).
fn decode(file: &File, name: &str, file_bytes: u64, budget: u64) -> std::result::Result<Array, String> {
    let ds = file.dataset(name).map_err(|e| format!("cannot be opened ({e})"))?;
    let attrs = ds.attrs().map_err(|e| format!("its attributes cannot be read ({e})"))?;
    // A dataset without the attribute is plain HDF5 (h5py, say): its shape and C order as stored.
    let matlab = class_of(&attrs);
    let class = matlab.clone().unwrap_or_else(|| "double".into());
    let stored = ds.shape().map_err(|e| format!("its size cannot be read ({e})"))?;
    let count = stored.iter().try_fold(1u64, |a, &d| a.checked_mul(d)).unwrap_or(u64::MAX);
    let element = ds.element_size().map_err(|e| format!("its element type cannot be read ({e})"))?.max(1);
    if count.saturating_mul(element) > MAX_EXPANSION.saturating_mul(file_bytes) || count > usize::MAX as u64 / 8 {
        return Err(format!("its size {stored:?} needs {count} values but the file holds only {file_bytes} bytes; the file is truncated or corrupt"));
    }
    let need = count.saturating_mul(8 + element);
    if need > budget {
        return Err(format!("its size {stored:?} needs {:.1} GB to decode, more than the {:.1} GB this machine can give; crop or bin it before saving, or read it on a larger machine", need as f64 / 1e9, budget as f64 / 1e9));
    }
    let values = ds.read_f64().map_err(|e| format!("cannot be decoded ({e}); the file is truncated or corrupt"))?;
    if attrs.contains_key("MATLAB_empty") {
        // The dataset holds the empty array's MATLAB size, one axis of which is zero.
        let shape: Vec<usize> = values.iter().map(|&d| d as usize).collect();
        if !shape.contains(&0) || values.iter().any(|&d| !(d >= 0.0 && d.fract() == 0.0)) {
            return Err(format!("is marked empty but its size {values:?} is not an empty array's; the file is corrupt"));
        }
        return Ok(Array { data: Vec::new(), shape, dtype: class });
    }
    if values.len() as u64 != count {
        return Err(format!("its size {stored:?} does not match its {} values; the file is corrupt", values.len()));
    }
    if matlab.is_none() {
        return Ok(Array { data: values, shape: stored.iter().map(|&d| d as usize).collect(), dtype: class });
    }
    // MATLAB's size is the dataset's reversed; a vector or scalar stored in one dimension is a
    // MATLAB row (1 x n), as MATLAB sizes have at least two axes.
    let mut shape: Vec<usize> = stored.iter().rev().map(|&d| d as usize).collect();
    while shape.len() < 2 {
        shape.insert(0, 1);
    }
    Ok(Array { data: fortran_to_c(&shape, &values), shape, dtype: class })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fixture(name: &str) -> (Vec<u8>, std::path::PathBuf) {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/mat73").join(name);
        (std::fs::read(&p).unwrap(), p)
    }

    /// A file MATLAB's way (user block, chunked, shuffled and deflated datasets), written by h5py
    /// (fixtures/mat73/README.md): values in C order of the MATLAB size, the class as dtype.
    #[test]
    fn chunked_deflated_variables_read_in_c_order() {
        let (bytes, p) = fixture("chunked.mat");
        let a = from_bytes(&bytes, &p, Some("obs")).unwrap();
        assert_eq!((a.shape.clone(), a.dtype.as_str()), (vec![20, 30, 3], "double"));
        for (i, j, k) in [(0, 0, 0), (19, 29, 2), (7, 3, 1), (12, 28, 0)] {
            assert_eq!(a.data[(i * 30 + j) * 3 + k], (1000 * i + 10 * j + k) as f64, "({i}, {j}, {k})");
        }
        let g = from_bytes(&bytes, &p, Some("gain")).unwrap();
        assert_eq!((g.shape.clone(), g.dtype.as_str()), (vec![20, 30], "single"));
        assert_eq!(g.data[5 * 30 + 7], 0.5 * (1000 * 5 + 10 * 7) as f64);
        // Through the .mat entry point, which tells the two formats apart.
        assert_eq!(super::super::mat::from_bytes(&bytes, &p, Some("obs")).unwrap().data, a.data);
        let e = from_bytes(&bytes, &p, None).unwrap_err().to_string();
        assert!(e.ends_with("holds several numeric variables (`gain`, `obs`); pass the name of the one to read"), "{e}");
    }

    /// A dataset whose stored and decoded values would not fit the memory is refused before
    /// anything is decoded (a deflated file may claim a thousand times its size).
    #[test]
    fn a_dataset_too_large_for_the_memory_is_refused_before_decoding() {
        let (bytes, _) = fixture("chunked.mat");
        let n = bytes.len() as u64;
        let file = File::from_bytes(bytes).unwrap();
        // 20 x 30 x 3 doubles: 8 bytes stored and 8 decoded each.
        let need = 20 * 30 * 3 * 16;
        assert_eq!(decode(&file, "obs", n, need).unwrap().data.len(), 1800);
        let e = decode(&file, "obs", n, need - 1).unwrap_err();
        assert!(e.starts_with("its size [3, 30, 20] needs") && e.contains("more than the") && e.contains("crop or bin"), "{e}");
    }

    /// Every class hdf5storage writes: numeric ones read (int32, uint8, logical, single), the
    /// empty one as its size; char, struct and complex refused by name; a missing name lists them.
    #[test]
    fn classes_are_read_or_refused_by_name() {
        let (bytes, p) = fixture("classes.mat");
        let cube = from_bytes(&bytes, &p, Some("cube")).unwrap();
        assert_eq!(cube.shape, vec![2, 3, 4]);
        assert_eq!(cube.data[..6], [0.0, 1.0, 2.0, 3.0, 10.0, 11.0]);
        assert_eq!(cube.data[23], 123.0);
        let m = from_bytes(&bytes, &p, Some("m")).unwrap();
        assert_eq!((m.shape.clone(), m.data.clone(), m.dtype.as_str()), (vec![2, 3], vec![1.0, 2.0, 3.0, -4.0, 5.0, 6.0], "int32"));
        let img = from_bytes(&bytes, &p, Some("img")).unwrap();
        assert_eq!((img.shape.clone(), img.data[4]), (vec![3, 4], 4.0));
        assert_eq!(from_bytes(&bytes, &p, Some("mask")).unwrap().data, vec![1.0, 0.0]);
        assert_eq!(from_bytes(&bytes, &p, Some("s")).unwrap().data, vec![1.5, 2.5]);
        let none = from_bytes(&bytes, &p, Some("none")).unwrap();
        assert_eq!((none.shape.clone(), none.data.len()), (vec![0, 3], 0));
        let name = p.display().to_string();
        for (var, class) in [("label", "char"), ("info", "struct"), ("z", "complex")] {
            let e = from_bytes(&bytes, &p, Some(var)).unwrap_err().to_string();
            assert_eq!(e, format!("{name}: variable `{var}` is a {class} array; {WHAT}"));
        }
        let e = from_bytes(&bytes, &p, Some("nope")).unwrap_err().to_string();
        assert_eq!(e, format!("{name}: has no variable `nope`; its variables: `cube`, `img`, `label` (char), `m`, `mask`, `none`, `s`, `z` (complex), `info` (struct)"));
    }

    /// A plain HDF5 file (no `MATLAB_class`, as h5py writes a NumPy array) keeps its own shape and
    /// C order; an "empty" marker on a dataset whose size is not empty is refused as corrupt
    /// (it would otherwise claim values it does not hold).
    #[test]
    fn plain_hdf5_keeps_its_order_and_a_false_empty_marker_is_refused() {
        let mut b = hdf5_pure::FileBuilder::new();
        let values: Vec<f64> = (0..6).map(|v| v as f64).collect();
        b.create_dataset("obs").with_f64_data(&values).with_shape(&[2, 3]);
        let bytes = b.finish().unwrap();
        let p = Path::new("plain.h5.mat");
        let a = from_bytes(&bytes, p, None).unwrap();
        assert_eq!((a.shape, a.data), (vec![2, 3], values));
        let mut b = hdf5_pure::FileBuilder::new();
        b.create_dataset("obs").with_u64_data(&[20, 30]).with_shape(&[2]).set_attr("MATLAB_class", AttrValue::AsciiString("double".into())).set_attr("MATLAB_empty", AttrValue::U64(1));
        let e = from_bytes(&b.finish().unwrap(), p, None).unwrap_err().to_string();
        assert!(e.starts_with("plain.h5.mat: ") && e.contains("marked empty") && e.ends_with("the file is corrupt"), "{e}");
    }

    /// Truncations and corruptions of a valid file are errors naming it, never panics.
    #[test]
    fn truncated_and_corrupt_files_are_errors() {
        let (good, _) = fixture("chunked.mat");
        let p = Path::new("c.mat");
        for n in (0..good.len()).step_by(97) {
            if let Err(e) = super::super::mat::from_bytes(&good[..n], p, Some("obs")) {
                assert!(e.to_string().starts_with("c.mat: "), "{e}");
            }
        }
        for bad in super::super::mat::tests::corruptions(&good, 512, 1500, 3) {
            if let Err(e) = from_bytes(&bad, p, Some("obs")) {
                assert!(e.to_string().starts_with("c.mat: "), "{e}");
            }
        }
    }
}
