//! Collision-mesh vertices from STL (binary or ASCII) and Wavefront OBJ files.
//!
//! Only the vertex positions are read: that is all a covering fit needs. Vertices are scaled,
//! checked (finite, `|v| <= MAX_COORD`) and deduplicated (bit-exact, first occurrence kept).

use std::collections::HashMap;
use std::path::Path;

use super::{MAX_COORD, MAX_MESH_BYTES, MAX_OBJ_VERTICES, MAX_TRIANGLES};
use crate::error::{Error, Result};

/// A triangle mesh with deduplicated vertices.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    pub vertices: Vec<[f64; 3]>,
    /// Indices into `vertices` (polygons are fanned into triangles).
    pub triangles: Vec<[u32; 3]>,
}

/// Loads the distinct vertices of a `.stl` or `.obj` mesh, each multiplied component-wise by
/// `scale`.
pub fn load_mesh_vertices(path: &Path, scale: [f64; 3]) -> Result<Vec<[f64; 3]>> {
    load_mesh(path, scale).map(|m| m.vertices)
}

/// Loads a `.stl` or `.obj` mesh: deduplicated, scaled vertices and triangles.
pub fn load_mesh(path: &Path, scale: [f64; 3]) -> Result<Mesh> {
    for (index, &s) in scale.iter().enumerate() {
        if !s.is_finite() {
            return Err(Error::NonFinite {
                what: format!("{}: mesh scale", path.display()),
                index,
                value: s,
            });
        }
        if s.abs() > MAX_COORD {
            return Err(Error::invalid(
                format!("{}: mesh scale", path.display()),
                format!("{s} is too large"),
            ));
        }
    }
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    let ext = match ext.as_deref() {
        Some(e @ ("stl" | "obj")) => e.to_string(),
        other => {
            return Err(Error::file(
                path,
                format!("unsupported mesh format {:?}; supported: .stl, .obj", other.unwrap_or("")),
            ))
        }
    };
    let io = |source| Error::Io { path: path.to_path_buf(), source };
    let len = std::fs::metadata(path).map_err(io)?.len();
    if len > MAX_MESH_BYTES {
        return Err(Error::file(
            path,
            format!("mesh is {len} bytes, more than the {MAX_MESH_BYTES} allowed"),
        ));
    }
    let bytes = std::fs::read(path).map_err(io)?;
    let mut sink = VertexSink::new(path, scale);
    if ext == "stl" {
        parse_stl(&bytes, &mut sink)?;
    } else {
        parse_obj(&bytes, &mut sink)?;
    }
    if sink.mesh.vertices.is_empty() {
        return Err(Error::file(path, "mesh has no vertices"));
    }
    Ok(sink.mesh)
}

/// Collects scaled, validated, deduplicated vertices and the triangles between them.
struct VertexSink<'p> {
    path: &'p Path,
    scale: [f64; 3],
    index: HashMap<[u64; 3], u32>,
    mesh: Mesh,
}

impl<'p> VertexSink<'p> {
    fn new(path: &'p Path, scale: [f64; 3]) -> Self {
        VertexSink { path, scale, index: HashMap::new(), mesh: Mesh::default() }
    }

    /// Adds one vertex and returns its index; `element` names where it came from
    /// ("triangle 3", "line 12").
    fn push(&mut self, raw: [f64; 3], element: impl Fn() -> String) -> Result<u32> {
        let mut v = [0.0; 3];
        for ((o, r), s) in v.iter_mut().zip(raw).zip(self.scale) {
            let x = r * s;
            if !x.is_finite() || x.abs() > MAX_COORD {
                return Err(Error::invalid(
                    format!("{}: {}", self.path.display(), element()),
                    format!("vertex coordinate {x} is non-finite or exceeds {MAX_COORD} m"),
                ));
            }
            *o = x + 0.0; // folds -0.0 into 0.0 so both deduplicate together
        }
        let next = self.mesh.vertices.len();
        let id = *self.index.entry(v.map(f64::to_bits)).or_insert(next as u32);
        if id as usize == next {
            self.mesh.vertices.push(v);
        }
        Ok(id)
    }

