//! NumPy `.npz` archives (zip of `.npy` v1.0 arrays): written uncompressed, readable with
//! `numpy.load` and nothing of ours; read back (stored entries as `numpy.savez` writes them,
//! little-endian, C order) for
//! offline tools such as the EKF evaluation.

use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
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
    #[error("{path}: no array `{name}`")]
    Missing { path: String, name: String },
    #[error("{path}: array `{name}`: {problem}")]
    Format { path: String, name: String, problem: String },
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
element!(f64, "<f8");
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

/// One array read from an `.npz`, converted to f64 (every dtype we write converts exactly).
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    pub shape: Vec<usize>,
    pub data: Vec<f64>,
}

pub struct NpzReader {
    path: String,
    zip: zip::ZipArchive<BufReader<File>>,
}

impl NpzReader {
    pub fn open(path: &Path) -> Result<Self, NpzError> {
        let name = path.display().to_string();
        let file = File::open(path).map_err(|source| NpzError::Io { path: name.clone(), source })?;
        let zip = zip::ZipArchive::new(BufReader::new(file))
            .map_err(|source| NpzError::Zip { path: name.clone(), source })?;
        Ok(NpzReader { path: name, zip })
    }

    /// Whether the archive has an array `name` (optional arrays of newer shards).
    pub fn has(&self, name: &str) -> bool {
        self.zip.index_for_name(&format!("{name}.npy")).is_some()
    }

    pub fn read(&mut self, name: &str) -> Result<NpyArray, NpzError> {
        let format = |problem: String| NpzError::Format { path: self.path.clone(), name: name.to_string(), problem };
        let mut bytes = Vec::new();
        {
            let mut entry = self
                .zip
                .by_name(&format!("{name}.npy"))
                .map_err(|_| NpzError::Missing { path: self.path.clone(), name: name.to_string() })?;
            entry.read_to_end(&mut bytes).map_err(|source| NpzError::Io { path: self.path.clone(), source })?;
        }
        parse_npy(&bytes).map_err(format)
    }
}

fn parse_npy(bytes: &[u8]) -> Result<NpyArray, String> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err("not an .npy array (bad magic)".into());
    }
    let (header_len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12),
        v => return Err(format!("unsupported .npy version {v}")),
    };
    let header = std::str::from_utf8(bytes.get(start..start + header_len).ok_or("header cut off")?)
        .map_err(|_| "header is not text")?;
    let field = |key: &str| -> Result<&str, String> {
        let at = header.find(&format!("'{key}':")).ok_or(format!("header has no '{key}'"))?;
        Ok(header[at + key.len() + 3..].trim_start())
    };
    let descr = field("descr")?.trim_start_matches('\'').split('\'').next().unwrap_or("");
    if field("fortran_order")?.starts_with("True") {
        return Err("Fortran-ordered arrays are not supported".into());
    }
    let shape_text = field("shape")?;
    let shape_text = &shape_text[1..shape_text.find(')').ok_or("bad shape")?];
    let shape: Vec<usize> = shape_text
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().map_err(|_| format!("bad dimension '{s}'")))
        .collect::<Result<_, _>>()?;
    let count: usize = shape.iter().product();
    let body = &bytes[start + header_len..];
    // The converters get chunks_exact(size) slices, so their try_into() cannot fail.
    let (size, convert): (usize, fn(&[u8]) -> f64) = match descr {
        "<f4" => (4, |b| f32::from_le_bytes(b.try_into().unwrap()) as f64),
        "<f8" => (8, |b| f64::from_le_bytes(b.try_into().unwrap())),
        "|u1" => (1, |b| b[0] as f64),
        "|b1" => (1, |b| b[0] as f64),
        "<u2" => (2, |b| u16::from_le_bytes(b.try_into().unwrap()) as f64),
        "<u4" => (4, |b| u32::from_le_bytes(b.try_into().unwrap()) as f64),
        "<i4" => (4, |b| i32::from_le_bytes(b.try_into().unwrap()) as f64),
        "<u8" => (8, |b| u64::from_le_bytes(b.try_into().unwrap()) as f64),
        "<i8" => (8, |b| i64::from_le_bytes(b.try_into().unwrap()) as f64),
        other => return Err(format!("unsupported dtype '{other}'")),
    };
    if body.len() < count * size {
        return Err(format!("data cut off: {} bytes for {count} elements of {size}", body.len()));
    }
    Ok(NpyArray { shape, data: body[..count * size].chunks_exact(size).map(convert).collect() })
}
