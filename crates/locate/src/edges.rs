//! Edges: the model's crease edges and the scan's depth edges (section III.B–D of the
//! bin-picking paper).
//!
//! A single-view scan of a part made of faces shows its outline and creases as depth
//! discontinuities: the faces that meet at a crease are either seen at very different
//! angles (one too steep to return) or one hides the other. The model side is its edges —
//! mesh edges between faces at more than [`CONTOUR_COS`] apart (so that the contour of a
//! fillet or a curved surface is among them), and open boundaries — sampled densely; the scan side is the map of pixels on the near side of a depth jump,
//! and its distance transform. The mean distance from a pose's visible crease samples,
//! projected, to the nearest scan edge (the chamfer distance) is smooth around the true pose
//! where depth agreement is not (a tooth either hits its pixel or the floor), so it serves
//! both to align a part along the image plane and, as the paper proposes, to reject poses
//! whose visible edges find no scan edges.

use std::collections::HashMap;

use binpick_core::{CameraIntrinsics, DepthImage, Mesh, Point3, Pose, Real, Vector3};

use crate::search::faces;

/// Two faces meeting at less than this cosine of their normals make a sharp crease (~50°):
/// the tripole search's edge points.
pub const CREASE_COS: Real = 0.65;

/// Two faces meeting at less than this cosine (~4°) may carry the occluding contour. A
/// filleted or curved surface turns through many small steps, none of them a sharp crease;
/// its contour in a view is the mesh edge whose one face turns towards the sensor and the
/// other away ([`visible_creases`]), so the edge check and alignment sample every edge but
/// those within a flat face (a triangulation's diagonals).
pub const CONTOUR_COS: Real = 0.9976;

/// A crease sample: the normals of the faces on either side (the same twice on an open
/// boundary) and, in each face's plane, the unit direction across the edge into that face.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CreaseSide {
    /// Outward normals of the two faces.
    pub normals: [Vector3; 2],
    /// Directions from the edge into each face.
    pub inward: [Vector3; 2],
}

impl CreaseSide {
    /// A sharp crease ([`CREASE_COS`]) or an open boundary.
    pub fn is_sharp(&self) -> bool {
        self.normals[0].dot(&self.normals[1]) < CREASE_COS || self.inward[0] == self.inward[1]
    }
}

/// Most crease samples of a model: a mesh with more crease length than `budget × step` is
/// sampled at a wider step instead (a tessellated CAD part's creases are fine detail; the
/// edge alignment's cost grows with their number).
pub const CREASE_BUDGET: usize = 40_000;

