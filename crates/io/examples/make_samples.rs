//! Regenerates the `samples/` folder the README's first command inspects: a box-shaped part
//! (STL) lying on a tilted floor, seen by a 640x480 depth camera, ray-cast analytically.
//!
//! `cargo run -p binpick-io --example make_samples -- samples`

use std::path::PathBuf;

use binpick_core::{
    CameraIntrinsics, DepthImage, GridNormalOptions, Mesh, Point3, Pose, RayTable, Rotation3, Translation3,
    UnitQuaternion, Vector3,
};
use binpick_io::json::PoseRecord;

/// Half sizes of the part, metres.
const HALF: [f64; 3] = [0.06, 0.04, 0.025];

fn part_mesh() -> Mesh {
    Mesh::cuboid(Vector3::from(HALF))
}

/// Ray `o + t d` against the box in its own frame (slab method): entry distance and normal.
fn hit_box(o: Vector3, d: Vector3) -> Option<(f64, Vector3)> {
    let (mut t0, mut t1, mut axis) = (f64::NEG_INFINITY, f64::INFINITY, 0);
    for k in 0..3 {
        if d[k].abs() < 1e-15 {
            if o[k].abs() > HALF[k] {
                return None;
            }
            continue;
        }
        let (a, b) = ((-HALF[k] - o[k]) / d[k], (HALF[k] - o[k]) / d[k]);
        let (lo, hi) = if a < b { (a, b) } else { (b, a) };
        if lo > t0 {
            t0 = lo;
            axis = k;
        }
        t1 = t1.min(hi);
    }
    if t0 > t1 || t0 <= 0.0 {
        return None;
    }
    let mut n = Vector3::zeros();
    n[axis] = -d[axis].signum();
    Some((t0, n))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| "samples".into()));
    let scan = out.join("scan");
    std::fs::create_dir_all(&scan)?;
    let cam = CameraIntrinsics::new(525.0, 525.0, 319.5, 239.5, 640, 480)?;
    // Floor 0.95 m ahead, tilted 20° about x, its normal towards the camera.
    let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 20f64.to_radians());
    let n_floor = tilt * Vector3::new(0.0, 0.0, -1.0);
    let floor_point = Vector3::new(0.0, 0.0, 0.95);
    // The part lies on the floor, turned 30° about the floor normal.
    let up = n_floor;
    let x0 = (tilt * Vector3::x()).normalize();
    let spin = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(up), 30f64.to_radians());
    let x_axis = spin * x0;
    let y_axis = up.cross(&x_axis);
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_basis_unchecked(&[x_axis, y_axis, up]));
    let centre = floor_point + up * HALF[2] + x0 * 0.02;
    let t_cam_part = Pose::from_parts(Translation3::from(centre), rot);
    let t_part_cam = t_cam_part.inverse();

    let rays = RayTable::new(&cam);
    let mut depth = DepthImage::empty(cam.width, cam.height);
    let mut intensity = image::GrayImage::new(cam.width, cam.height);
    for v in 0..cam.height {
        for u in 0..cam.width {
            let r = rays.ray(u, v).ok_or("ray")?;
            let d = Vector3::new(r[0], r[1], 1.0);
            // z = t because the ray's z component is 1.
            let mut best = (floor_point.dot(&n_floor) / n_floor.dot(&d), n_floor, 0.35);
            let o_part = t_part_cam * Point3::origin();
            if let Some((t, n)) = hit_box(o_part.coords, t_part_cam.rotation * d) {
                if t < best.0 {
                    best = (t, rot * n, 0.8);
                }
            }
            let (z, n, albedo) = best;
            depth.set(u, v, z)?;
            let shade = albedo * n.dot(&(-d.normalize())).max(0.0);
            intensity.put_pixel(u, v, image::Luma([(shade * 255.0).round() as u8]));
        }
    }
    binpick_io::stl::write_stl(&out.join("part.stl"), &part_mesh(), binpick_io::stl::StlEncoding::Binary)?;
    binpick_io::json::write_camera(&scan.join("camera.json"), &cam, Some(0.0001))?;
    binpick_io::depth::write_depth(&scan.join("depth.png"), &depth, 0.0001)?;
    binpick_io::image::write_gray8(&scan.join("intensity.png"), &intensity)?;
    // The cloud of every 4th pixel each way, to keep the repository small.
    let cloud = depth.to_oriented_cloud(&rays, &GridNormalOptions::default())?;
    let grid = cloud.grid().ok_or("organised")?;
    let keep: Vec<usize> = (0..cloud.len())
        .filter(|&i| {
            let (u, v) = grid.pixel(i);
            u % 4 == 0 && v % 4 == 0
        })
        .collect();
    let points: Vec<Point3> = keep.iter().map(|&i| cloud.points()[i]).collect();
    let normals: Vec<Vector3> = keep.iter().map(|&i| cloud.normals()[i]).collect();
    binpick_io::ply::write_ply(
        &scan.join("cloud.ply"),
        &points,
        Some(&normals),
        &[],
        binpick_io::ply::PlyEncoding::BinaryLittleEndian,
    )?;
    binpick_io::json::write_poses(
        &scan.join("truth.json"),
        &[PoseRecord { pose: t_cam_part, score: 1.0, inliers: None }],
    )?;
    println!("wrote {}", out.display());
    Ok(())
}
