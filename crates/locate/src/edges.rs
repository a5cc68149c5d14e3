//! Edges: the model's crease edges and the scan's depth edges (section III.B–D of the
//! bin-picking paper).
//!
//! A single-view scan of a part made of faces shows its outline and creases as depth
//! discontinuities: the faces that meet at a crease are either seen at very different
//! angles (one too steep to return) or one hides the other. The model side is its crease
//! edges — mesh edges between faces at more than [`CREASE_COS`] apart, and open boundaries
//! — sampled densely; the scan side is the map of pixels on the near side of a depth jump,
//! and its distance transform. The mean distance from a pose's visible crease samples,
//! projected, to the nearest scan edge (the chamfer distance) is smooth around the true pose
//! where depth agreement is not (a tooth either hits its pixel or the floor), so it serves
//! both to align a part along the image plane and, as the paper proposes, to reject poses
//! whose visible edges find no scan edges.

use std::collections::HashMap;

use binpick_core::{CameraIntrinsics, DepthImage, Mesh, Point3, Pose, Real, Vector3};

use crate::search::faces;

/// Two faces meeting at less than this cosine of their normals make a crease (~50°).
pub const CREASE_COS: Real = 0.65;

/// Samples along the crease edges of a mesh every `step`, with the normals of the faces on
/// either side (the same twice on an open boundary).
pub fn crease_samples(mesh: &Mesh, step: Real) -> (Vec<Point3>, Vec<[Vector3; 2]>) {
    let mut edges: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
    for (f, face) in mesh.faces().iter().enumerate() {
        for (a, b) in [(face[0], face[1]), (face[1], face[2]), (face[2], face[0])] {
            edges.entry((a.min(b), a.max(b))).or_default().push(f);
        }
    }
    let mut keys: Vec<(u32, u32)> = edges.keys().copied().collect();
    keys.sort_unstable();
    let (mut pts, mut nrm) = (Vec::new(), Vec::new());
    let v = mesh.vertices();
    for k in keys {
        let fs = &edges[&k];
        let normals: Vec<Vector3> = fs.iter().filter_map(|&f| mesh.face_normal(f)).collect();
        let pair = match normals.as_slice() {
            [n] => [*n, *n],
            [a, b] if a.dot(b) < CREASE_COS => [*a, *b],
            _ => continue,
        };
        let (a, b) = (v[k.0 as usize], v[k.1 as usize]);
        let len = (b - a).norm();
        let n = (len / step).ceil().max(1.0) as usize;
        for i in 0..n {
            pts.push(a + (b - a) * ((i as Real + 0.5) / n as Real));
            nrm.push(pair);
        }
    }
    (pts, nrm)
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

impl EdgeDistance {
    /// Edge pixels: valid pixels with a 4-neighbour that has no return or lies more than
    /// `jump` metres farther (the near side of a discontinuity); then a two-pass 3-4 chamfer
    /// distance transform.
    pub fn new(depth: &DepthImage, jump: Real) -> EdgeDistance {
        let (w, h) = (depth.width() as usize, depth.height() as usize);
        let d = depth.data();
        let jump = jump as f32;
        let mut dist = vec![EDGE_CAP; w * h];
        if w < 3 || h < 3 {
            return EdgeDistance { width: w as u32, height: h as u32, dist };
        }
        for v in 0..h {
            for u in 0..w {
                let z = d[v * w + u];
                if z <= 0.0 {
                    continue;
                }
                let far = |zn: f32| zn <= 0.0 || zn > z + jump;
                let edge = (u > 0 && far(d[v * w + u - 1]))
                    || (u + 1 < w && far(d[v * w + u + 1]))
                    || (v > 0 && far(d[(v - 1) * w + u]))
                    || (v + 1 < h && far(d[(v + 1) * w + u]));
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

/// Camera-frame crease samples of a pose that the sensor sees: at least one of the two faces
/// faces it.
pub fn visible_creases(points: &[Point3], normals: &[[Vector3; 2]], pose: &Pose) -> Vec<Vector3> {
    let r = pose.rotation.to_rotation_matrix();
    let t = pose.translation.vector;
    points
        .iter()
        .zip(normals)
        .filter_map(|(p, [a, b])| {
            let q = r * p.coords + t;
            (q.z > 0.0 && (faces(&(r * a), &-q) || faces(&(r * b), &-q))).then_some(q)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cube_creases_are_its_twelve_edges() {
        let m = Mesh::cuboid(Vector3::new(0.01, 0.01, 0.01));
        let (p, n) = crease_samples(&m, 0.001);
        // 12 edges of 20 mm at 1 mm steps; the face diagonals are not creases.
        assert_eq!(p.len(), 12 * 20);
        assert!(n.iter().all(|[a, b]| a.dot(b).abs() < 1e-9));
        assert!(p.iter().all(|q| q.coords.iter().filter(|v| (v.abs() - 0.01).abs() < 1e-12).count() >= 2));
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
}