/// Samples along the edges of a mesh whose faces meet at less than `min_cos` (and its open
/// boundaries) every `step` (wider where more than `budget` samples would be needed: see
/// [`CREASE_BUDGET`]), with their [`CreaseSide`]s. The mesh should be welded
/// ([`Mesh::welded`]): an edge counts as shared only between faces that index the same two
/// vertices.
pub fn crease_samples(mesh: &Mesh, step: Real, budget: usize, min_cos: Real) -> (Vec<Point3>, Vec<CreaseSide>) {
    let mut edges: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
    for (f, face) in mesh.faces().iter().enumerate() {
        for (a, b) in [(face[0], face[1]), (face[1], face[2]), (face[2], face[0])] {
            edges.entry((a.min(b), a.max(b))).or_default().push(f);
        }
    }
    let mut keys: Vec<(u32, u32)> = edges.keys().copied().collect();
    keys.sort_unstable();
    let v = mesh.vertices();
    let mut creases: Vec<(Point3, Vector3, CreaseSide)> = Vec::new();
    for k in keys {
        let (a, b) = (v[k.0 as usize], v[k.1 as usize]);
        let e = b - a;
        // Into the face: perpendicular to the edge in the face's plane, towards its third vertex.
        let side = |f: usize| -> Option<(Vector3, Vector3)> {
            let n = mesh.face_normal(f)?;
            let third = mesh.faces()[f].iter().map(|&i| v[i as usize]).find(|p| *p != a && *p != b)?;
            let m = n.cross(&e).try_normalize(1e-12)?;
            Some((n, if m.dot(&(third - a)) >= 0.0 { m } else { -m }))
        };
        let fs = &edges[&k];
        let s: Vec<(Vector3, Vector3)> = fs.iter().filter_map(|&f| side(f)).collect();
        let crease = match s.as_slice() {
            [x] => CreaseSide { normals: [x.0, x.0], inward: [x.1, x.1] },
            [x, y] if x.0.dot(&y.0) < min_cos => CreaseSide { normals: [x.0, y.0], inward: [x.1, y.1] },
            _ => continue,
        };
        creases.push((a, e, crease));
    }
    let per_edge = |len: Real| (len / step).ceil().max(1.0) as usize;
    let wanted: usize = creases.iter().map(|(_, e, _)| per_edge(e.norm())).sum();
    let (mut pts, mut sides) = (Vec::new(), Vec::new());
    if wanted <= budget {
        // Every edge evenly, at least one sample each.
        for (a, e, crease) in &creases {
            let n = per_edge(e.norm());
            for i in 0..n {
                pts.push(a + e * ((i as Real + 0.5) / n as Real));
                sides.push(*crease);
            }
        }
    } else {
        // Evenly along the creases laid end to end: edges shorter than the step may get none.
        let total: Real = creases.iter().map(|(_, e, _)| e.norm()).sum();
        let wide = total / budget.max(1) as Real;
        let mut next = 0.5 * wide;
        let mut at = 0.0;
        for (a, e, crease) in &creases {
            let len = e.norm();
            while next < at + len && pts.len() < budget {
                pts.push(a + e * ((next - at) / len));
                sides.push(*crease);
                next += wide;
            }
            at += len;
        }
    }
    (pts, sides)
}

/// The distance (pixels) from each pixel to the nearest depth-edge pixel, capped.
#[derive(Debug, Clone)]
pub struct EdgeDistance {
    width: u32,
    height: u32,
    dist: Vec<f32>,
}

/// The cap of the distance transform, pixels.
pub const EDGE_CAP: f32 = 12.0;

/// Rows of a depth image between those that [`DepthNoise::of`] reads (a 1032x772 image still
/// gives it some 100,000 differences).
const NOISE_ROWS: usize = 8;

/// The noise of a depth image: the sensor's σ and the depth file's step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthNoise {
    /// σ, metres: from the second differences along every eighth row,
    /// `z(u−1) − 2 z(u) + z(u+1)`, which vanish on any plane and carry √6 σ of noise —
    /// 1.4826 × their median absolute value over √6, so that edges and curvature (a minority
    /// of the pixels) do not count.
    pub sigma: Real,
    /// The depth quantum, metres: the 5th percentile of the nonzero steps between
    /// neighbours (a 16-bit file's 0.1 mm unit, or the terraces of a sensor that measures
    /// disparity, whose steps grow with depth and whose σ by the median can be 0).
    pub quantum: Real,
}

impl DepthNoise {
    /// Measures `depth`; zeros for an image with too few valid pixels.
    pub fn of(depth: &DepthImage) -> DepthNoise {
        let (w, h) = (depth.width() as usize, depth.height() as usize);
        let d = depth.data();
        let (mut second, mut first): (Vec<f32>, Vec<f32>) = (Vec::new(), Vec::new());
        for v in (0..h).step_by(NOISE_ROWS) {
            let row = &d[v * w..(v + 1) * w];
            for t in row.windows(3) {
                if t.iter().all(|&z| z > 0.0) {
                    second.push((t[0] - 2.0 * t[1] + t[2]).abs());
                    let step = (t[1] - t[0]).abs();
                    if step > 0.0 {
                        first.push(step);
                    }
                }
            }
        }
        let quantile = |v: &mut Vec<f32>, q: f64| -> Real {
            if v.len() < 100 {
                return 0.0;
            }
            let k = ((v.len() - 1) as f64 * q) as usize;
            *v.select_nth_unstable_by(k, |a, b| a.total_cmp(b)).1 as Real
        };
        DepthNoise { sigma: 1.4826 * quantile(&mut second, 0.5) / 6f64.sqrt(), quantum: quantile(&mut first, 0.05) }
    }
}

