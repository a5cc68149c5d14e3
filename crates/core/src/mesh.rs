//! Triangle meshes: CAD parts, grippers, bins.
//!
//! Faces are counter-clockwise seen from outside, so the face normal `(b − a) × (c − a)`
//! points out of the part. Surface sampling draws faces with probability proportional to
//! their area and a uniform point in each (the square-root-free reflection trick), with a
//! seeded ChaCha8 generator: the same seed gives the same samples on every platform.
//!
//! [`Mesh::diameter`] is exact (the largest distance between two vertices) without the
//! O(n²) scan: a kd-tree over the vertices and a branch-and-bound search over pairs of boxes,
//! seeded with the double-sweep lower bound, so that only box pairs that could beat the best
//! pair so far are opened. On CAD parts it visits a few thousand leaf pairs.

use rand::{RngExt, SeedableRng};

use crate::cloud::{Aabb, OrientedCloud};
use crate::error::{CoreError, Result};
use crate::math::{Point3, Pose, Real, Vector3};

/// A triangle mesh, metres.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mesh {
    vertices: Vec<Point3>,
    faces: Vec<[u32; 3]>,
    normals: Option<Vec<Vector3>>,
}

impl Mesh {
    /// A mesh from vertices and counter-clockwise triangles.
    ///
    /// # Errors
    /// [`CoreError::NonFinite`] for a NaN or infinite vertex, [`CoreError::InvalidParameter`]
    /// for a face index beyond the vertices.
    pub fn new(vertices: Vec<Point3>, faces: Vec<[u32; 3]>) -> Result<Self> {
        if vertices.iter().any(|p| !p.coords.iter().all(|v| v.is_finite())) {
            return Err(CoreError::NonFinite { what: "mesh vertex" });
        }
        if let Some(&bad) = faces.iter().flatten().find(|&&i| i as usize >= vertices.len()) {
            return Err(CoreError::InvalidParameter {
                name: "face index",
                value: bad as f64,
                reason: "beyond the vertex count",
            });
        }
        Ok(Self { vertices, faces, normals: None })
    }