    fn triangle(&mut self, t: [u32; 3]) -> Result<()> {
        if self.mesh.triangles.len() >= MAX_TRIANGLES {
            return Err(Error::file(self.path, format!("more than the {MAX_TRIANGLES} triangles allowed")));
        }
        self.mesh.triangles.push(t);
        Ok(())
    }
}

/// Binary when the size is exactly `84 + 50·n` (even if the header starts with "solid"),
/// unless the whole file is ASCII text that looks like an ASCII STL.
fn parse_stl(bytes: &[u8], sink: &mut VertexSink) -> Result<()> {
    let declared = bytes.get(80..84).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
    let size_matches = declared.is_some_and(|n| 84 + 50 * u64::from(n) == bytes.len() as u64);
    let starts_solid = bytes.trim_ascii_start().starts_with(b"solid");
    if size_matches && !(starts_solid && looks_like_ascii_stl(bytes)) {
        return parse_binary_stl(bytes, sink);
    }
    if starts_solid && bytes.iter().all(|&b| b.is_ascii() && b != 0) {
        return parse_ascii_stl(bytes, sink);
    }
    let path = sink.path;
    match declared {
        None => Err(Error::file(
            path,
            format!("truncated STL: {} bytes, a binary STL needs at least 84", bytes.len()),
        )),
        Some(n) => Err(Error::file(
            path,
            format!(
                "truncated or corrupt binary STL: the header declares {n} triangles ({} bytes) but the file has {} bytes",
                84 + 50 * u64::from(n),
                bytes.len()
            ),
        )),
    }
}

fn looks_like_ascii_stl(bytes: &[u8]) -> bool {
    bytes.iter().all(|&b| b.is_ascii() && b != 0)
        && bytes.windows(5).any(|w| w == b"facet")
        && bytes.windows(8).any(|w| w == b"endsolid")
}

fn parse_binary_stl(bytes: &[u8], sink: &mut VertexSink) -> Result<()> {
    let n = bytes.get(80..84).map_or(0, |b| u32::from_le_bytes([b[0], b[1], b[2], b[3]])) as usize;
    if n > MAX_TRIANGLES {
        return Err(Error::file(sink.path, format!("{n} triangles, more than the {MAX_TRIANGLES} allowed")));
    }
    if n == 0 {
        return Err(Error::file(sink.path, "binary STL declares 0 triangles"));
    }
    sink.mesh.triangles.reserve(n);
    let body = bytes.get(84..).unwrap_or(&[]);
    for (t, facet) in body.chunks_exact(50).enumerate() {
        // 12 bytes of normal, then three vertices of three little-endian f32.
        let mut tri = [0u32; 3];
        for (k, slot) in tri.iter_mut().enumerate() {
            let mut v = [0.0; 3];
            for (c, x) in v.iter_mut().enumerate() {
                let at = 12 + 12 * k + 4 * c;
                let b = facet.get(at..at + 4).unwrap_or(&[0, 0, 0, 0]);
                *x = f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]]));
            }
            *slot = sink.push(v, || format!("triangle {t} vertex {k}"))?;
        }
        sink.triangle(tri)?;
    }
    Ok(())
}