/// The depth step that makes an edge for a part of sample `spacing` and wall thickness
/// `wall` in a scan of `noise` ([`DepthNoise`]): half the wall (a plate lying on another
/// steps down by its thickness), at most 1.5 spacings, but at least 7 σ (5 σ of the
/// difference of two pixels: one false edge in millions on a flat face) and 2.5 depth
/// quanta (a terrace's step of one or two quanta is no edge).
pub fn edge_jump(noise: &DepthNoise, spacing: Real, wall: Real) -> Real {
    (0.5 * wall).min(1.5 * spacing).max(7.0 * noise.sigma).max(2.5 * noise.quantum)
}

impl EdgeDistance {
    /// Edge pixels: valid pixels with a 4-neighbour that has no return, or that lies more
    /// than `jump` metres farther both than the pixel and than the pixel's surface continued
    /// (the near side of a discontinuity); then a two-pass 3-4 chamfer distance transform.
    ///
    /// The continuation is the depth step from the pixel's other neighbour, where that one
    /// recedes too: a face seen at a steep angle steps in depth from pixel to pixel (2.8 mm at
    /// 75° and 0.8 mm pixels), and with a jump below a thin part's wall such a face would be
    /// all edge. A step onto a surface behind is the same size whatever the slope before it.
    pub fn new(depth: &DepthImage, jump: Real) -> EdgeDistance {
        let (w, h) = (depth.width() as usize, depth.height() as usize);
        let d = depth.data();
        let jump = jump as f32;
        let mut dist = vec![EDGE_CAP; w * h];
        if w < 3 || h < 3 {
            return EdgeDistance { width: w as u32, height: h as u32, dist };
        }
        // The neighbour at `zn` lies beyond a discontinuity from `z`, whose other neighbour
        // (on the opposite side) is `zb` (0 outside the image or without a return).
        let far = |z: f32, zn: f32, zb: f32| {
            let slope = if zb > 0.0 { (z - zb).max(0.0) } else { 0.0 };
            zn <= 0.0 || (zn > z + jump && zn > z + slope + jump)
        };
        let at = |u: usize, v: usize| d[v * w + u];
        for v in 0..h {
            for u in 0..w {
                let z = at(u, v);
                if z <= 0.0 {
                    continue;
                }
                let left = if u > 0 { at(u - 1, v) } else { z };
                let right = if u + 1 < w { at(u + 1, v) } else { z };
                let up = if v > 0 { at(u, v - 1) } else { z };
                let down = if v + 1 < h { at(u, v + 1) } else { z };
                // Most pixels have no neighbour missing or a step beyond: done.
                let (lo, hi) = (left.min(right).min(up).min(down), left.max(right).max(up).max(down));
                if lo > 0.0 && hi <= z + jump {
                    continue;
                }
                // Outside the image counts as neither a step nor a slope.
                let side = |inside: bool, zn: f32| if inside { zn } else { 0.0 };
                let (l, r) = (side(u > 0, left), side(u + 1 < w, right));
                let (t, b) = (side(v > 0, up), side(v + 1 < h, down));
                let edge = (u > 0 && far(z, l, r))
                    || (u + 1 < w && far(z, r, l))
                    || (v > 0 && far(z, t, b))
                    || (v + 1 < h && far(z, b, t));
                if edge {
                    dist[v * w + u] = 0.0;
                }
            }
        }
        // Chamfer distances 1 (axial) and 4/3 (diagonal), forward then backward. The first
        // and last columns see a border of "far" values, so the inner loops need no tests.
        let (a, b) = (1.0f32, 4.0f32 / 3.0);
        for v in 0..h {
            let (before, rest) = dist.split_at_mut(v * w);
            let row = &mut rest[..w];
            if v > 0 {
                let up = &before[(v - 1) * w..];
                row[0] = row[0].min(up[0] + a).min(up[1] + b);
                for u in 1..w - 1 {
                    row[u] = row[u].min(up[u] + a).min(up[u - 1] + b).min(up[u + 1] + b);
                }
                row[w - 1] = row[w - 1].min(up[w - 1] + a).min(up[w - 2] + b);
            }
            for u in 1..w {
                row[u] = row[u].min(row[u - 1] + a);
            }
        }
        for v in (0..h).rev() {
            let (head, below) = dist.split_at_mut((v + 1) * w);
            let row = &mut head[v * w..];
            if v + 1 < h {
                let dn = &below[..w];
                row[0] = row[0].min(dn[0] + a).min(dn[1] + b);
                for u in 1..w - 1 {
                    row[u] = row[u].min(dn[u] + a).min(dn[u - 1] + b).min(dn[u + 1] + b);
                }
                row[w - 1] = row[w - 1].min(dn[w - 1] + a).min(dn[w - 2] + b);
            }
            for u in (0..w - 1).rev() {
                row[u] = row[u].min(row[u + 1] + a);
            }
        }
        EdgeDistance { width: w as u32, height: h as u32, dist }
    }

