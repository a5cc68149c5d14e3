//! A z-buffer rasteriser of triangle meshes through an ideal pinhole camera.
//!
//! Per pixel it keeps the nearest surface's depth (z in the camera frame, metres), the
//! instance id of the mesh that produced it and the surface normal (camera frame, facing the
//! camera). Pixel centres are sampled (one sample per pixel, at integer coordinates). Depth is
//! interpolated as 1/z, which is affine in image coordinates for a planar triangle, so the
//! depth of every flat facet is exact to rounding. Back faces are culled (meshes are closed
//! and outward facing); triangles with a corner closer than [`RenderOptions::near`] are
//! dropped rather than clipped, which scenes placed in front of the camera never need.
//!
//! Lens distortion is not rendered: the buffers are ideal-pinhole images; a distorted camera
//! image can be resampled from them.

use binpick_core::{CameraIntrinsics, Mesh, Point3, Pose, Real, Vector3};

/// Pixels with no surface.
pub const NO_INSTANCE: u32 = u32::MAX;

/// One mesh placed in the camera frame.
#[derive(Debug, Clone, Copy)]
pub struct RenderItem<'a> {
    /// The mesh, in its own frame.
    pub mesh: &'a Mesh,
    /// `T_cam_mesh`.
    pub pose: Pose,
    /// The id written to the instance buffer.
    pub id: u32,
}

/// Options of [`render`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    /// Triangles with a corner nearer than this (metres) are skipped.
    pub near: Real,
    /// Skip triangles facing away from the camera.
    pub cull_back_faces: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            near: 0.01,
            cull_back_faces: true,
        }
    }
}

/// The buffers of a render, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderBuffers {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Depth (z, metres); `f64::INFINITY` where nothing was hit.
    pub depth: Vec<Real>,
    /// Instance id; [`NO_INSTANCE`] where nothing was hit.
    pub instance: Vec<u32>,
    /// Unit surface normal, camera frame, facing the camera; zero where nothing was hit.
    pub normal: Vec<[f32; 3]>,
}

impl RenderBuffers {
    /// Empty buffers for a camera.
    pub fn new(camera: &CameraIntrinsics) -> Self {
        let n = camera.width as usize * camera.height as usize;
        Self {
            width: camera.width,
            height: camera.height,
            depth: vec![Real::INFINITY; n],
            instance: vec![NO_INSTANCE; n],
            normal: vec![[0.0; 3]; n],
        }
    }

    /// Number of pixels showing instance `id`.
    pub fn count(&self, id: u32) -> usize {
        self.instance.iter().filter(|&&i| i == id).count()
    }
}

/// Renders meshes into fresh buffers.
pub fn render(camera: &CameraIntrinsics, items: &[RenderItem<'_>], options: &RenderOptions) -> RenderBuffers {
    let mut buf = RenderBuffers::new(camera);
    for item in items {
        render_into(camera, item, options, &mut buf);
    }
    buf
}

/// Renders one mesh into existing buffers (z-tested against what is there).
pub fn render_into(camera: &CameraIntrinsics, item: &RenderItem<'_>, options: &RenderOptions, buf: &mut RenderBuffers) {
    let (w, h) = (buf.width as i64, buf.height as i64);
    let (fx, fy, cx, cy) = (camera.fx, camera.fy, camera.cx, camera.cy);
    let cam_pts: Vec<Point3> = item.mesh.vertices().iter().map(|p| item.pose * p).collect();
    for f in item.mesh.faces() {
        let [a, b, c] = f.map(|k| cam_pts[k as usize]);
        if a.z < options.near || b.z < options.near || c.z < options.near {
            continue;
        }
        let n = (b - a).cross(&(c - a));
        // Facing the camera when the normal points against the viewing ray.
        let facing = n.dot(&a.coords);
        if options.cull_back_faces && facing >= 0.0 {
            continue;
        }
        let len = n.norm();
        if len == 0.0 {
            continue;
        }
        let nn: Vector3 = if facing > 0.0 { -n / len } else { n / len };
        let proj = |p: &Point3| (fx * p.x / p.z + cx, fy * p.y / p.z + cy, 1.0 / p.z);
        let (x0, y0, iz0) = proj(&a);
        let (x1, y1, iz1) = proj(&b);
        let (x2, y2, iz2) = proj(&c);
        let area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0);
        if area == 0.0 || !area.is_finite() {
            continue;
        }
        let umin = x0.min(x1).min(x2).ceil().max(0.0) as i64;
        let umax = (x0.max(x1).max(x2).floor() as i64).min(w - 1);
        let vmin = y0.min(y1).min(y2).ceil().max(0.0) as i64;
        let vmax = (y0.max(y1).max(y2).floor() as i64).min(h - 1);
        if umin > umax || vmin > vmax {
            continue;
        }
        let inv_area = 1.0 / area;
        let normal = [nn.x as f32, nn.y as f32, nn.z as f32];
        for v in vmin..=vmax {
            let py = v as Real;
            for u in umin..=umax {
                let px = u as Real;
                // Barycentric weights from edge functions, normalised by the signed area.
                let w0 = ((x1 - px) * (y2 - py) - (x2 - px) * (y1 - py)) * inv_area;
                let w1 = ((x2 - px) * (y0 - py) - (x0 - px) * (y2 - py)) * inv_area;
                let w2 = 1.0 - w0 - w1;
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                let z = 1.0 / (w0 * iz0 + w1 * iz1 + w2 * iz2);
                let i = (v * w + u) as usize;
                if z < buf.depth[i] {
                    buf.depth[i] = z;
                    buf.instance[i] = item.id;
                    buf.normal[i] = normal;
                }
            }
        }
    }
}
