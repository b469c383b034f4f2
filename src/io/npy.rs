//! NumPy .npy arrays (through the npyz crate): writing f32/f64 arrays with a documented shape and
//! reading numeric arrays of any common dtype as f64, with the file named in every error.

use std::path::Path;

use npyz::WriterBuilder;

use crate::error::{Error, Result};

/// Writes `data` (C order) with `shape` as little-endian float64, atomically.
pub fn write_f64(path: &Path, shape: &[usize], data: &[f64]) -> Result<()> {
    write(path, shape, data.iter().copied())
}

/// Writes `data` (C order) with `shape` as little-endian float32, atomically.
pub fn write_f32(path: &Path, shape: &[usize], data: impl IntoIterator<Item = f32>) -> Result<()> {
    write(path, shape, data)
}

fn write<T: npyz::AutoSerialize + npyz::Serialize>(path: &Path, shape: &[usize], data: impl IntoIterator<Item = T>) -> Result<()> {
    let mut bytes = Vec::new();
    let shape: Vec<u64> = shape.iter().map(|&s| s as u64).collect();
    let mut w = npyz::WriteOptions::new().default_dtype().shape(&shape).writer(&mut bytes).begin_nd().map_err(|e| Error::io(path, "encoding .npy", e))?;
    w.extend(data).map_err(|e| Error::io(path, "encoding .npy", e))?;
    w.finish().map_err(|e| Error::io(path, "encoding .npy", e))?;
    super::output::write_atomic(path, &bytes)
}

/// A numeric array read from a .npy file, converted to f64.
#[derive(Debug, Clone)]
pub struct Array {
    /// Shape, C order.
    pub shape: Vec<usize>,
    /// Values, C order.
    pub data: Vec<f64>,
    /// The dtype as stored (e.g. `<f8`, `<u2`).
    pub dtype: String,
}

/// Reads a .npy array of float or integer type as f64; refuses other dtypes, Fortran order and
/// truncated files with a message naming the file.
pub fn read(path: &Path) -> Result<Array> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, "reading", e))?;
    from_bytes(&bytes, path)
}

/// [`read`] on the bytes of a .npy file already in memory; `path` names it in error messages.
pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Array> {
    let npy = npyz::NpyFile::new(&bytes[..]).map_err(|e| Error::bad_array(path, format!("not a valid .npy file: {e}")))?;
    if npy.order() == npyz::Order::Fortran {
        return Err(Error::bad_array(path, "Fortran-ordered arrays are not supported; save with numpy.ascontiguousarray"));
    }
    let shape: Vec<usize> = npy.shape().iter().map(|&s| s as usize).collect();
    let dtype = npy.dtype().descr();
    let total = shape.iter().try_fold(1usize, |a, &b| a.checked_mul(b)).ok_or_else(|| Error::bad_array(path, "shape overflows"))?;
    if total > bytes.len() {
        return Err(Error::bad_array(path, format!("shape {shape:?} needs {total} values but the file has only {} bytes; it is truncated or its header is wrong", bytes.len())));
    }
    let bad = |e: std::io::Error| Error::bad_array(path, format!("cannot read the values ({dtype}): {e}; the file may be truncated"));
    macro_rules! as_f64 {
        ($($t:ty),*) => {{
            let mut out: Option<Vec<f64>> = None;
            $(
                if out.is_none() {
                    let f = npyz::NpyFile::new(&bytes[..]).map_err(|e| Error::bad_array(path, e.to_string()))?;
                    if let Ok(reader) = f.data::<$t>() {
                        let mut v = Vec::with_capacity(total.min(bytes.len()));
                        for x in reader {
                            v.push(x.map_err(bad)? as f64);
                        }
                        out = Some(v);
                    }
                }
            )*
            out
        }};
    }
    let data = as_f64!(f64, f32, u16, i16, u8, i8, u32, i32, u64, i64)
        .ok_or_else(|| Error::bad_array(path, format!("unsupported dtype {dtype}; use float64, float32 or an integer type")))?;
    if data.len() != total {
        return Err(Error::bad_array(path, format!("holds {} values but its shape {shape:?} needs {total}", data.len())));
    }
    Ok(Array { shape, data, dtype })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_dtype_conversion() {
        let dir = std::env::temp_dir().join(format!("penumbra-npy-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.npy");
        write_f64(&p, &[2, 3], &[1.0, 2.0, 3.0, 4.0, 5.0, 6.5]).unwrap();
        let a = read(&p).unwrap();
        assert_eq!(a.shape, vec![2, 3]);
        assert_eq!(a.data, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.5]);
        write_f32(&p, &[3], [0.5f32, 1.5, 65535.0]).unwrap();
        assert_eq!(read(&p).unwrap().data, vec![0.5, 1.5, 65535.0]);
        // Truncated file: an error naming the file, no panic.
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() - 3]).unwrap();
        let e = read(&p).unwrap_err().to_string();
        assert!(e.contains("a.npy"), "{e}");
        std::fs::write(&p, b"not numpy").unwrap();
        assert!(read(&p).unwrap_err().to_string().contains("not a valid .npy"));
        std::fs::remove_dir_all(&dir).ok();
    }
}