    /// The distance at a pixel; the cap outside the image.
    #[inline]
    pub fn at(&self, u: Real, v: Real) -> f32 {
        if !(u >= 0.0 && v >= 0.0 && u < self.width as Real && v < self.height as Real) {
            return EDGE_CAP;
        }
        self.dist[v as usize * self.width as usize + u as usize]
    }
}

/// Camera-frame crease samples of a pose that lie on its occluding contour: exactly one of
/// the two faces faces the sensor (the other is too steep or turned away), so the scan
/// shows a depth edge there. A crease between two visible faces (the edge between a box's
/// top and a side seen obliquely) has none and is left out.
pub fn visible_creases(points: &[Point3], sides: &[CreaseSide], pose: &Pose) -> Vec<Vector3> {
    let r = pose.rotation.to_rotation_matrix();
    let t = pose.translation.vector;
    points
        .iter()
        .zip(sides)
        .filter_map(|(p, s)| {
            let [a, b] = s.normals;
            let q = r * p.coords + t;
            (q.z > 0.0 && (faces(&(r * a), &-q) != faces(&(r * b), &-q))).then_some(q)
        })
        .collect()
}

/// Mean capped edge distance (pixels) of camera-frame points moved by `shift`, and the
/// fraction of them within `near` pixels of a scan edge.
#[inline]
pub fn chamfer(
    points: &[Vector3],
    shift: Vector3,
    camera: &CameraIntrinsics,
    dt: &EdgeDistance,
    near: f32,
) -> (Real, Real) {
    if points.is_empty() {
        return (EDGE_CAP as Real, 0.0);
    }
    let (fx, fy, cx, cy) = (camera.fx, camera.fy, camera.cx + 0.5, camera.cy + 0.5);
    let (mut sum, mut close) = (0.0f32, 0usize);
    for q0 in points {
        let q = q0 + shift;
        let iz = 1.0 / q.z;
        let d = dt.at(fx * q.x * iz + cx, fy * q.y * iz + cy);
        sum += d;
        close += (d <= near) as usize;
    }
    (sum as Real / points.len() as Real, close as Real / points.len() as Real)
}

