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

/// A float32 `.npy` written as its values arrive (C order), for arrays too large to hold: the
/// header comes from npyz, the values go little-endian to a temporary file beside `path`
/// (through the full-disk hook), renamed into place by [`F32Stream::finish`] only when every
/// value has come; dropped unfinished, it is removed.
pub struct F32Stream {
    path: std::path::PathBuf,
    tmp: std::path::PathBuf,
    file: Option<std::io::BufWriter<std::fs::File>>,
    left: u64,
    bytes: Vec<u8>,
}

impl F32Stream {
    /// Starts `path` with `shape`.
    pub fn create(path: &Path, shape: &[usize]) -> Result<F32Stream> {
        use std::io::Write;
        let dims: Vec<u64> = shape.iter().map(|&s| s as u64).collect();
        // npyz writes the header as soon as the writer begins; no value is pushed into it.
        let mut header = Vec::new();
        drop(npyz::WriteOptions::<f32>::new().default_dtype().shape(&dims).writer(&mut header).begin_nd().map_err(|e| Error::io(path, "encoding the .npy header", e))?);
        let tmp = path.with_extension(format!("tmp-{}", std::process::id()));
        let file = std::fs::File::create(&tmp).map_err(|e| Error::io(path, "creating", e))?;
        let mut file = std::io::BufWriter::with_capacity(1 << 20, file);
        let started = super::output::write_all_budgeted(&mut file, &header).and_then(|()| file.flush());
        let stream = F32Stream { path: path.into(), tmp, file: Some(file), left: dims.iter().product(), bytes: Vec::new() };
        started.map_err(|e| Error::io(path, "writing", e))?;
        Ok(stream)
    }

    /// Appends values (C order).
    pub fn append(&mut self, values: &[f32]) -> Result<()> {
        if values.len() as u64 > self.left {
            return Err(Error::io(&self.path, "writing", std::io::Error::other("more values than its shape holds")));
        }
        self.left -= values.len() as u64;
        // .npy '<f4' is little-endian: on such targets the values are their own bytes.
        let bytes: &[u8] = if cfg!(target_endian = "little") {
            bytemuck::cast_slice(values)
        } else {
            self.bytes.clear();
            self.bytes.extend(values.iter().flat_map(|v| v.to_le_bytes()));
            &self.bytes
        };
        let file = self.file.as_mut().expect("not finished");
        super::output::write_all_budgeted(file, bytes).map_err(|e| Error::io(&self.path, "writing", e))
    }

    /// Checks every value came, flushes, syncs and renames the file into place.
    pub fn finish(mut self) -> Result<()> {
        if self.left != 0 {
            return Err(Error::io(&self.path, "writing", std::io::Error::other(format!("{} values short of its shape", self.left))));
        }
        let file = self.file.take().expect("not finished");
        let done = file.into_inner().map_err(|e| e.into_error()).and_then(|f| f.sync_all()).and_then(|()| std::fs::rename(&self.tmp, &self.path));
        if let Err(e) = done {
            let _ = std::fs::remove_file(&self.tmp);
            return Err(Error::io(&self.path, "writing", e));
        }
        Ok(())
    }
}

