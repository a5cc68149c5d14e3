//! Fixtures shared by the io integration tests.
#![allow(dead_code)]

use binpick_core::{CameraIntrinsics, DepthImage, Mesh, Point3, Vector3};

/// A closed box, skewed so that no two of its faces are alike: 8 vertices, 12 outward triangles.
pub fn skewed_box() -> Mesh {
    let b = Mesh::cuboid(Vector3::new(0.05, 0.025, 0.015));
    let v =
        b.vertices().iter().map(|p| Point3::new(p.x + 0.05 + (p.z + 0.015) / 3.0, p.y + 0.025, p.z + 0.015)).collect();
    Mesh::new(v, b.faces().to_vec()).unwrap()
}

pub fn camera() -> CameraIntrinsics {
    CameraIntrinsics::new(600.0, 601.0, 79.5, 59.5, 160, 120).unwrap()
}

/// A depth image with a hole, a step and a slope, in whole millimetres.
pub fn depth() -> DepthImage {
    let (w, h) = (160u32, 120u32);
    let data = (0..w * h)
        .map(|i| {
            let (u, v) = (i % w, i / w);
            if (40..50).contains(&u) && (30..60).contains(&v) {
                0.0
            } else if u > 100 {
                0.650
            } else {
                (0.800 + 0.001 * v as f64) as f32
            }
        })
        .collect();
    DepthImage::new(w, h, data).unwrap()
}

pub fn cloud_points(n: usize) -> (Vec<Point3>, Vec<Vector3>) {
    let p = (0..n).map(|i| Point3::new(i as f64 * 0.001, -(i as f64) * 0.002, 0.5 + i as f64 * 1e-4)).collect();
    let nr = (0..n).map(|i| Vector3::new((i as f64).sin(), (i as f64).cos(), 1.0).normalize()).collect();
    (p, nr)
}