/// The edge check without a depth image: the share of the pose's outline samples (crease
/// samples with exactly one face towards the sensor) where the scan stops. A probe `reach`
/// across the outline from the visible face, in its plane, must find no scan data in its
/// contact cell: the face ends there (beyond a convex edge lies free space, beyond a concave
/// one the part's own solid). A pose that puts a part onto a larger surface (a
/// gear's face onto the floor) has probes on that surface and fails. 1 when the pose shows
/// no outline.
pub fn outline_support(model: &crate::Model, occ: &crate::occupancy::Occupancy, pose: &Pose, reach: Real) -> Real {
    let r = pose.rotation.to_rotation_matrix();
    let t = pose.translation.vector;
    let (mut total, mut ends) = (0usize, 0usize);
    for (p, side) in model.edge_points.iter().zip(&model.edge_sides) {
        let q = r * p.coords + t;
        let (va, vb) = (faces(&(r * side.normals[0]), &-q), faces(&(r * side.normals[1]), &-q));
        if va == vb {
            continue;
        }
        // Across the edge from the face the sensor sees, at two distances (a sparse scan's
        // empty cell is not an end) and half a cell either side of the face's plane (a
        // surface that lies on a cell boundary is found in one of them).
        let k = if va { 0 } else { 1 };
        let (inward, normal) = (r * side.inward[k], r * side.normals[k] * (0.5 * occ.cell()));
        total += 1;
        let empty = [reach, 2.0 * reach].iter().all(|&d| {
            let c = q - inward * d;
            !(occ.get(&Point3::from(c)) || occ.get(&Point3::from(c + normal)) || occ.get(&Point3::from(c - normal)))
        });
        ends += empty as usize;
    }
    if total == 0 {
        1.0
    } else {
        ends as Real / total as Real
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cube_creases_are_its_twelve_edges() {
        let m = Mesh::cuboid(Vector3::new(0.01, 0.01, 0.01));
        let (p, n) = crease_samples(&m, 0.001, CREASE_BUDGET, CONTOUR_COS);
        // 12 edges of 20 mm at 1 mm steps; the face diagonals are not creases.
        assert_eq!(p.len(), 12 * 20);
        assert!(n.iter().all(|s| s.normals[0].dot(&s.normals[1]).abs() < 1e-9));
        // Into each face: along the other face's normal, reversed (a convex edge).
        assert!(n
            .iter()
            .all(|s| (s.inward[0] + s.normals[1]).norm() < 1e-9 && (s.inward[1] + s.normals[0]).norm() < 1e-9));
        assert!(p.iter().all(|q| q.coords.iter().filter(|v| (v.abs() - 0.01).abs() < 1e-12).count() >= 2));
    }

    #[test]
    fn creases_need_welded_vertices_and_fit_the_budget() {
        let m = Mesh::cuboid(Vector3::new(0.01, 0.01, 0.01));
        // Three vertices per face: every edge looks open until welded.
        let vertices = (0..m.faces().len()).flat_map(|f| m.triangle(f)).collect();
        let faces = (0..m.faces().len() as u32).map(|f| [3 * f, 3 * f + 1, 3 * f + 2]).collect();
        let loose = Mesh::new(vertices, faces).unwrap();
        assert_eq!(crease_samples(&loose, 0.001, CREASE_BUDGET, CONTOUR_COS).0.len(), 12 * (2 * 20 + 29));
        // Welded, the same samples (in another order: edges are visited by vertex index).
        let key = |p: &Point3| [p.x, p.y, p.z].map(|v| (v * 1e9).round() as i64);
        let sorted = |m: &Mesh| {
            let mut v: Vec<[i64; 3]> = crease_samples(m, 0.001, CREASE_BUDGET, CONTOUR_COS).0.iter().map(key).collect();
            v.sort_unstable();
            v
        };
        let (a, b) = (sorted(&loose.welded(1e-9)), sorted(&m));
        assert!(a == b, "{} vs {} samples", a.len(), b.len());
        // Past the budget the step widens; the samples stay on the creases, evenly spread.
        let (p, _) = crease_samples(&m, 0.0001, 600, CONTOUR_COS);
        assert_eq!(p.len(), 600);
        assert!(p.iter().all(|q| q.coords.iter().filter(|v| (v.abs() - 0.01).abs() < 1e-12).count() >= 2));
        let x_edges = p.iter().filter(|q| q.x.abs() < 0.0099).count();
        assert!((x_edges as i64 - 200).abs() <= 2, "{x_edges}");
    }

    #[test]
    fn distance_transform_of_a_step() {
        // A raised square in the middle of a plane: edges on the square's border.
        let (w, h) = (40u32, 30u32);
        let mut data = vec![1.0f32; (w * h) as usize];
        for v in 10..20 {
            for u in 10..30 {
                data[(v * w + u) as usize] = 0.9;
            }
        }
        let d = DepthImage::new(w, h, data).unwrap();
        let dt = EdgeDistance::new(&d, 0.01);
        assert_eq!(dt.at(10.0, 15.0), 0.0);
        assert_eq!(dt.at(20.0, 10.0), 0.0);
        assert!((dt.at(20.0, 14.0) - 4.0).abs() < 0.01);
        // Outside the square the lower plane is not an edge (the jump is towards the camera).
        assert!((dt.at(5.0, 15.0) - 5.0).abs() < 0.01);
    }

    #[test]
    fn a_steep_face_is_no_edge_but_a_step_behind_it_is() {
        // Columns 0..20: a face receding 2.8 mm a pixel (75° at 0.8 mm pixels); then a plane
        // 1.5 mm behind where the face would have gone on to.
        let (w, h) = (40u32, 10u32);
        let mut data = vec![0.0f32; (w * h) as usize];
        for v in 0..h {
            for u in 0..w {
                let z = if u < 20 { 0.8 + 0.0028 * u as f32 } else { 0.8 + 0.0028 * 20.0 + 0.0015 };
                data[(v * w + u) as usize] = z;
            }
        }
        let d = DepthImage::new(w, h, data).unwrap();
        let dt = EdgeDistance::new(&d, 0.001);
        // Inside the face no pixel is an edge (each steps 2.8 mm from its neighbour, but in
        // line with the one before): the nearest edge is the step, 19 − u pixels away. (The
        // first column, with no pixel before it to continue, is one.)
        for u in 10..18 {
            assert!((dt.at(u as Real, 5.0) - (19 - u) as f32).abs() < 0.01, "u {u}: {}", dt.at(u as Real, 5.0));
        }
        // The face's last pixel is the near side of a 2.8 + 1.5 mm step: an edge.
        assert_eq!(dt.at(19.0, 5.0), 0.0);
        // The plane behind is not (its neighbour towards the face is nearer).
        assert!(dt.at(25.0, 5.0) > 5.0);
    }

    #[test]
    fn the_noise_of_a_depth_image_is_measured_and_sets_the_step() {
        use rand::{RngExt, SeedableRng};
        // A tilted plane with σ = 0.4 mm of noise (Box–Muller) and a few ridges' edges.
        let (w, h) = (200u32, 400u32);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut gauss = || {
            let (a, b): (f64, f64) = (rng.random::<f64>().max(1e-300), rng.random());
            (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
        };
        let data: Vec<f32> = (0..w * h)
            .map(|i| {
                let (u, v) = (i % w, i / w);
                let z = 0.8 + 0.001 * u as f64 + 0.0005 * v as f64 + 0.0004 * gauss();
                (if u % 50 == 0 { z + 0.05 } else { z }) as f32
            })
            .collect();
        let d = DepthImage::new(w, h, data).unwrap();
        // The ridges bias it up a little: 6 % of the triples straddle one (measured 0.43 mm).
        let n = DepthNoise::of(&d);
        assert!((n.sigma - 0.0004).abs() < 0.00005, "σ {}", n.sigma);
        // A 2 mm sheet: half its wall, above 7 σ of a quiet sensor; a noisy sensor's 7 σ.
        let quiet = DepthNoise { sigma: 0.0001, quantum: 0.0001 };
        assert!((edge_jump(&quiet, 0.002, 0.002) - 0.001).abs() < 1e-12);
        assert!((edge_jump(&n, 0.002, 0.002) - 7.0 * n.sigma).abs() < 1e-12);
        // A thick part: 1.5 spacings.
        assert!((edge_jump(&quiet, 0.004, 0.04) - 0.006).abs() < 1e-12);
        // Terraces 2.5 mm apart, 8 pixels wide, no noise: σ by the median is 0, the step
        // is the quantum's.
        let data: Vec<f32> = (0..w * h).map(|i| 0.8 + 0.0025 * ((i % w) / 8) as f32).collect();
        let t = DepthNoise::of(&DepthImage::new(w, h, data).unwrap());
        assert!(t.sigma < 1e-5 && (t.quantum - 0.0025).abs() < 1e-5, "{t:?}");
        assert!((edge_jump(&t, 0.002, 0.002) - 2.5 * t.quantum).abs() < 1e-12);
    }
}
