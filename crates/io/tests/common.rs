//! Fixtures shared by the io integration tests.
#![allow(dead_code)]

use binpick_core::{CameraIntrinsics, DepthImage, Mesh, Point3, Vector3};

/// A closed tetrahedron-capped prism: 8 vertices, 12 outward triangles (a box, skewed).
pub fn skewed_box() -> Mesh {
    let v = vec![
        Point3::new(0.0, 0.0, 0.0),
        Point3::new(0.1, 0.0, 0.0),
        Point3::new(0.0, 0.05, 0.0),
        Point3::new(0.1, 0.05, 0.0),
        Point3::new(0.01, 0.0, 0.03),
        Point3::new(0.11, 0.0, 0.03),
        Point3::new(0.01, 0.05, 0.03),
        Point3::new(0.11, 0.05, 0.03),
    ];
    let f = vec![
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
    Mesh::new(v, f).unwrap()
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
