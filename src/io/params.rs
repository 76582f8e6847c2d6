//! Numeric arrays for Python users: `.npz` (float32 arrays, `numpy.load` reads them), written
//! atomically. Names and metadata go to a JSON sidecar (npz readers in Rust cannot read strings).

use std::io::Cursor;
use std::path::Path;

use npyz::WriterBuilder;
use npyz::npz::NpzWriter;

use crate::error::WriteError;
use crate::io::atomic::write_bytes_atomic;

/// One array: name, shape, values (row-major).
pub type NamedArray<'a> = (&'a str, Vec<u64>, &'a [f32]);

/// Encodes arrays as npz bytes.
///
/// # Errors
/// When a shape does not match its values.
pub fn encode_npz(arrays: &[NamedArray]) -> std::io::Result<Vec<u8>> {
    let mut buf = Cursor::new(Vec::new());
    {
        let mut npz = NpzWriter::new(&mut buf);
        // A fixed member time (the DOS epoch) so that equal arrays give equal files.
        let options = npyz::zip::write::FileOptions::default()
            .last_modified_time(npyz::zip::DateTime::default());
        for (name, shape, data) in arrays {
            if shape.iter().product::<u64>() != data.len() as u64 {
                return Err(std::io::Error::other(format!(
                    "array {name}: shape {shape:?} holds {} values",
                    data.len()
                )));
            }
            let mut w = npz
                .array::<f32>(name, options)?
                .default_dtype()
                .shape(shape)
                .begin_nd()?;
            w.extend(data.iter().copied())?;
            w.finish()?;
        }
        npz.zip_writer().finish()?;
    }
    Ok(buf.into_inner())
}

/// Writes an npz file atomically.
///
/// # Errors
/// [`WriteError`].
pub fn write_npz(path: &Path, arrays: &[NamedArray]) -> Result<(), WriteError> {
    let bytes = encode_npz(arrays).map_err(|source| WriteError {
        path: path.to_path_buf(),
        source,
    })?;
    write_bytes_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npz_round_trip() {
        let a = [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0];
        let bytes = encode_npz(&[("a", vec![2, 3], &a), ("b", vec![1], &[7.0])]).unwrap();
        let mut arch = npyz::npz::NpzArchive::new(Cursor::new(bytes)).unwrap();
        let arr = arch.by_name("a").unwrap().unwrap();
        assert_eq!(arr.shape(), &[2, 3]);
        assert_eq!(arr.into_vec::<f32>().unwrap(), a.to_vec());
        assert!(encode_npz(&[("c", vec![4], &a)]).is_err());
    }
}
