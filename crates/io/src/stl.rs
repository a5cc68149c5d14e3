//! STL meshes, ascii and binary.
//!
//! Reading goes through `stl_io`, which merges identical vertices. Two traps of real files are
//! handled here: a binary file whose 80-byte header happens to start with `solid` (common from
//! CAD exporters) is recognised by its exact size `84 + 50·n`, and a binary file shorter than
//! its triangle count says is reported as truncated before any parsing.

use std::io::{Cursor, Write};
use std::path::Path;

use binpick_core::{Mesh, Point3};

use crate::error::{read_bytes, IoError, Result};
use crate::write::{atomic_write, werr};

/// How an STL file is encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StlEncoding {
    /// `solid ... endsolid` text.
    Ascii,
    /// 80-byte header, triangle count, 50 bytes per triangle (the default).
    #[default]
    Binary,
}

fn binary_count(bytes: &[u8]) -> Option<usize> {
    let c = bytes.get(80..84)?;
    Some(u32::from_le_bytes([c[0], c[1], c[2], c[3]]) as usize)
}

/// Reads an STL file (ascii or binary, detected from the content).
///
/// # Errors
/// [`IoError::Format`] for an empty, truncated or malformed file or non-finite vertices.
pub fn read_stl(path: &Path) -> Result<Mesh> {
    let mut bytes = read_bytes(path)?;
    if bytes.is_empty() {
        return Err(IoError::format(path, "empty file"));
    }
    let exact_binary = binary_count(&bytes).is_some_and(|n| bytes.len() as u64 == 84 + 50 * n as u64);
    let looks_ascii = bytes.starts_with(b"solid") && !exact_binary;
    if !looks_ascii {
        let n =
            binary_count(&bytes).ok_or_else(|| IoError::format(path, "too short for a binary STL (84-byte header)"))?;
        let need = 84 + 50 * n as u64;
        if (bytes.len() as u64) < need {
            return Err(IoError::format(
                path,
                format!("truncated binary STL: {n} triangles need {need} bytes, the file has {}", bytes.len()),
            ));
        }
        // A binary header that starts with "solid" would send stl_io's probe to the ascii parser.
        if bytes.starts_with(b"solid") {
            bytes[..5].copy_from_slice(b"SOLID");
        }
    }
    let m = stl_io::read_stl(&mut Cursor::new(&bytes))
        .map_err(|e| IoError::format(path, format!("cannot parse STL: {e}")))?;
    let vertices: Vec<Point3> = m.vertices.iter().map(|v| Point3::new(v[0] as f64, v[1] as f64, v[2] as f64)).collect();
    let mut faces = Vec::with_capacity(m.faces.len());
    for t in &m.faces {
        faces.push(t.vertices.map(|k| k as u32));
    }
    Mesh::new(vertices, faces).map_err(|e| IoError::format(path, e.to_string()))
}

/// Writes a mesh as STL (face normals computed from the corners).
///
/// # Errors
/// [`IoError::Io`] when the file cannot be written.
pub fn write_stl(path: &Path, mesh: &Mesh, encoding: StlEncoding) -> Result<()> {
    let tri = |i: usize| {
        let n = mesh.face_normal(i).unwrap_or_default();
        (n, mesh.triangle(i))
    };
    atomic_write(path, |w| match encoding {
        StlEncoding::Binary => {
            let tris: Vec<stl_io::Triangle> = (0..mesh.faces().len())
                .map(|i| {
                    let (n, c) = tri(i);
                    let v = |p: &Point3| stl_io::Vertex::new([p.x as f32, p.y as f32, p.z as f32]);
                    stl_io::Triangle {
                        normal: stl_io::Normal::new([n.x as f32, n.y as f32, n.z as f32]),
                        vertices: [v(&c[0]), v(&c[1]), v(&c[2])],
                    }
                })
                .collect();
            stl_io::write_stl(w, tris.iter()).map_err(werr(path))
        }
        StlEncoding::Ascii => {
            let e = werr(path);
            writeln!(w, "solid binpick").map_err(&e)?;
            for i in 0..mesh.faces().len() {
                let (n, c) = tri(i);
                writeln!(w, "  facet normal {:e} {:e} {:e}", n.x, n.y, n.z).map_err(&e)?;
                writeln!(w, "    outer loop").map_err(&e)?;
                for p in &c {
                    writeln!(w, "      vertex {:e} {:e} {:e}", p.x as f32, p.y as f32, p.z as f32).map_err(&e)?;
                }
                writeln!(w, "    endloop\n  endfacet").map_err(&e)?;
            }
            writeln!(w, "endsolid binpick").map_err(&e)
        }
    })
}