impl Drop for F32Stream {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Reads, from a C-ordered float `.npy`, only the listed rows (as f64, in the order given) of
/// `row_len(shape)` values each, seeking past the rest: a few views of a light field too large
/// to read whole. Returns None for files it does not read this way (Fortran order, integer
/// dtypes, a shape `row_len` refuses), which the caller reads whole.
pub fn read_rows(path: &Path, row_len: impl FnOnce(&[usize]) -> Option<usize>, rows: &[usize]) -> Result<Option<(Vec<usize>, Vec<Vec<f64>>)>> {
    use std::io::{Read, Seek};
    let mut head = Vec::new();
    let mut file = std::fs::File::open(path).map_err(|e| Error::io(path, "reading", e))?;
    file.by_ref().take(1 << 16).read_to_end(&mut head).and_then(|_| file.rewind()).map_err(|e| Error::io(path, "reading", e))?;
    check_header(&head).map_err(|m| Error::bad_array(path, format!("not a valid .npy file: {m}")))?;
    let npy = npyz::NpyFile::new(std::io::BufReader::new(file)).map_err(|e| Error::bad_array(path, format!("not a valid .npy file: {e}")))?;
    let shape: Vec<usize> = npy.shape().iter().map(|&s| s as usize).collect();
    let total: usize = shape.iter().product();
    let row_len = match row_len(&shape) {
        Some(r) if r > 0 && total % r == 0 && npy.order() == npyz::Order::C => r,
        _ => return Ok(None),
    };
    let have_rows = total / row_len;
    if let Some(&r) = rows.iter().find(|&&r| r >= have_rows) {
        return Err(Error::bad_array(path, format!("has {have_rows} rows of {row_len} values; row {r} is past its end")));
    }
    let descr = npy.dtype().descr();
    let bad = |e: std::io::Error| Error::bad_array(path, format!("cannot read the values ({descr}): {e}; the file may be truncated"));
    macro_rules! rows_as {
        ($t:ty) => {{
            let mut reader = npy.data::<$t>().map_err(|e| Error::bad_array(path, e.to_string()))?;
            let mut out = Vec::with_capacity(rows.len());
            for &r in rows {
                reader.seek_to((r * row_len) as u64).map_err(bad)?;
                let mut row = Vec::with_capacity(row_len);
                for _ in 0..row_len {
                    row.push(reader.next().ok_or_else(|| bad(std::io::ErrorKind::UnexpectedEof.into()))?.map_err(bad)? as f64);
                }
                out.push(row);
            }
            Ok(Some((shape, out)))
        }};
    }
    match descr.as_str() {
        "'<f4'" => rows_as!(f32),
        "'<f8'" => rows_as!(f64),
        _ => Ok(None),
    }
}

/// A numeric array read from a .npy (or MATLAB .mat, [`super::mat`]) file, converted to f64.
#[derive(Debug, Clone)]
pub struct Array {
    /// Shape, C order.
    pub shape: Vec<usize>,
    /// Values, C order.
    pub data: Vec<f64>,
    /// The dtype as stored (e.g. `<f8`, `<u2`; for .mat files the MATLAB class, e.g. `single`).
    pub dtype: String,
}

impl Array {
    /// The array with its leading axes of length 1 dropped (a (1, 128, 128, 3) array becomes
    /// (128, 128, 3)); at least one axis is kept. The values, in C order, are unchanged.
    pub fn drop_leading_singletons(mut self) -> Self {
        let k = self.shape.iter().take_while(|&&d| d == 1).count().min(self.shape.len().saturating_sub(1));
        self.shape.drain(..k);
        self
    }
}

/// Reorders `data`, stored column-major (Fortran order: the first index varies fastest) with
/// `shape`, into row-major (C) order of the same shape. `data.len()` must be the product of
/// `shape`.
pub fn fortran_to_c(shape: &[usize], data: &[f64]) -> Vec<f64> {
    let n = shape.len();
    if n < 2 || data.is_empty() {
        return data.to_vec();
    }
    // strides[k]: distance in `data` between neighbours along axis k.
    let mut strides = vec![1usize; n];
    for k in 1..n {
        strides[k] = strides[k - 1] * shape[k - 1];
    }
    let mut out = Vec::with_capacity(data.len());
    let mut index = vec![0usize; n];
    let mut at = 0usize;
    for _ in 0..data.len() {
        out.push(data[at]);
        // Advance the C-order multi-index (last axis fastest) and its Fortran offset.
        for k in (0..n).rev() {
            index[k] += 1;
            at += strides[k];
            if index[k] < shape[k] {
                break;
            }
            at -= strides[k] * shape[k];
            index[k] = 0;
        }
    }
    out
}

/// Reads a .npy array of float or integer type as f64, in C order (a Fortran-ordered file,
/// `fortran_order: True`, is reordered); refuses other dtypes and truncated files with a
/// message naming the file.
pub fn read(path: &Path) -> Result<Array> {
    let bytes = crate::input::read(path).map_err(|e| Error::io(path, "reading", e))?;
    from_bytes(&bytes, path)
}

/// [`read`] on the bytes of a .npy file already in memory; `path` names it in error messages.
pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Array> {
    check_header(bytes).map_err(|m| Error::bad_array(path, format!("not a valid .npy file: {m}")))?;
    let npy = npyz::NpyFile::new(&bytes[..]).map_err(|e| Error::bad_array(path, format!("not a valid .npy file: {e}")))?;
    let fortran = npy.order() == npyz::Order::Fortran;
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
    let data = if fortran { fortran_to_c(&shape, &data) } else { data };
    Ok(Array { shape, data, dtype })
}

/// Checks, before npyz parses it, that the header is the plain dictionary `numpy.save` writes
/// for a numeric array: `{'descr': '<f8', 'fortran_order': False, 'shape': (2, 3), }`, keys and
/// values being quoted strings, `True`/`False` or a tuple of integers whose product fits in 64
/// bits. npyz parses headers with a Python-literal grammar that backtracks exponentially
/// (fuzzing found a 139-byte file of 123 nested `[` and a 200-byte file of unclosed tuples and
/// dicts, each taking from 10 s to minutes), and multiplies the shape unchecked (a panic in debug
/// builds, also found by fuzzing). Structured dtypes, which penumbra does not read, are refused
/// here too.
fn check_header(bytes: &[u8]) -> Result<(), String> {
    if !bytes.starts_with(b"\x93NUMPY") || bytes.len() < 10 {
        return Ok(()); // npyz says what is wrong
    }
    let (len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        _ => (bytes.get(8..12).map_or(0, |b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize), 12),
    };
    let h = bytes.get(start..).unwrap_or_default();
    let h = &h[..len.min(h.len())];
    let mut at = 0;
    let bad = |at: usize, what: &str| format!("its header is not the dictionary numpy.save writes ({what} at header byte {at}); penumbra reads plain numeric arrays");
    let ws = |at: &mut usize| {
        while h.get(*at).is_some_and(|c| c.is_ascii_whitespace()) {
            *at += 1;
        }
    };
    let string = |at: &mut usize| -> Option<()> {
        let q = *h.get(*at).filter(|&&c| c == b'\'' || c == b'"')?;
        let end = h[*at + 1..].iter().position(|&c| c == q)?;
        *at += end + 2;
        Some(())
    };
    ws(&mut at);
    if h.get(at) != Some(&b'{') {
        return Err(bad(at, "no opening {"));
    }
    at += 1;
    loop {
        ws(&mut at);
        if h.get(at) == Some(&b'}') {
            break;
        }
        let key = at;
        string(&mut at).ok_or_else(|| bad(at, "expected a quoted key"))?;
        ws(&mut at);
        if h.get(at) != Some(&b':') {
            return Err(bad(at, "expected :"));
        }
        at += 1;
        ws(&mut at);
        match h.get(at) {
            Some(b'\'' | b'"') => string(&mut at).ok_or_else(|| bad(at, "unterminated string"))?,
            Some(b'(') => {
                at += 1;
                let mut count = 1u64;
                loop {
                    ws(&mut at);
                    if h.get(at) == Some(&b')') {
                        at += 1;
                        break;
                    }
                    let digits = h[at..].iter().take_while(|c| c.is_ascii_digit()).count();
                    let dim: u64 = std::str::from_utf8(&h[at..at + digits]).ok().and_then(|d| d.parse().ok()).ok_or_else(|| bad(at, "expected a dimension"))?;
                    count = count.checked_mul(dim).ok_or_else(|| format!("its shape has more elements than fit in 64 bits (header byte {key})"))?;
                    at += digits;
                    ws(&mut at);
                    match h.get(at) {
                        Some(b',') => at += 1,
                        Some(b')') => {}
                        _ => return Err(bad(at, "expected , or ) in the shape")),
                    }
                }
            }
            Some(b'T') if h[at..].starts_with(b"True") => at += 4,
            Some(b'F') if h[at..].starts_with(b"False") => at += 5,
            Some(b'[') => return Err(bad(at, "a structured dtype")),
            _ => return Err(bad(at, "expected a string, True, False or a shape")),
        }
        ws(&mut at);
        match h.get(at) {
            Some(b',') => at += 1,
            Some(b'}') => {}
            _ => return Err(bad(at, "expected , or }")),
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A streamed file is the one written whole; a short or long stream is an error and leaves
    /// no file under any name; rows read by seeking are the file's rows (f32 and f64), and
    /// files not read that way (Fortran order, a refused shape) say so.
    #[test]
    fn streamed_writes_and_row_reads() {
        let dir = std::env::temp_dir().join(format!("penumbra-npy-stream-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let values: Vec<f32> = (0..24).map(|i| i as f32 * 0.5 - 3.0).collect();
        let (whole, streamed) = (dir.join("whole.npy"), dir.join("streamed.npy"));
        write_f32(&whole, &[2, 3, 4], values.iter().copied()).unwrap();
        let mut s = F32Stream::create(&streamed, &[2, 3, 4]).unwrap();
        s.append(&values[..10]).unwrap();
        s.append(&values[10..]).unwrap();
        s.finish().unwrap();
        assert_eq!(std::fs::read(&whole).unwrap(), std::fs::read(&streamed).unwrap());
        let short = dir.join("short.npy");
        let mut s = F32Stream::create(&short, &[2, 3, 4]).unwrap();
        s.append(&values[..23]).unwrap();
        assert!(s.finish().unwrap_err().to_string().contains("1 values short of its shape"));
        let mut s = F32Stream::create(&short, &[2, 3]).unwrap();
        assert!(s.append(&values).is_err());
        drop(s);
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 2, "nothing left of the failed streams");
        let f64s: Vec<f64> = values.iter().map(|&v| v as f64).collect();
        write_f64(&dir.join("f64.npy"), &[2, 3, 4], &f64s).unwrap();
        for p in [&whole, &dir.join("f64.npy")] {
            let (shape, rows) = read_rows(p, |s| Some(s[2]), &[5, 0, 2]).unwrap().unwrap();
            assert_eq!(shape, vec![2, 3, 4]);
            assert_eq!(rows, vec![f64s[20..24].to_vec(), f64s[0..4].to_vec(), f64s[8..12].to_vec()]);
            assert!(read_rows(p, |s| Some(s[2]), &[6]).unwrap_err().to_string().contains("row 6 is past its end"));
            assert!(read_rows(p, |_| None, &[0]).unwrap().is_none());
        }
        let fortran = dir.join("fortran.npy");
        let mut bytes = Vec::new();
        let mut w = npyz::WriteOptions::new().default_dtype().shape(&[2, 3]).order(npyz::Order::Fortran).writer(&mut bytes).begin_nd().unwrap();
        w.extend(f64s[..6].iter().copied()).unwrap();
        w.finish().unwrap();
        std::fs::write(&fortran, &bytes).unwrap();
        assert!(read_rows(&fortran, |s| Some(s[1]), &[0]).unwrap().is_none());
        std::fs::remove_dir_all(&dir).unwrap();
    }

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

    /// Regression (the npy fuzz target): 123 nested brackets in a 139-byte header, and a header
    /// of unclosed tuples and dicts, made npyz's parser backtrack for 10 s to minutes; now refused
    /// at once.
    #[test]
    fn headers_npyz_cannot_parse_quickly_are_refused() {
        let mut bytes = b"\x93NUMPY\x01\x00\x76\x00{".to_vec();
        bytes.extend(std::iter::repeat_n(b'[', 123));
        bytes.extend(b"'dfo\xe5");
        assert_eq!(bytes.len(), 139);
        let t = std::time::Instant::now();
        let e = from_bytes(&bytes, Path::new("deep.npy")).unwrap_err().to_string();
        assert!(e.starts_with("deep.npy: not a valid .npy file: its header is not the dictionary numpy.save writes"), "{e}");
        // The second, as the fuzzer saved it: 171 s in npyz (fuzz build).
        let slow = include_bytes!("../../fixtures/fuzz/npy-header-171s.npy");
        assert!(from_bytes(slow, Path::new("slow.npy")).unwrap_err().to_string().contains("not the dictionary numpy.save writes"));
        assert!(t.elapsed().as_secs_f64() < 1.0);
        // Structured dtypes are refused by name.
        let mut st = b"\x93NUMPY\x01\x00".to_vec();
        let h = "{'descr': [('a', '<f4'), ('b', '<i4')], 'fortran_order': False, 'shape': (1,), }";
        let h = format!("{h:<117}\n");
        st.extend((h.len() as u16).to_le_bytes());
        st.extend(h.as_bytes());
        st.extend([0u8; 8]);
        let e = from_bytes(&st, Path::new("s.npy")).unwrap_err().to_string();
        assert!(e.contains("a structured dtype"), "{e}");
    }

    /// A hand-made Fortran-ordered file (as `numpy.save(np.asfortranarray(a))` writes it) reads
    /// back in C order; the reordering matches a direct index computation in 3-D too.
    #[test]
    fn fortran_order_is_read_in_c_order() {
        let file = |shape: &str, values: &[f64]| {
            let h = format!("{{'descr': '<f8', 'fortran_order': True, 'shape': {shape}, }}");
            let h = format!("{h:<117}\n");
            let mut b = b"\x93NUMPY\x01\x00".to_vec();
            b.extend((h.len() as u16).to_le_bytes());
            b.extend(h.as_bytes());
            values.iter().for_each(|v| b.extend(v.to_le_bytes()));
            b
        };
        // a = [[1, 2, 3], [4, 5, 6]] stored column by column.
        let a = from_bytes(&file("(2, 3)", &[1.0, 4.0, 2.0, 5.0, 3.0, 6.0]), Path::new("f.npy")).unwrap();
        assert_eq!(a.shape, vec![2, 3]);
        assert_eq!(a.data, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        // 3-D: value at (i, j, k) = 100 i + 10 j + k, stored with i fastest.
        let (d0, d1, d2) = (2, 3, 4);
        let stored: Vec<f64> = (0..d2).flat_map(|k| (0..d1).flat_map(move |j| (0..d0).map(move |i| (100 * i + 10 * j + k) as f64))).collect();
        let b = from_bytes(&file("(2, 3, 4)", &stored), Path::new("g.npy")).unwrap();
        let want: Vec<f64> = (0..d0).flat_map(|i| (0..d1).flat_map(move |j| (0..d2).map(move |k| (100 * i + 10 * j + k) as f64))).collect();
        assert_eq!(b.data, want);
        // 1-D and empty arrays are the same in both orders.
        assert_eq!(from_bytes(&file("(3,)", &[1.0, 2.0, 3.0]), Path::new("h.npy")).unwrap().data, vec![1.0, 2.0, 3.0]);
        assert!(from_bytes(&file("(0, 2)", &[]), Path::new("e.npy")).unwrap().data.is_empty());
        let s = Array { shape: vec![1, 1, 4, 1], data: vec![0.0; 4], dtype: String::new() }.drop_leading_singletons();
        assert_eq!(s.shape, vec![4, 1]);
        assert_eq!(Array { shape: vec![1, 1], data: vec![0.0], dtype: String::new() }.drop_leading_singletons().shape, vec![1]);
    }

    /// Regression (the npy fuzz target): a shape whose product overflows u64 made npyz panic
    /// ("attempt to multiply with overflow") in debug builds; now an error naming the file.
    #[test]
    fn shape_overflowing_u64_is_refused() {
        let header = |shape: &str| {
            let h = format!("{{'descr': '<u2', 'fortran_order': False, 'shape': {shape}, }}");
            let h = format!("{h:<117}\n");
            let mut b = b"\x93NUMPY\x01\x00".to_vec();
            b.extend((h.len() as u16).to_le_bytes());
            b.extend(h.as_bytes());
            b.extend([0u8; 16]);
            b
        };
        let e = from_bytes(&header("(0000000000000000000000013702566476547300460, 02)"), Path::new("big.npy")).unwrap_err().to_string();
        assert!(e.starts_with("big.npy: not a valid .npy file: its shape has more elements than fit in 64 bits"), "{e}");
        let e = from_bytes(&header("(4294967296, 4294967296)"), Path::new("big.npy")).unwrap_err().to_string();
        assert!(e.contains("64 bits"), "{e}");
        // Large but representable: refused by the size check, naming the shape.
        let e = from_bytes(&header("(1000000, 1000000)"), Path::new("big.npy")).unwrap_err().to_string();
        assert!(e.contains("needs 1000000000000 values"), "{e}");
        assert_eq!(from_bytes(&header("(2, 4)"), Path::new("ok.npy")).unwrap().data, vec![0.0; 8]);
    }
}
