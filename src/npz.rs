//! Writes NumPy `.npz` archives (uncompressed zip of `.npy` v1.0 arrays), readable with
//! `numpy.load` and nothing of ours.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use zip::write::SimpleFileOptions;

#[derive(Debug, thiserror::Error)]
pub enum NpzError {
    #[error("cannot write {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("cannot write zip archive {path}: {source}")]
    Zip { path: String, source: zip::result::ZipError },
    #[error("array `{name}` has {len} elements, its shape {shape:?} needs {expected}")]
    Shape { name: String, len: usize, shape: Vec<usize>, expected: usize },
}

/// Element types we store, with their NumPy type strings.
pub trait NpyElement: Copy {
    const DESCR: &'static str;
    fn write_le(self, out: &mut Vec<u8>);
}

macro_rules! element {
    ($t:ty, $d:expr) => {
        impl NpyElement for $t {
            const DESCR: &'static str = $d;
            fn write_le(self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
        }
    };
}
element!(u8, "|u1");
element!(u16, "<u2");
element!(u32, "<u4");
element!(u64, "<u8");
element!(f32, "<f4");

/// The bytes of one `.npy` file.
pub fn npy_bytes<T: NpyElement>(shape: &[usize], data: &[T]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape_text = if shape.len() == 1 { format!("({},)", dims[0]) } else { format!("({})", dims.join(", ")) };
    let mut header = format!("{{'descr': '{}', 'fortran_order': False, 'shape': {}, }}", T::DESCR, shape_text);
    // Magic (6) + version (2) + length (2) + header must be a multiple of 64, ending in '\n'.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + std::mem::size_of_val(data));
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for &x in data {
        x.write_le(&mut out);
    }
    out
}

pub struct NpzWriter {
    path: String,
    zip: zip::ZipWriter<BufWriter<File>>,
}

impl NpzWriter {
    pub fn create(path: &Path) -> Result<Self, NpzError> {
        let name = path.display().to_string();
        let file = File::create(path).map_err(|source| NpzError::Io { path: name.clone(), source })?;
        Ok(NpzWriter { path: name, zip: zip::ZipWriter::new(BufWriter::new(file)) })
    }

    pub fn add<T: NpyElement>(&mut self, name: &str, shape: &[usize], data: &[T]) -> Result<(), NpzError> {
        let expected: usize = shape.iter().product();
        if expected != data.len() {
            return Err(NpzError::Shape { name: name.to_string(), len: data.len(), shape: shape.to_vec(), expected });
        }
        let options = SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored).large_file(true);
        let zip_err = |source| NpzError::Zip { path: self.path.clone(), source };
        self.zip.start_file(format!("{name}.npy"), options).map_err(zip_err)?;
        self.zip.write_all(&npy_bytes(shape, data)).map_err(|source| NpzError::Io { path: self.path.clone(), source })
    }

    pub fn finish(self) -> Result<(), NpzError> {
        let path = self.path.clone();
        self.zip.finish().map_err(|source| NpzError::Zip { path, source })?;
        Ok(())
    }
}