    /// An axis-aligned box centred at the origin with half extents `h` (8 vertices, 12
    /// outward triangles).
    pub fn cuboid(h: Vector3) -> Mesh {
        let vertices = (0..8)
            .map(|i| {
                Point3::new(
                    if i & 1 == 0 { -h.x } else { h.x },
                    if i & 2 == 0 { -h.y } else { h.y },
                    if i & 4 == 0 { -h.z } else { h.z },
                )
            })
            .collect();
        // Pairs of triangles per face: z = −h, z = +h, y = −h, y = +h, x = −h, x = +h.
        let faces = vec![
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],
        ];
        Mesh { vertices, faces, normals: None }
    }

    /// A ring (a washer, a flange's plate, a tube) about the z axis: outer radius `outer`, a
    /// bore of radius `inner`, from z = −`half_height` to +`half_height`, as a prism of `sides`
    /// sides (at least 3) with outward triangles: 4 vertices and 8 triangles per side, side k's
    /// (its outer wall, bore, top and bottom, two each) at faces 8k to 8k + 7.
    pub fn ring(outer: Real, inner: Real, half_height: Real, sides: usize) -> Mesh {
        let n = sides.max(3);
        let mut vertices = Vec::with_capacity(4 * n);
        for k in 0..n {
            let a = std::f64::consts::TAU * k as Real / n as Real;
            let (c, s) = (a.cos(), a.sin());
            for (r, z) in [(outer, half_height), (outer, -half_height), (inner, half_height), (inner, -half_height)] {
                vertices.push(Point3::new(r * c, r * s, z));
            }
        }
        let mut faces = Vec::with_capacity(8 * n);
        for k in 0..n {
            let (a, b) = (4 * k as u32, 4 * ((k + 1) % n) as u32);
            faces.extend([[a, a + 1, b + 1], [a, b + 1, b], [a + 2, b + 3, a + 3], [a + 2, b + 2, b + 3]]);
            faces.extend([[a, b, b + 2], [a, b + 2, a + 2], [a + 1, a + 3, b + 3], [a + 1, b + 3, b + 1]]);
        }
        Mesh { vertices, faces, normals: None }
    }

    /// A 64-bit FNV-1a fingerprint of the vertices (their bits) and faces: a cache built from
    /// another mesh is told apart from one built from this mesh (the `.bpm` model files and
    /// the simulator's convex pieces keep it).
    pub fn fingerprint(&self) -> u64 {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut eat = |bytes: &[u8]| {
            for &b in bytes {
                h = (h ^ b as u64).wrapping_mul(0x100_0000_01b3);
            }
        };
        for p in &self.vertices {
            for v in p.coords.iter() {
                eat(&v.to_bits().to_le_bytes());
            }
        }
        for f in &self.faces {
            for k in f {
                eat(&k.to_le_bytes());
            }
        }
        h
    }

    /// Attaches per-vertex normals (normalised here).
    ///
    /// # Errors
    /// [`CoreError::LengthMismatch`] when the count differs from the vertex count,
    /// [`CoreError::NonFinite`] for a NaN normal.
    pub fn with_vertex_normals(mut self, mut normals: Vec<Vector3>) -> Result<Self> {
        if normals.len() != self.vertices.len() {
            return Err(CoreError::LengthMismatch {
                what: "mesh normals",
                left: self.vertices.len(),
                right: normals.len(),
            });
        }
        for n in &mut normals {
            if !n.iter().all(|v| v.is_finite()) {
                return Err(CoreError::NonFinite { what: "mesh normal" });
            }
            if let Some(u) = n.try_normalize(1e-300) {
                *n = u;
            }
        }
        self.normals = Some(normals);
        Ok(self)
    }

    /// The vertices.
    pub fn vertices(&self) -> &[Point3] {
        &self.vertices
    }

    /// The triangles, as vertex indices.
    pub fn faces(&self) -> &[[u32; 3]] {
        &self.faces
    }

    /// Per-vertex normals, if the mesh has them.
    pub fn vertex_normals(&self) -> Option<&[Vector3]> {
        self.normals.as_deref()
    }

    /// Whether the mesh has no triangle.
    pub fn is_empty(&self) -> bool {
        self.faces.is_empty()
    }

    /// The corners of face `i`.
    pub fn triangle(&self, i: usize) -> [Point3; 3] {
        self.faces[i].map(|k| self.vertices[k as usize])
    }

    /// The unit normal of face `i`; `None` for a degenerate (zero-area) face.
    pub fn face_normal(&self, i: usize) -> Option<Vector3> {
        let [a, b, c] = self.triangle(i);
        (b - a).cross(&(c - a)).try_normalize(1e-300)
    }

    /// The area of face `i`.
    pub fn face_area(&self, i: usize) -> Real {
        let [a, b, c] = self.triangle(i);
        0.5 * (b - a).cross(&(c - a)).norm()
    }

    /// Total surface area.
    pub fn area(&self) -> Real {
        (0..self.faces.len()).map(|i| self.face_area(i)).sum()
    }

    /// The volume the surface encloses and its centroid (the centre of mass at uniform
    /// density), from the signed tetrahedra of the faces with the origin; `None` when it
    /// encloses none (an open or inside-out surface gives a wrong or no answer: the volume's
    /// sign follows the winding, and its size is taken).
    pub fn volume_and_centroid(&self) -> Option<(Real, Point3)> {
        let (mut vol, mut first) = (0.0, Vector3::zeros());
        for i in 0..self.faces.len() {
            let [a, b, c] = self.triangle(i);
            let d = a.coords.dot(&b.coords.cross(&c.coords)) / 6.0;
            vol += d;
            first += (a.coords + b.coords + c.coords) * (d / 4.0);
        }
        let scale = self.bounds().map_or(0.0, |b| b.extent().max());
        (vol.is_finite() && vol.abs() > 1e-9 * scale.powi(3)).then(|| (vol.abs(), Point3::from(first / vol)))
    }

    /// Area-weighted vertex normals computed from the faces (zero-area faces ignored).
    pub fn computed_vertex_normals(&self) -> Vec<Vector3> {
        let mut acc = vec![Vector3::zeros(); self.vertices.len()];
        for (i, f) in self.faces.iter().enumerate() {
            let [a, b, c] = self.triangle(i);
            let n = (b - a).cross(&(c - a));
            for &k in f {
                acc[k as usize] += n;
            }
        }
        acc.into_iter().map(|n| n.try_normalize(1e-300).unwrap_or_else(Vector3::z)).collect()
    }

    /// The bounding box of the vertices; `None` without vertices.
    pub fn bounds(&self) -> Option<Aabb> {
        Aabb::from_points(&self.vertices)
    }

    /// The mesh with every vertex (and normal) moved by `pose`.
    pub fn transformed(&self, pose: &Pose) -> Mesh {
        Mesh {
            vertices: self.vertices.iter().map(|p| pose * p).collect(),
            faces: self.faces.clone(),
            normals: self.normals.as_ref().map(|ns| ns.iter().map(|n| pose.rotation * n).collect()),
        }
    }

    /// The mesh with coincident vertices merged: vertices closer than `tol` metres share one
    /// index (the first of them, in file order), and triangles that collapse (two corners
    /// merged) are dropped. Many exporters write each face with its own three vertices (STL
    /// by construction, PLY and OBJ often); the shared edges, and so the creases between
    /// faces, exist only after welding. Vertex normals are dropped (a flat-shaded file's
    /// copies of one vertex carry different normals).
    ///
    /// A hash grid of cell `tol` is searched over the 27 cells around each vertex, so two
    /// vertices within `tol` are always merged; chains of vertices each within `tol` of the
    /// next can merge over more than `tol`, as with every tolerance weld. `tol` ≤ 0 or NaN
    /// merges exact duplicates only.
    pub fn welded(&self, tol: Real) -> Mesh {
        let remap = weld_map(&self.vertices, tol);
        let mut index = vec![u32::MAX; self.vertices.len()];
        let mut vertices = Vec::new();
        for (i, &r) in remap.iter().enumerate() {
            if r as usize == i {
                index[i] = vertices.len() as u32;
                vertices.push(self.vertices[i]);
            }
        }
        let faces = self
            .faces
            .iter()
            .map(|f| f.map(|k| index[remap[k as usize] as usize]))
            .filter(|f| f[0] != f[1] && f[1] != f[2] && f[0] != f[2])
            .collect();
        Mesh { vertices, faces, normals: None }
    }

    /// The largest distance between two vertices (exact; see the module docs). 0 for fewer
    /// than two vertices.
    pub fn diameter(&self) -> Real {
        farthest_pair(&self.vertices).map_or(0.0, |(_, _, d)| d)
    }

    /// `n` points drawn uniformly on the surface, with their faces' normals.
    ///
    /// # Errors
    /// [`CoreError::Degenerate`] when the mesh has no area to sample.
    pub fn sample_surface(&self, n: usize, seed: u64) -> Result<OrientedCloud> {
        let mut cumulative = Vec::with_capacity(self.faces.len());
        let mut total = 0.0;
        for i in 0..self.faces.len() {
            total += self.face_area(i);
            cumulative.push(total);
        }
        if !(total > 0.0) {
            return Err(CoreError::Degenerate { what: "surface sampling", why: "the mesh has zero area".into() });
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut points = Vec::with_capacity(n);
        let mut normals = Vec::with_capacity(n);
        for _ in 0..n {
            let r = rng.random::<Real>() * total;
            let f = cumulative.partition_point(|&c| c <= r).min(self.faces.len() - 1);
            let (mut u, mut v) = (rng.random::<Real>(), rng.random::<Real>());
            if u + v > 1.0 {
                u = 1.0 - u;
                v = 1.0 - v;
            }
            let [a, b, c] = self.triangle(f);
            points.push(a + (b - a) * u + (c - a) * v);
            // A face drawn with probability > 0 has positive area, hence a normal.
            normals.push(self.face_normal(f).unwrap_or_else(Vector3::z));
        }
        Ok(OrientedCloud::from_parts_unchecked(points, normals, None))
    }
}