fn parse_ascii_stl(bytes: &[u8], sink: &mut VertexSink) -> Result<()> {
    let path = sink.path;
    let text = std::str::from_utf8(bytes).map_err(|e| {
        Error::file(path, format!("neither a binary STL (size mismatch) nor ASCII text: {e}"))
    })?;
    let mut pending: Vec<u32> = Vec::with_capacity(3);
    let mut ended = false;
    for (i, line) in text.lines().enumerate() {
        let mut tok = line.split_whitespace();
        match tok.next() {
            Some("vertex") => {
                let v = parse_three(&mut tok)
                    .ok_or_else(|| Error::file(path, format!("line {}: malformed vertex {line:?}", i + 1)))?;
                pending.push(sink.push(v, || format!("line {}", i + 1))?);
                if let [a, b, c] = pending[..] {
                    sink.triangle([a, b, c])?;
                    pending.clear();
                }
            }
            Some("endsolid") => ended = true,
            _ => {}
        }
    }
    if !ended {
        return Err(Error::file(path, "truncated ASCII STL: no endsolid"));
    }
    if sink.mesh.triangles.is_empty() || !pending.is_empty() {
        return Err(Error::file(path, "corrupt ASCII STL: the vertex count is not a positive multiple of 3"));
    }
    Ok(())
}

fn parse_three<'a>(tok: &mut impl Iterator<Item = &'a str>) -> Option<[f64; 3]> {
    let mut v = [0.0; 3];
    for slot in &mut v {
        *slot = tok.next()?.parse().ok()?;
    }
    Some(v)
}

/// `v x y z [w]` and `f a b c ...` lines (`a` may be `i`, `i/t`, `i/t/n`, `i//n`, negative =
/// relative); everything else is ignored.
fn parse_obj(bytes: &[u8], sink: &mut VertexSink) -> Result<()> {
    let path = sink.path;
    // OBJ vertex number (0-based) → deduplicated index.
    let mut ids: Vec<u32> = Vec::new();
    for (i, line) in bytes.split(|&b| b == b'\n').enumerate() {
        let line = line.trim_ascii_start();
        let is = |tag: &[u8]| {
            line.strip_prefix(tag).is_some_and(|rest| rest.first().is_some_and(u8::is_ascii_whitespace))
        };
        let bad = |what: &str| Error::file(path, format!("line {}: malformed {what} line", i + 1));
        let text = || std::str::from_utf8(line.get(1..).unwrap_or(&[])).ok();
        if is(b"v") {
            if ids.len() >= MAX_OBJ_VERTICES {
                return Err(Error::file(path, format!("more than the {MAX_OBJ_VERTICES} vertices allowed")));
            }
            let v =
                text().and_then(|s| parse_three(&mut s.split_whitespace())).ok_or_else(|| bad("vertex"))?;
            ids.push(sink.push(v, || format!("line {}", i + 1))?);
        } else if is(b"f") {
            let corners: Option<Vec<u32>> =
                text().ok_or_else(|| bad("face"))?.split_whitespace().map(|t| obj_index(t, &ids)).collect();
            let corners = corners.filter(|c| c.len() >= 3).ok_or_else(|| bad("face"))?;
            for w in 1..corners.len() - 1 {
                sink.triangle([corners[0], corners[w], corners[w + 1]])?;
            }
        }
    }
    Ok(())
}

/// One face corner (`i`, `i/t`, `i/t/n`, `i//n`) → deduplicated vertex index.
fn obj_index(token: &str, ids: &[u32]) -> Option<u32> {
    let n: i64 = token.split('/').next()?.parse().ok()?;
    let k = match n {
        n if n > 0 => usize::try_from(n - 1).ok()?,
        n if n < 0 => ids.len().checked_sub(usize::try_from(n.checked_neg()?).ok()?)?,
        _ => return None,
    };
    ids.get(k).copied()
}

/// Test helpers shared with the other modules' tests.
#[cfg(test)]
pub(crate) mod testutil {
    use std::path::{Path, PathBuf};

