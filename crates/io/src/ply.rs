//! PLY point clouds and meshes: ascii and binary (both endians) in, ascii and binary
//! little-endian out.
//!
//! Reading keeps what binpick uses: the `vertex` element's `x y z` (any numeric type),
//! `nx ny nz` when all three are present, and the `face` element's `vertex_indices` (or
//! `vertex_index`) lists, fan-triangulated. Other elements and properties (colours,
//! confidences) are skipped. Positions and normals are written as `float`, the type every
//! viewer reads; that is 0.1 µm at 1 m.

use std::io::{BufReader, Cursor, Write};
use std::path::Path;

use binpick_core::{Mesh, OrientedCloud, Point3, PointCloud, Vector3};
use ply_rs_bw::parser::{Parser, Reader};
use ply_rs_bw::ply::{
    Addable, ElementDef, Encoding, Header, Property, PropertyAccess, PropertyAccessResult, PropertyDef, PropertyType,
    ScalarType,
};
use ply_rs_bw::writer::Writer;

use crate::error::{read_bytes, IoError, Result};
use crate::write::{atomic_write, werr};

/// How a PLY payload is encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PlyEncoding {
    /// Human-readable text.
    Ascii,
    /// Little-endian binary (compact and fast; the default).
    #[default]
    BinaryLittleEndian,
}

/// What a PLY file held.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PlyContent {
    /// Vertex positions.
    pub points: Vec<Point3>,
    /// Unit vertex normals, when the file had `nx ny nz`.
    pub normals: Option<Vec<Vector3>>,
    /// Triangles (polygons fan-triangulated).
    pub faces: Vec<[u32; 3]>,
    /// The payload encoding: "ascii", "binary_little_endian" or "binary_big_endian".
    pub encoding: &'static str,
}

#[derive(Debug, Default, Clone)]
struct VertexIn {
    v: [f64; 6],
}

fn vertex_slot(name: &str) -> Option<usize> {
    ["x", "y", "z", "nx", "ny", "nz"].iter().position(|n| *n == name)
}

impl PropertyAccess for VertexIn {
    fn new() -> Self {
        Self::default()
    }
    fn set_property(&mut self, name: &str, property: Property) -> PropertyAccessResult {
        let Some(k) = vertex_slot(name) else {
            return PropertyAccessResult::Ignored;
        };
        let value = match property {
            Property::Char(v) => v as f64,
            Property::UChar(v) => v as f64,
            Property::Short(v) => v as f64,
            Property::UShort(v) => v as f64,
            Property::Int(v) => v as f64,
            Property::UInt(v) => v as f64,
            Property::Float(v) => v as f64,
            Property::Double(v) => v,
            _ => return PropertyAccessResult::UnsupportedType,
        };
        self.v[k] = value;
        PropertyAccessResult::Set
    }
    fn set_float(&mut self, name: &str, value: f32) -> PropertyAccessResult {
        self.set_double(name, value as f64)
    }
    fn set_double(&mut self, name: &str, value: f64) -> PropertyAccessResult {
        match vertex_slot(name) {
            Some(k) => {
                self.v[k] = value;
                PropertyAccessResult::Set
            }
            None => PropertyAccessResult::Ignored,
        }
    }
}

#[derive(Debug, Default, Clone)]
struct FaceIn {
    idx: Vec<i64>,
}

impl PropertyAccess for FaceIn {
    fn new() -> Self {
        Self::default()
    }
    fn set_property(&mut self, name: &str, property: Property) -> PropertyAccessResult {
        if name != "vertex_indices" && name != "vertex_index" {
            return PropertyAccessResult::Ignored;
        }
        self.idx = match property {
            Property::ListChar(v) => v.into_iter().map(i64::from).collect(),
            Property::ListUChar(v) => v.into_iter().map(i64::from).collect(),
            Property::ListShort(v) => v.into_iter().map(i64::from).collect(),
            Property::ListUShort(v) => v.into_iter().map(i64::from).collect(),
            Property::ListInt(v) => v.into_iter().map(i64::from).collect(),
            Property::ListUInt(v) => v.into_iter().map(i64::from).collect(),
            _ => return PropertyAccessResult::UnsupportedType,
        };
        PropertyAccessResult::Set
    }
}

#[derive(Debug, Default, Clone)]
struct Ignore;

impl PropertyAccess for Ignore {
    fn new() -> Self {
        Ignore
    }
}