/// For each vertex, the index of the first vertex within `tol` of it (itself when none
/// comes before): see [`Mesh::welded`].
fn weld_map(vertices: &[Point3], tol: Real) -> Vec<u32> {
    use std::collections::HashMap;
    let mut remap: Vec<u32> = (0..vertices.len() as u32).collect();
    if !(tol > 0.0 && tol.is_finite()) {
        let mut seen: HashMap<[u64; 3], u32> = HashMap::with_capacity(vertices.len());
        for (i, p) in vertices.iter().enumerate() {
            let key = [p.x, p.y, p.z].map(|v| (v + 0.0).to_bits());
            remap[i] = *seen.entry(key).or_insert(i as u32);
        }
        return remap;
    }
    let inv = 1.0 / tol;
    let key = |p: &Point3| [p.x, p.y, p.z].map(|v| (v * inv).floor() as i64);
    let mut grid: HashMap<[i64; 3], Vec<u32>> = HashMap::with_capacity(vertices.len());
    let tol2 = tol * tol;
    for (i, p) in vertices.iter().enumerate() {
        let c = key(p);
        let mut found = None;
        'search: for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    if let Some(list) = grid.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) {
                        if let Some(&j) = list.iter().find(|&&j| (vertices[j as usize] - p).norm_squared() <= tol2) {
                            found = Some(j);
                            break 'search;
                        }
                    }
                }
            }
        }
        match found {
            Some(j) => remap[i] = j,
            None => grid.entry(c).or_default().push(i as u32),
        }
    }
    remap
}