    /// A fresh, empty temporary folder for one test.
    pub fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("urdf_kit_{}_{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create temp dir");
        dir
    }

    /// Writes a binary STL whose 80-byte header starts with "solid" (as many exporters do).
    pub fn write_binary_stl(path: &Path, triangles: &[[[f32; 3]; 3]]) {
        let mut b = Vec::new();
        let mut header = b"solid exported by a test".to_vec();
        header.resize(80, b' ');
        b.extend_from_slice(&header);
        b.extend_from_slice(&(triangles.len() as u32).to_le_bytes());
        for t in triangles {
            b.extend_from_slice(&[0u8; 12]);
            for v in t {
                for c in v {
                    b.extend_from_slice(&c.to_le_bytes());
                }
            }
            b.extend_from_slice(&[0u8; 2]);
        }
        std::fs::write(path, b).expect("write stl");
    }

    /// Writes an ASCII STL.
    pub fn write_ascii_stl(path: &Path, triangles: &[[[f32; 3]; 3]]) {
        let mut s = String::from("solid test\n");
        for t in triangles {
            s.push_str("  facet normal 0 0 0\n    outer loop\n");
            for v in t {
                s.push_str(&format!("      vertex {:e} {:e} {:e}\n", v[0], v[1], v[2]));
            }
            s.push_str("    endloop\n  endfacet\n");
        }
        s.push_str("endsolid test\n");
        std::fs::write(path, s).expect("write ascii stl");
    }

    /// The 12 triangles of an axis-aligned box `[-h, h]`.
    pub fn box_triangles(h: [f32; 3]) -> Vec<[[f32; 3]; 3]> {
        let c = |i: usize| {
            [
                if i & 1 == 0 { -h[0] } else { h[0] },
                if i & 2 == 0 { -h[1] } else { h[1] },
                if i & 4 == 0 { -h[2] } else { h[2] },
            ]
        };
        let quads = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]];
        quads.iter().flat_map(|q| [[c(q[0]), c(q[1]), c(q[2])], [c(q[0]), c(q[2]), c(q[3])]]).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::testutil::*;
    use super::*;

    fn sorted(mut v: Vec<[f64; 3]>) -> Vec<[f64; 3]> {
        v.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
        v
    }

    #[test]
    fn binary_stl_starting_with_solid_round_trips_and_dedups() {
        let dir = temp_dir("bin_stl");
        let p = dir.join("box.STL");
        write_binary_stl(&p, &box_triangles([0.1, 0.2, 0.3]));
        let v = load_mesh_vertices(&p, [1.0, 1.0, 1.0]).expect("load");
        assert_eq!(v.len(), 8);
        for x in &v {
            approx::assert_abs_diff_eq!(x[0].abs(), 0.1, epsilon = 1e-7);
            approx::assert_abs_diff_eq!(x[2].abs(), 0.3, epsilon = 1e-7);
        }
        let scaled = load_mesh_vertices(&p, [2.0, 1.0, -1.0]).expect("load scaled");
        assert!(scaled.iter().all(|x| (x[0].abs() - 0.2).abs() < 1e-6));
    }

    #[test]
    fn ascii_stl_matches_binary() {
        let dir = temp_dir("ascii_stl");
        let tris = box_triangles([0.5, 0.25, 0.125]);
        write_ascii_stl(&dir.join("a.stl"), &tris);
        write_binary_stl(&dir.join("b.stl"), &tris);
        let a = load_mesh_vertices(&dir.join("a.stl"), [1.0; 3]).expect("ascii");
        let b = load_mesh_vertices(&dir.join("b.stl"), [1.0; 3]).expect("binary");
        assert_eq!(sorted(a), sorted(b));
    }

    #[test]
    fn obj_vertices_only() {
        let dir = temp_dir("obj");
        let p = dir.join("m.obj");
        std::fs::write(
            &p,
            "# c\nmtllib x.mtl\nv 1 2 3\nv 1 2 3 1.0\nvn 0 0 1\nvt 0 0\nv\t-1 0 0.5\nf 1 2 3\n",
        )
        .expect("w");
        let v = load_mesh_vertices(&p, [1.0; 3]).expect("obj");
        assert_eq!(v, vec![[1.0, 2.0, 3.0], [-1.0, 0.0, 0.5]]);
        let m = load_mesh(&p, [1.0; 3]).expect("obj mesh");
        assert_eq!(m.triangles, vec![[0, 0, 1]]);
        std::fs::write(&p, "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1/1/1 2//1 3 -1\n").expect("w");
        assert_eq!(load_mesh(&p, [1.0; 3]).expect("quad").triangles, vec![[0, 1, 2], [0, 2, 3]]);
        std::fs::write(&p, "v 0 0 0\nf 1 2 3\n").expect("w");
        assert!(matches!(load_mesh(&p, [1.0; 3]), Err(Error::File { .. })));
        std::fs::write(&p, "v 1 2\n").expect("w");
        let e = load_mesh_vertices(&p, [1.0; 3]).unwrap_err();
        assert!(matches!(e, Error::File { .. }) && e.to_string().contains("line 1"), "{e}");
    }

    #[test]
    fn truncated_and_corrupt_stl_are_file_errors() {
        let dir = temp_dir("trunc");
        let p = dir.join("t.stl");
        write_binary_stl(&p, &box_triangles([1.0; 3]));
        let full = std::fs::read(&p).expect("r");
        for cut in [10, 83, 84 + 50 * 3 + 7, full.len() - 1] {
            std::fs::write(&p, &full[..cut]).expect("w");
            let e = load_mesh_vertices(&p, [1.0; 3]).unwrap_err();
            assert!(matches!(e, Error::File { .. }), "{cut}: {e}");
            assert!(e.to_string().contains("t.stl"), "{e}");
        }
        // A header declaring a huge count is refused before anything is allocated.
        let mut huge = full.clone();
        huge[80..84].copy_from_slice(&u32::MAX.to_le_bytes());
        std::fs::write(&p, &huge).expect("w");
        assert!(matches!(load_mesh_vertices(&p, [1.0; 3]), Err(Error::File { .. })));
        // ASCII without endsolid.
        write_ascii_stl(&p, &box_triangles([1.0; 3]));
        let text = std::fs::read_to_string(&p).expect("r");
        std::fs::write(&p, &text[..text.len() / 2]).expect("w");
        let e = load_mesh_vertices(&p, [1.0; 3]).unwrap_err();
        assert!(matches!(e, Error::File { .. }), "{e}");
    }

    #[test]
    fn nan_vertex_and_huge_scale_are_invalid() {
        let dir = temp_dir("nan");
        let p = dir.join("n.stl");
        let mut tris = box_triangles([1.0; 3]);
        tris[3][1][2] = f32::NAN;
        write_binary_stl(&p, &tris);
        let e = load_mesh_vertices(&p, [1.0; 3]).unwrap_err();
        assert!(matches!(e, Error::InvalidValue { .. }) && e.to_string().contains("triangle 3"), "{e}");
        write_binary_stl(&p, &box_triangles([1.0; 3]));
        assert!(matches!(load_mesh_vertices(&p, [2e6, 1.0, 1.0]), Err(Error::InvalidValue { .. })));
        assert!(matches!(load_mesh_vertices(&p, [f64::NAN, 1.0, 1.0]), Err(Error::NonFinite { .. })));
    }

    #[test]
    fn unsupported_and_missing() {
        let dir = temp_dir("unsup");
        for name in ["m.dae", "m.ply", "noext"] {
            let p = dir.join(name);
            std::fs::write(&p, "x").expect("w");
            let e = load_mesh_vertices(&p, [1.0; 3]).unwrap_err();
            assert!(e.to_string().contains("supported: .stl, .obj"), "{e}");
        }
        let e = load_mesh_vertices(&dir.join("gone.stl"), [1.0; 3]).unwrap_err();
        assert!(matches!(e, Error::Io { .. }) && e.to_string().contains("gone.stl"), "{e}");
        std::fs::write(dir.join("e.obj"), "# nothing\n").expect("w");
        assert!(matches!(load_mesh_vertices(&dir.join("e.obj"), [1.0; 3]), Err(Error::File { .. })));
    }
}
