//! Edge refinement on organised scans: the pose along the image plane.
//!
//! Point-to-plane ICP pins a part's faces that face the sensor, but not where they end: a
//! flat part seen from above (a gear, a plate) can slide in its plane at no cost, and its
//! side walls — which would hold it — are too steep for the sensor to return. The outline
//! and creases are in the depth image as depth edges, though ([`crate::edges`]). This stage
//! minimises the chamfer distance of the pose's visible crease samples to the scan's depth
//! edges by a coarse-to-fine grid search over the two translations across the optical axis
//! and the rotation about it (through the part's centre), keeping the depth and tilt that
//! ICP found. (binpick first maximised the agreement of projected model points with the
//! measured depth; that objective is flat between a tooth hitting its pixel or the floor and
//! left a tenth of the gears 2–6 mm off, the chamfer distance halved the mean error.)

use binpick_core::{CameraIntrinsics, Pose, Real, Translation3, UnitQuaternion, Vector3};

use crate::model::Model;

/// At most this many visible crease samples guide the grid search (every k-th of the rest).
/// The final edge check counts them all. 400 rather than 1,500: on 10 heaps of every corpus
/// part, the same parts found (4,126 → 4,129 of 4,754) and wrong poses (141 → 145), in 5–40 %
/// less time per heap.
const SEARCH_SAMPLES: usize = 400;

/// Minimises the chamfer distance of the visible crease samples to the scan's depth edges
/// ([`crate::edges`]) over shifts across the optical axis (±`reach`) and rotations about it
/// (±`angle`), in `levels` levels of a 5 x 5 x 5 grid, each a quarter of the last.
#[allow(clippy::too_many_arguments)]
pub fn refine_edges(
    model: &Model,
    camera: &CameraIntrinsics,
    dt: &crate::edges::EdgeDistance,
    pose: &Pose,
    reach: Real,
    angle: Real,
    levels: usize,
) -> (Pose, Real) {
    use crate::edges::{chamfer, visible_creases};
    let mut best = *pose;
    let pts0 = visible_creases(&model.edge_points, &model.edge_sides, pose);
    let mut best_c = chamfer(&pts0, Vector3::zeros(), camera, dt, 1.5).0;
    let (mut step_t, mut step_a) = (reach / 2.0, angle / 2.0);
    let mut moved = Vec::new();
    for _ in 0..levels {
        let base = best;
        let mut pts = visible_creases(&model.edge_points, &model.edge_sides, &base);
        // Every k-th of a long outline is as good a guide for 125 trial poses, and they cost
        // in proportion (a helical gear's flanks make tens of thousands).
        if pts.len() > SEARCH_SAMPLES {
            let k = pts.len().div_ceil(SEARCH_SAMPLES);
            pts = pts.into_iter().step_by(k).collect();
        }
        let c = (base * model.centre).coords;
        let axis = c.normalize();
        for k in -2i32..=2 {
            let rot = UnitQuaternion::from_scaled_axis(axis * (k as Real * step_a)).to_rotation_matrix();
            moved.clear();
            moved.extend(pts.iter().map(|q| rot * (q - c) + c));
            for i in -2i32..=2 {
                for j in -2i32..=2 {
                    if i == 0 && j == 0 && k == 0 {
                        continue;
                    }
                    let shift = Vector3::new(i as Real * step_t, j as Real * step_t, 0.0);
                    let (cost, _) = chamfer(&moved, shift, camera, dt, 1.5);
                    if cost < best_c {
                        best_c = cost;
                        let r = UnitQuaternion::from_scaled_axis(axis * (k as Real * step_a));
                        best = Pose::from_parts(Translation3::from(c + shift - r * c), r) * base;
                    }
                }
            }
        }
        step_t /= 4.0;
        step_a /= 4.0;
    }
    (best, best_c)
}