/// A node of the kd-tree used by [`farthest_pair`].
struct Node {
    bounds: Aabb,
    start: usize,
    end: usize,
    children: Option<(usize, usize)>,
}

const LEAF: usize = 16;

fn build(points: &mut [Point3], offset: usize, nodes: &mut Vec<Node>) -> usize {
    let bounds = Aabb::from_points(points.iter()).unwrap_or(Aabb { min: Point3::origin(), max: Point3::origin() });
    let id = nodes.len();
    nodes.push(Node { bounds, start: offset, end: offset + points.len(), children: None });
    if points.len() > LEAF {
        let e = bounds.extent();
        let axis = if e.x >= e.y && e.x >= e.z {
            0
        } else if e.y >= e.z {
            1
        } else {
            2
        };
        let mid = points.len() / 2;
        points.select_nth_unstable_by(mid, |a, b| a[axis].total_cmp(&b[axis]));
        let (lo, hi) = points.split_at_mut(mid);
        let l = build(lo, offset, nodes);
        let r = build(hi, offset + mid, nodes);
        nodes[id].children = Some((l, r));
    }
    id
}

/// The two points farthest apart and their distance; `None` for fewer than two points.
pub fn farthest_pair(points: &[Point3]) -> Option<(Point3, Point3, Real)> {
    if points.len() < 2 {
        return None;
    }
    // Double sweep: a good lower bound to prune with.
    let far = |from: &Point3| {
        *points.iter().max_by(|a, b| (*a - from).norm_squared().total_cmp(&(*b - from).norm_squared())).unwrap_or(from)
    };
    let p = far(&points[0]);
    let q = far(&p);
    let mut best = ((q - p).norm_squared(), p, q);
    let mut pts = points.to_vec();
    let mut nodes = Vec::new();
    let root = build(&mut pts, 0, &mut nodes);
    let mut stack = vec![(root, root)];
    while let Some((i, j)) = stack.pop() {
        let (a, b) = (&nodes[i], &nodes[j]);
        if a.bounds.max_distance_squared(&b.bounds) <= best.0 {
            continue;
        }
        match (a.children, b.children) {
            (None, None) => {
                for s in a.start..a.end {
                    let t0 = if i == j { s + 1 } else { b.start };
                    for t in t0..b.end {
                        let d = (pts[s] - pts[t]).norm_squared();
                        if d > best.0 {
                            best = (d, pts[s], pts[t]);
                        }
                    }
                }
            }
            _ if i == j => {
                let (l, r) = a.children.unwrap_or((i, i));
                stack.extend([(l, l), (l, r), (r, r)]);
            }
            (Some((l, r)), _) if b.children.is_none() || a.end - a.start >= b.end - b.start => {
                stack.extend([(l, j), (r, j)]);
            }
            (_, Some((l, r))) => stack.extend([(i, l), (i, r)]),
            (Some((l, r)), None) => stack.extend([(l, j), (r, j)]),
        }
    }
    Some((best.1, best.2, best.0.sqrt()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn cube(side: Real) -> Mesh {
        Mesh::cuboid(Vector3::repeat(side / 2.0))
    }

    #[test]
    fn a_boxs_volume_and_centroid() {
        let m = Mesh::cuboid(Vector3::new(0.01, 0.02, 0.03));
        let shift = Vector3::new(1.0, -2.0, 0.5);
        let moved = Mesh::new(m.vertices().iter().map(|p| p + shift).collect(), m.faces().to_vec()).unwrap();
        let (v, c) = moved.volume_and_centroid().unwrap();
        assert!((v - 4.8e-5).abs() < 1e-12 && (c - Point3::from(shift)).norm() < 1e-9, "{v} {c:?}");
        // A single triangle encloses nothing.
        let tri = vec![Point3::origin(), Point3::new(1.0, 0.0, 0.0), Point3::new(0.0, 1.0, 0.0)];
        assert!(Mesh::new(tri, vec![[0, 1, 2]]).unwrap().volume_and_centroid().is_none());
    }

    #[test]
    fn a_rings_volume_is_its_prisms() {
        // 64 sides: the polygons' areas, n/2 sin(2π/n) r², over 10 mm.
        let m = Mesh::ring(0.025, 0.015, 0.005, 64);
        let k = 32.0 * (std::f64::consts::TAU / 64.0).sin();
        let (v, c) = m.volume_and_centroid().unwrap();
        assert!((v - k * (0.025f64.powi(2) - 0.015f64.powi(2)) * 0.01).abs() < 1e-12, "{v}");
        assert!(c.coords.norm() < 1e-12, "{c:?}");
        assert_eq!((m.vertices().len(), m.faces().len()), (256, 512));
    }

    #[test]
    fn cube_geometry() {
        let m = cube(2.0);
        assert!((m.area() - 24.0).abs() < 1e-12);
        assert!((m.diameter() - 12f64.sqrt()).abs() < 1e-12);
        let b = m.bounds().unwrap();
        assert_eq!(b.min, Point3::new(-1.0, -1.0, -1.0));
        for i in 0..12 {
            let n = m.face_normal(i).unwrap();
            let [a, _, _] = m.triangle(i);
            // Outward: the normal points away from the centre.
            assert!(n.dot(&a.coords) > 0.0, "face {i}");
        }
    }

    #[test]
    fn sampling_is_uniform_seeded_and_on_surface() {
        let m = cube(1.0);
        let s = m.sample_surface(6000, 7).unwrap();
        assert_eq!(s, m.sample_surface(6000, 7).unwrap());
        assert_ne!(s, m.sample_surface(6000, 8).unwrap());
        let mut per_face = [0usize; 6];
        for (p, n) in s.points().iter().zip(s.normals()) {
            // On the face the normal names.
            let axis = (0..3).find(|&k| n[k].abs() > 0.5).unwrap();
            assert!((p[axis] - 0.5 * n[axis].signum()).abs() < 1e-12);
            assert!(p.coords.amax() <= 0.5 + 1e-12);
            per_face[axis * 2 + (n[axis] > 0.0) as usize] += 1;
        }
        // 1000 expected per face; 4 sigma ≈ 130.
        for c in per_face {
            assert!((c as i64 - 1000).abs() < 130, "{per_face:?}");
        }
        assert!(Mesh::new(vec![Point3::origin(); 3], vec![[0, 1, 2]]).unwrap().sample_surface(3, 0).is_err());
    }

    #[test]
    fn bad_meshes() {
        assert!(Mesh::new(vec![Point3::origin()], vec![[0, 0, 1]]).is_err());
        assert!(Mesh::new(vec![Point3::new(f64::NAN, 0.0, 0.0)], vec![]).is_err());
        assert_eq!(Mesh::default().diameter(), 0.0);
    }

    /// A mesh with three vertices per face, as many exporters write it.
    fn unshared(m: &Mesh) -> Mesh {
        let vertices = (0..m.faces().len()).flat_map(|f| m.triangle(f)).collect();
        let faces = (0..m.faces().len() as u32).map(|f| [3 * f, 3 * f + 1, 3 * f + 2]).collect();
        Mesh::new(vertices, faces).unwrap()
    }

    #[test]
    fn welding_restores_shared_vertices() {
        let m = cube(0.02);
        let loose = unshared(&m);
        assert_eq!(loose.vertices().len(), 36);
        for tol in [0.0, 1e-9, 1e-6] {
            let w = loose.welded(tol);
            assert_eq!(w.vertices().len(), 8, "tol {tol}");
            assert_eq!(w.faces().len(), 12);
            assert!((w.area() - m.area()).abs() < 1e-15);
            // Same triangles, same orientation.
            for f in 0..12 {
                assert_eq!(w.triangle(f), m.triangle(f));
            }
        }
        // Rounding noise below the tolerance is welded; -0.0 and 0.0 are one coordinate.
        let mut v = loose.vertices().to_vec();
        v[0].x += 1e-10;
        let noisy = Mesh::new(v, loose.faces().to_vec()).unwrap();
        assert_eq!(noisy.welded(1e-8).vertices().len(), 8);
        assert_eq!(noisy.welded(0.0).vertices().len(), 9);
        let signed = Mesh::new(vec![Point3::new(0.0, 0.0, 0.0), Point3::new(-0.0, 0.0, 0.0)], vec![]).unwrap();
        assert_eq!(signed.welded(0.0).vertices().len(), 1);
        // A face that collapses is dropped.
        let sliver = Mesh::new(
            vec![Point3::origin(), Point3::new(1e-12, 0.0, 0.0), Point3::new(0.0, 1.0, 0.0)],
            vec![[0, 1, 2]],
        )
        .unwrap();
        assert!(sliver.welded(1e-9).is_empty());
    }

    proptest! {
        #[test]
        fn diameter_matches_brute_force(pts in proptest::collection::vec(proptest::array::uniform3(-1.0f64..1.0), 2..300)) {
            let pts: Vec<Point3> = pts.into_iter().map(Point3::from).collect();
            let mut brute: Real = 0.0;
            for i in 0..pts.len() {
                for j in i + 1..pts.len() {
                    brute = brute.max((pts[i] - pts[j]).norm());
                }
            }
            let (_, _, d) = farthest_pair(&pts).unwrap();
            prop_assert!((d - brute).abs() < 1e-12, "{} vs {}", d, brute);
        }
    }
}
