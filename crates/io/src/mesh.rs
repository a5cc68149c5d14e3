//! Mesh files of any supported format, chosen by extension: `.stl`, `.obj`, `.ply`.

use std::path::Path;

use binpick_core::{Mesh, Real};

use crate::error::{extension, IoError, Result};

/// Reads a mesh from an STL, OBJ or PLY file; coordinates are taken as metres.
///
/// # Errors
/// [`IoError::Unsupported`] for another extension, and the format reader's errors.
pub fn read_mesh(path: &Path) -> Result<Mesh> {
    match extension(path).as_str() {
        "stl" => crate::stl::read_stl(path),
        "obj" => crate::obj::read_obj(path),
        "ply" => crate::ply::read_ply_mesh(path),
        other => Err(IoError::unsupported(path, format!("mesh extension `.{other}` (use .stl, .obj or .ply)"))),
    }
}

/// Reads a mesh and scales it to metres: `scale` is metres per file unit (0.001 for the
/// millimetres most CAD exports use).
///
/// # Errors
/// [`IoError::Field`] for a scale that is not finite and > 0, and those of [`read_mesh`].
pub fn read_mesh_scaled(path: &Path, scale: Real) -> Result<Mesh> {
    if !(scale.is_finite() && scale > 0.0) {
        return Err(IoError::field(path, "scale", scale, "metres per file unit must be finite and > 0"));
    }
    let mesh = read_mesh(path)?;
    if scale == 1.0 {
        return Ok(mesh);
    }
    let vertices = mesh.vertices().iter().map(|p| p * scale).collect();
    let scaled = Mesh::new(vertices, mesh.faces().to_vec()).map_err(|e| IoError::format(path, e.to_string()))?;
    match mesh.vertex_normals() {
        Some(n) => scaled.with_vertex_normals(n.to_vec()).map_err(|e| IoError::format(path, e.to_string())),
        None => Ok(scaled),
    }
}
