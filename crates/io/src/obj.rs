//! Wavefront OBJ meshes.
//!
//! Reading goes through `tobj` with triangulation and a single index per vertex; every object
//! and group of the file is merged into one mesh, and material libraries are not loaded
//! (binpick needs geometry only). Writing emits `v`, optional `vn` and `f` lines with
//! positions in full f64 precision.

use std::io::{BufReader, Cursor, Write};
use std::path::Path;

use binpick_core::{Mesh, Point3, Vector3};

use crate::error::{read_bytes, IoError, Result};
use crate::write::{atomic_write, werr};

/// Reads an OBJ file as one triangle mesh.
///
/// # Errors
/// [`IoError::Format`] for an empty or malformed file, faces that refer to missing vertices,
/// or a file with no faces.
pub fn read_obj(path: &Path) -> Result<Mesh> {
    let bytes = read_bytes(path)?;
    if bytes.is_empty() {
        return Err(IoError::format(path, "empty file"));
    }
    if std::str::from_utf8(&bytes).is_err() {
        return Err(IoError::format(path, "not an OBJ file (not text)"));
    }
    let opts = tobj::LoadOptions { triangulate: true, single_index: true, ..Default::default() };
    let (models, _materials) =
        tobj::load_obj_buf(&mut BufReader::new(Cursor::new(&bytes)), &opts, |_| Err(tobj::LoadError::OpenFileFailed))
            .map_err(|e| IoError::format(path, format!("cannot parse OBJ: {e}")))?;
    let mut vertices = Vec::new();
    let mut normals: Vec<Vector3> = Vec::new();
    let mut all_have_normals = true;
    let mut faces = Vec::new();
    for m in &models {
        let mesh = &m.mesh;
        let base = vertices.len() as u32;
        let nv = mesh.positions.len() / 3;
        for p in mesh.positions.chunks_exact(3) {
            vertices.push(Point3::new(p[0], p[1], p[2]));
        }
        if mesh.normals.len() == mesh.positions.len() {
            normals.extend(mesh.normals.chunks_exact(3).map(|n| Vector3::new(n[0], n[1], n[2])));
        } else {
            all_have_normals = false;
        }
        for (k, f) in mesh.indices.chunks(3).enumerate() {
            if f.len() != 3 {
                return Err(IoError::format(path, format!("object `{}`: face {k} is not a triangle", m.name)));
            }
            if let Some(&bad) = f.iter().find(|&&i| i as usize >= nv) {
                return Err(IoError::format(
                    path,
                    format!("object `{}`: face {k} refers to missing vertex {bad}", m.name),
                ));
            }
            faces.push([base + f[0], base + f[1], base + f[2]]);
        }
    }
    if faces.is_empty() {
        return Err(IoError::format(path, "no faces"));
    }
    let mesh = Mesh::new(vertices, faces).map_err(|e| IoError::format(path, e.to_string()))?;
    let usable = all_have_normals && normals.iter().all(|n| n.iter().all(|v| v.is_finite()) && n.norm() > 1e-12);
    if usable {
        mesh.with_vertex_normals(normals).map_err(|e| IoError::format(path, e.to_string()))
    } else {
        Ok(mesh)
    }
}

/// Writes a mesh as OBJ (with `vn` lines when it has vertex normals).
///
/// # Errors
/// [`IoError::Io`] when the file cannot be written.
pub fn write_obj(path: &Path, mesh: &Mesh) -> Result<()> {
    atomic_write(path, |w| {
        let e = werr(path);
        writeln!(w, "# written by binpick").map_err(&e)?;
        for p in mesh.vertices() {
            writeln!(w, "v {} {} {}", p.x, p.y, p.z).map_err(&e)?;
        }
        if let Some(ns) = mesh.vertex_normals() {
            for n in ns {
                writeln!(w, "vn {} {} {}", n.x, n.y, n.z).map_err(&e)?;
            }
            for f in mesh.faces() {
                let [a, b, c] = f.map(|k| k + 1);
                writeln!(w, "f {a}//{a} {b}//{b} {c}//{c}").map_err(&e)?;
            }
        } else {
            for f in mesh.faces() {
                writeln!(w, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1).map_err(&e)?;
            }
        }
        Ok(())
    })
}
