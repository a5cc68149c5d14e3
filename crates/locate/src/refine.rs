//! Projective refinement on organised scans: the pose along the image plane.
//!
//! Point-to-plane ICP pins a part's faces that face the sensor, but not where they end: a
//! flat part seen from above (a gear, a plate) can slide in its plane at no cost, and its
//! side walls — which would hold it — are too steep for the sensor to return. The outline
//! is in the depth image, though: a model point projected onto its pixel either agrees with
//! the measured depth (it lies on the part) or falls onto the floor, the bore, a lower
//! neighbour (it does not). This stage maximises the agreement
//! `Σ max(0, 1 − (Δz / tol)²)` over the visible model points by a coarse-to-fine grid search
//! over the two translations across the optical axis and the rotation about it (through the
//! part's centre), keeping the depth and tilt that ICP found.

use binpick_core::{CameraIntrinsics, DepthImage, Pose, Real, Translation3, UnitQuaternion, Vector3};

use crate::model::Model;
use crate::search::faces;

/// The agreement of a pose with the depth image (see the module docs).
pub fn agreement(model: &Model, depth: &DepthImage, camera: &CameraIntrinsics, pose: &Pose, tol: Real) -> Real {
    let pts = visible_points(model, pose);
    agreement_of(&pts, Vector3::zeros(), depth, camera, tol)
}

/// The model points that face the sensor, in the camera frame.
fn visible_points(model: &Model, pose: &Pose) -> Vec<Vector3> {
    let r = pose.rotation.to_rotation_matrix();
    let t = pose.translation.vector;
    model
        .points
        .iter()
        .zip(&model.normals)
        .filter_map(|(p, n)| {
            let q = r * p.coords + t;
            (q.z > 0.0 && faces(&(r * n), &-q)).then_some(q)
        })
        .collect()
}

/// The agreement of camera-frame points moved by `shift`.
#[inline]
fn agreement_of(points: &[Vector3], shift: Vector3, depth: &DepthImage, camera: &CameraIntrinsics, tol: Real) -> Real {
    let inv_tol2 = 1.0 / (tol * tol);
    // Pixel centres at integer coordinates: nearest pixel = floor(x + 0.5).
    let (fx, fy, cx, cy) = (camera.fx, camera.fy, camera.cx + 0.5, camera.cy + 0.5);
    let (w, h) = (depth.width() as Real, depth.height() as Real);
    let data = depth.data();
    let width = depth.width() as usize;
    let mut s = 0.0;
    for q0 in points {
        // Ideal pinhole: the depth images binpick matches against are undistorted.
        let q = q0 + shift;
        let iz = 1.0 / q.z;
        let u = fx * q.x * iz + cx;
        let v = fy * q.y * iz + cy;
        if !(u >= 0.0 && v >= 0.0 && u < w && v < h) {
            continue;
        }
        let z = data[v as usize * width + u as usize] as Real;
        if z > 0.0 {
            let d = z - q.z;
            s += (1.0 - d * d * inv_tol2).max(0.0);
        }
    }
    s
}

/// Maximises [`agreement`] over shifts across the optical axis (±`reach`) and rotations
/// about it (±`angle`), in `levels` levels of a 5 x 5 x 5 grid, each a quarter of the last.
/// The visible points are found once per level (a shift across the axis barely changes them).
#[allow(clippy::too_many_arguments)]
pub fn refine_projective(
    model: &Model,
    depth: &DepthImage,
    camera: &CameraIntrinsics,
    pose: &Pose,
    tol: Real,
    reach: Real,
    angle: Real,
    levels: usize,
) -> (Pose, Real) {
    let mut best = *pose;
    let mut best_s = agreement(model, depth, camera, pose, tol);
    let n0: i32 = std::env::var("WIDE").ok().and_then(|v| v.parse().ok()).unwrap_or(2);
    let (mut step_t, mut step_a) = (reach / n0 as Real, angle / n0 as Real);
    let mut moved = Vec::new();
    let wide: i32 = std::env::var("WIDE").ok().and_then(|v| v.parse().ok()).unwrap_or(2);
    for level in 0..levels {
        let n = if level == 0 { wide } else { 2 };
        let base = best;
        let pts = visible_points(model, &base);
        let c = (base * model.centre).coords;
        let axis = c.normalize();
        for k in -n..=n {
            let rot = UnitQuaternion::from_scaled_axis(axis * (k as Real * step_a)).to_rotation_matrix();
            // Rotate about the part's centre ...
            moved.clear();
            moved.extend(pts.iter().map(|q| rot * (q - c) + c));
            for i in -n..=n {
                for j in -n..=n {
                    if i == 0 && j == 0 && k == 0 {
                        continue;
                    }
                    // ... then shift across the optical axis.
                    let shift = Vector3::new(i as Real * step_t, j as Real * step_t, 0.0);
                    let shifted = agreement_of(&moved, shift, depth, camera, tol);
                    if shifted > best_s {
                        best_s = shifted;
                        let r = UnitQuaternion::from_scaled_axis(axis * (k as Real * step_a));
                        let motion = Pose::from_parts(Translation3::from(c + shift - r * c), r);
                        best = motion * base;
                    }
                }
            }
        }
        step_t /= if level == 0 { 2.0 * n as Real } else { 4.0 };
        step_a /= if level == 0 { 2.0 * n as Real } else { 4.0 };
    }
    (best, best_s)
}
