//! What the planning tests share: exact depth images of scenes seen from above.

use binpick_core::{CameraIntrinsics, DepthImage, Point3, Real};

/// A 400 x 300 depth image (1 mm per pixel at 1 m) and its point cloud, the depth along each
/// pixel's ray given by `depth_at(dx, dy)`, the ray's direction being (dx, dy, 1).
pub fn render(depth_at: impl Fn(Real, Real) -> Real) -> (DepthImage, CameraIntrinsics, Vec<Point3>) {
    let cam = CameraIntrinsics::new(1000.0, 1000.0, 200.0, 150.0, 400, 300).unwrap();
    let mut depth = DepthImage::empty(400, 300);
    let mut pts = Vec::new();
    for v in 0..300 {
        for u in 0..400 {
            let (dx, dy) = ((u as Real - cam.cx) / cam.fx, (v as Real - cam.cy) / cam.fy);
            let z = depth_at(dx, dy);
            depth.set(u, v, z).unwrap();
            pts.push(Point3::new(dx * z, dy * z, z));
        }
    }
    (depth, cam, pts)
}