/// Reads a PLY file.
///
/// # Errors
/// [`IoError::Format`] for a missing or malformed header, a truncated payload, a missing
/// `vertex` element or `x y z`, non-finite coordinates, zero normals, polygons with fewer than
/// 3 corners or indices beyond the vertices; [`IoError::Io`] when it cannot be read.
pub fn read_ply(path: &Path) -> Result<PlyContent> {
    let bytes = read_bytes(path)?;
    if bytes.is_empty() {
        return Err(IoError::format(path, "empty file"));
    }
    if !bytes.starts_with(b"ply") {
        return Err(IoError::format(path, "not a PLY file (it must start with `ply`)"));
    }
    let perr = |e: ply_rs_bw::parser::ParseError| match e.line() {
        Some(line) => IoError::Parse { path: path.to_path_buf(), line, column: None, detail: e.to_string() },
        None => IoError::format(path, e.to_string()),
    };
    let mut reader = Reader::new(BufReader::new(Cursor::new(&bytes)));
    let header = Parser::<Ignore>::new().read_header(&mut reader).map_err(perr)?;
    let vdef = header.elements.get("vertex").ok_or_else(|| IoError::format(path, "no `vertex` element"))?;
    let has = |n: &str| vdef.properties.contains_key(n);
    if !(has("x") && has("y") && has("z")) {
        return Err(IoError::format(path, "the `vertex` element lacks `x`, `y` or `z`"));
    }
    let with_normals = has("nx") && has("ny") && has("nz");
    let mut vertices = Vec::new();
    let mut faces_in = Vec::new();
    for (name, def) in &header.elements {
        match name.as_str() {
            "vertex" => {
                vertices =
                    Parser::<VertexIn>::new().read_payload_for_element(&mut reader, def, &header).map_err(perr)?
            }
            "face" => {
                faces_in = Parser::<FaceIn>::new().read_payload_for_element(&mut reader, def, &header).map_err(perr)?
            }
            _ => {
                Parser::<Ignore>::new().read_payload_for_element(&mut reader, def, &header).map_err(perr)?;
            }
        }
    }
    let mut points = Vec::with_capacity(vertices.len());
    let mut normals = Vec::with_capacity(if with_normals { vertices.len() } else { 0 });
    for (i, v) in vertices.iter().enumerate() {
        if !v.v[..3].iter().all(|c| c.is_finite()) {
            return Err(IoError::format(path, format!("vertex {i} has a non-finite coordinate {:?}", &v.v[..3])));
        }
        points.push(Point3::new(v.v[0], v.v[1], v.v[2]));
        if with_normals {
            let n = Vector3::new(v.v[3], v.v[4], v.v[5]);
            let len = n.norm();
            if !(len.is_finite() && len > 1e-12) {
                return Err(IoError::format(path, format!("vertex {i} has an invalid normal {:?}", &v.v[3..])));
            }
            normals.push(n / len);
        }
    }
    let mut faces = Vec::with_capacity(faces_in.len());
    for (i, f) in faces_in.iter().enumerate() {
        if f.idx.len() < 3 {
            return Err(IoError::format(path, format!("face {i} has {} corners, needs at least 3", f.idx.len())));
        }
        if let Some(&bad) = f.idx.iter().find(|&&k| k < 0 || k as usize >= points.len()) {
            return Err(IoError::format(
                path,
                format!("face {i} refers to vertex {bad}, but there are {} vertices", points.len()),
            ));
        }
        for k in 1..f.idx.len() - 1 {
            faces.push([f.idx[0] as u32, f.idx[k] as u32, f.idx[k + 1] as u32]);
        }
    }
    let encoding = match header.encoding {
        Encoding::Ascii => "ascii",
        Encoding::BinaryLittleEndian => "binary_little_endian",
        Encoding::BinaryBigEndian => "binary_big_endian",
    };
    Ok(PlyContent { points, normals: with_normals.then_some(normals), faces, encoding })
}

/// Reads a PLY file's vertices as a point cloud (with normals when present).
///
/// # Errors
/// As [`read_ply`].
pub fn read_ply_cloud(path: &Path) -> Result<PointCloud> {
    let c = read_ply(path)?;
    let cloud = PointCloud::new(c.points);
    match c.normals {
        Some(n) => cloud.with_normals(n).map_err(|e| IoError::format(path, e.to_string())),
        None => Ok(cloud),
    }
}

/// Reads a PLY file as a triangle mesh.
///
/// # Errors
/// As [`read_ply`], and [`IoError::Format`] when the file has no faces.
pub fn read_ply_mesh(path: &Path) -> Result<Mesh> {
    let c = read_ply(path)?;
    if c.faces.is_empty() {
        return Err(IoError::format(path, "the PLY file has no faces: it is a point cloud, not a mesh"));
    }
    let mesh = Mesh::new(c.points, c.faces).map_err(|e| IoError::format(path, e.to_string()))?;
    match c.normals {
        Some(n) => mesh.with_vertex_normals(n).map_err(|e| IoError::format(path, e.to_string())),
        None => Ok(mesh),
    }
}

