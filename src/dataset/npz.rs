//! Minimal `.npz` reading and writing (uncompressed zip of `.npy` arrays, as `numpy.savez`
//! writes): little-endian float64 and uint8 arrays, C order.

use crate::{Error, Result};
use std::collections::BTreeMap;
use std::io::{Cursor, Read, Write};
use std::path::Path;

/// One array: its dtype, shape and raw little-endian data.
#[derive(Clone, Debug, PartialEq)]
pub enum NpyArray {
    F64 { shape: Vec<usize>, data: Vec<f64> },
    U8 { shape: Vec<usize>, data: Vec<u8> },
}

fn npy_bytes(arr: &NpyArray) -> Vec<u8> {
    let (descr, shape) = match arr {
        NpyArray::F64 { shape, .. } => ("<f8", shape),
        NpyArray::U8 { shape, .. } => ("|u1", shape),
    };
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape_s = match dims.len() {
        1 => format!("({},)", dims[0]),
        _ => format!("({})", dims.join(", ")),
    };
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape_s}, }}");
    // Pad so that magic(6)+version(2)+len(2)+header is a multiple of 64, ending in '\n'.
    let total = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len());
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    match arr {
        NpyArray::F64 { data, .. } => {
            out.reserve(data.len() * 8);
            for v in data {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
        NpyArray::U8 { data, .. } => out.extend_from_slice(data),
    }
    out
}

fn parse_npy(name: &str, b: &[u8]) -> std::result::Result<NpyArray, String> {
    if b.len() < 10 || &b[..6] != b"\x93NUMPY" {
        return Err(format!("array {name:?} is not an .npy array"));
    }
    let (hlen, start) = match b[6] {
        1 => (u16::from_le_bytes([b[8], b[9]]) as usize, 10),
        2 | 3 if b.len() >= 12 => (u32::from_le_bytes([b[8], b[9], b[10], b[11]]) as usize, 12),
        v => return Err(format!("array {name:?}: unsupported .npy version {v}")),
    };
    let header = b
        .get(start..start + hlen)
        .and_then(|h| std::str::from_utf8(h).ok())
        .ok_or_else(|| format!("array {name:?}: truncated header"))?;
    let field = |key: &str| -> std::result::Result<&str, String> {
        let k = format!("'{key}':");
        let i = header.find(&k).ok_or_else(|| format!("array {name:?}: header lacks {key}"))?;
        Ok(header[i + k.len()..].trim_start())
    };
    if field("fortran_order")?.starts_with("True") {
        return Err(format!("array {name:?}: Fortran order is not supported"));
    }
    let descr = field("descr")?;
    let descr = descr.trim_start_matches('\'').split('\'').next().unwrap_or("");
    let shape_s = field("shape")?;
    let close = shape_s.find(')').ok_or_else(|| format!("array {name:?}: bad shape"))?;
    let shape: Vec<usize> = shape_s[1..close]
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<usize>().map_err(|_| format!("array {name:?}: bad shape {s:?}")))
        .collect::<std::result::Result<_, _>>()?;
    // The header's claim is checked against the bytes present before anything is allocated
    // (a shape whose product overflows is corrupt, not empty).
    let count = shape
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .ok_or_else(|| format!("array {name:?}: shape {shape:?} overflows"))?;
    let body = &b[start + hlen..];
    match descr {
        "<f8" => {
            if Some(body.len()) != count.checked_mul(8) {
                return Err(format!("array {name:?}: {} data bytes for shape {shape:?}", body.len()));
            }
            let data = body.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect();
            Ok(NpyArray::F64 { shape, data })
        }
        "|u1" | "<u1" | "|b1" => {
            if body.len() != count {
                return Err(format!("array {name:?}: {} data bytes for shape {shape:?}", body.len()));
            }
            Ok(NpyArray::U8 { shape, data: body.to_vec() })
        }
        other => Err(format!("array {name:?}: dtype {other:?} not supported (need float64 or uint8)")),
    }
}

/// Writes named arrays as an uncompressed `.npz`, atomically.
pub fn write_npz(path: &Path, arrays: &[(&str, NpyArray)]) -> Result<()> {
    crate::io::atomic_write(path, |f| {
        let mut buf = Cursor::new(Vec::new());
        {
            let mut z = zip::ZipWriter::new(&mut buf);
            let opts = zip::write::SimpleFileOptions::default()
                .compression_method(zip::CompressionMethod::Stored)
                .large_file(true);
            for (name, arr) in arrays {
                z.start_file(format!("{name}.npy"), opts).map_err(|e| Error::file(path, e.to_string()))?;
                z.write_all(&npy_bytes(arr)).map_err(|e| Error::file(path, e.to_string()))?;
            }
            z.finish().map_err(|e| Error::file(path, e.to_string()))?;
        }
        f.write_all(buf.get_ref()).map_err(|source| Error::Io { path: path.to_path_buf(), source })
    })
}

/// Reads every array of an `.npz`. Corrupt, truncated or compressed files are
/// [`Error::File`] naming the path and the problem.
pub fn read_npz(path: &Path) -> Result<BTreeMap<String, NpyArray>> {
    let bytes = crate::io::read(path)?;
    let mut z = zip::ZipArchive::new(Cursor::new(bytes))
        .map_err(|e| Error::file(path, format!("not a valid .npz (zip) file: {e}")))?;
    let mut out = BTreeMap::new();
    for i in 0..z.len() {
        let mut entry = z.by_index(i).map_err(|e| Error::file(path, format!("corrupt entry {i}: {e}")))?;
        let name = entry
            .name()
            .map_err(|e| Error::file(path, format!("corrupt entry {i}: {e}")))?
            .trim_end_matches(".npy")
            .to_string();
        let mut data = Vec::new();
        entry.read_to_end(&mut data).map_err(|e| {
            Error::file(
                path,
                format!(
                    "cannot read array {name:?} (compressed .npz is not supported; use numpy.savez): {e}"
                ),
            )
        })?;
        let arr = parse_npy(&name, &data).map_err(|r| Error::file(path, r))?;
        out.insert(name, arr);
    }
    Ok(out)
}