struct VertexOut {
    v: [f32; 6],
}

impl PropertyAccess for VertexOut {
    fn new() -> Self {
        Self { v: [0.0; 6] }
    }
    fn get_float(&self, name: &str) -> Option<f32> {
        vertex_slot(name).map(|k| self.v[k])
    }
}

struct FaceOut {
    idx: [i32; 3],
}

impl PropertyAccess for FaceOut {
    fn new() -> Self {
        Self { idx: [0; 3] }
    }
    fn get_list_int(&self, name: &str) -> Option<&[i32]> {
        (name == "vertex_indices").then_some(&self.idx[..])
    }
}

/// Writes points, optional normals and optional triangles as PLY.
///
/// # Errors
/// [`IoError::Format`] when normals and points differ in count or a face index is beyond
/// the points (nothing is written then); [`IoError::Io`] when the file cannot be written.
pub fn write_ply(
    path: &Path,
    points: &[Point3],
    normals: Option<&[Vector3]>,
    faces: &[[u32; 3]],
    encoding: PlyEncoding,
) -> Result<()> {
    if let Some(n) = normals {
        if n.len() != points.len() {
            return Err(IoError::format(path, format!("{} normals for {} points", n.len(), points.len())));
        }
    }
    if let Some(&bad) = faces.iter().flatten().find(|&&k| k as usize >= points.len() || k > i32::MAX as u32) {
        return Err(IoError::format(path, format!("face index {bad} beyond {} points", points.len())));
    }
    let mut header = Header::new();
    header.encoding = match encoding {
        PlyEncoding::Ascii => Encoding::Ascii,
        PlyEncoding::BinaryLittleEndian => Encoding::BinaryLittleEndian,
    };
    header.comments.push("written by binpick".into());
    let mut vdef = ElementDef::new("vertex".into());
    vdef.count = points.len();
    let names: &[&str] = if normals.is_some() { &["x", "y", "z", "nx", "ny", "nz"] } else { &["x", "y", "z"] };
    for n in names {
        vdef.properties.add(PropertyDef::new((*n).into(), PropertyType::Scalar(ScalarType::Float)));
    }
    header.elements.add(vdef);
    if !faces.is_empty() {
        let mut fdef = ElementDef::new("face".into());
        fdef.count = faces.len();
        fdef.properties
            .add(PropertyDef::new("vertex_indices".into(), PropertyType::List(ScalarType::UChar, ScalarType::Int)));
        header.elements.add(fdef);
    }
    let verts: Vec<VertexOut> = points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let n = normals.map_or(Vector3::zeros(), |n| n[i]);
            VertexOut { v: [p.x as f32, p.y as f32, p.z as f32, n.x as f32, n.y as f32, n.z as f32] }
        })
        .collect();
    let faces_out: Vec<FaceOut> = faces.iter().map(|f| FaceOut { idx: f.map(|k| k as i32) }).collect();
    let fmt = |e: std::io::Error| IoError::io(path, e);
    atomic_write(path, |w| {
        let vw = Writer::<VertexOut>::new();
        vw.write_header(w, &header).map_err(fmt)?;
        vw.write_payload_of_element(w, &verts, &header.elements["vertex"], &header).map_err(fmt)?;
        if let Some(fdef) = header.elements.get("face") {
            Writer::<FaceOut>::new().write_payload_of_element(w, &faces_out, fdef, &header).map_err(fmt)?;
        }
        w.flush().map_err(werr(path))
    })
}

/// Writes a point cloud (with its normals, if any) as PLY.
///
/// # Errors
/// As [`write_ply`].
pub fn write_ply_cloud(path: &Path, cloud: &PointCloud, encoding: PlyEncoding) -> Result<()> {
    write_ply(path, cloud.points(), cloud.normals(), &[], encoding)
}

/// Writes an oriented cloud as PLY.
///
/// # Errors
/// As [`write_ply`].
pub fn write_ply_oriented(path: &Path, cloud: &OrientedCloud, encoding: PlyEncoding) -> Result<()> {
    write_ply(path, cloud.points(), Some(cloud.normals()), &[], encoding)
}

/// Writes a mesh (with its vertex normals, if any) as PLY.
///
/// # Errors
/// As [`write_ply`].
pub fn write_ply_mesh(path: &Path, mesh: &Mesh, encoding: PlyEncoding) -> Result<()> {
    write_ply(path, mesh.vertices(), mesh.vertex_normals(), mesh.faces(), encoding)
}
