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

/// The light of the simulated camera images: above the scene, behind and to the left of the
/// camera (unit vector towards the light, camera frame).
pub fn camera_side_light() -> Vector3 {
    Vector3::new(-0.3, 0.4, -1.0).normalize()
}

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
        Self { near: 0.01, cull_back_faces: true }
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

    /// Resets every pixel to "nothing hit", keeping the allocation.
    pub fn clear(&mut self) {
        self.depth.fill(Real::INFINITY);
        self.instance.fill(NO_INSTANCE);
        self.normal.fill([0.0; 3]);
    }

    /// The surface point seen at pixel index `k` (`v * width + u`), camera frame; `None` where
    /// nothing was hit. (The buffers are ideal-pinhole images, so this is a pinhole
    /// back-projection.)
    pub fn point(&self, camera: &CameraIntrinsics, k: usize) -> Option<Point3> {
        let z = self.depth[k];
        if !z.is_finite() {
            return None;
        }
        let (u, v) = ((k % self.width as usize) as Real, (k / self.width as usize) as Real);
        Some(Point3::new((u - camera.cx) / camera.fx * z, (v - camera.cy) / camera.fy * z, z))
    }

    /// Lambert's cosine at pixel index `k` for a light in direction `to_light` (unit, camera
    /// frame, from the surface towards the light); 0 where nothing was hit or the surface faces
    /// away.
    pub fn lambert(&self, k: usize, to_light: &Vector3) -> Real {
        let n = self.normal[k];
        (n[0] as Real * to_light.x + n[1] as Real * to_light.y + n[2] as Real * to_light.z).max(0.0)
    }

    /// Number of pixels showing instance `id`.
    pub fn count(&self, id: u32) -> usize {
        self.instance.iter().filter(|&&i| i == id).count()
    }
}

/// ⌊x⌋ for the pixel range, without a libm call (x86-64's baseline has no rounding
/// instruction); saturates far outside the image, which the callers clamp anyway.
#[inline(always)]
fn floor(x: Real) -> i64 {
    let t = x as i64;
    if (t as Real) > x {
        t - 1
    } else {
        t
    }
}

/// ⌈x⌉, as [`floor`].
#[inline(always)]
fn ceil(x: Real) -> i64 {
    let t = x as i64;
    if (t as Real) < x {
        t + 1
    } else {
        t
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
///
/// Each triangle is scanned line by line, along its longer extent, over the exact span where
/// its three edge functions are non-negative, so long thin triangles (the bands of a revolved
/// part) cost their area, not their bounding box.
pub fn render_into(camera: &CameraIntrinsics, item: &RenderItem<'_>, options: &RenderOptions, buf: &mut RenderBuffers) {
    let (w, h) = (buf.width as i64, buf.height as i64);
    let (fx, fy, cx, cy) = (camera.fx, camera.fy, camera.cx, camera.cy);
    let cam_pts: Vec<Point3> = item.mesh.vertices().iter().map(|p| item.pose * p).collect();
    // Image position and 1/z of every vertex, once.
    let proj: Vec<[Real; 3]> = cam_pts.iter().map(|p| [fx * p.x / p.z + cx, fy * p.y / p.z + cy, 1.0 / p.z]).collect();
    for f in item.mesh.faces() {
        let [ia, ib, ic] = f.map(|k| k as usize);
        if cam_pts[ia].z < options.near || cam_pts[ib].z < options.near || cam_pts[ic].z < options.near {
            continue;
        }
        let [x0, y0, iz0] = proj[ia];
        let [x1, y1, iz1] = proj[ib];
        let [x2, y2, iz2] = proj[ic];
        // With every corner in front of the camera, the projected signed area has the sign of
        // n · a: negative for a face towards the camera. Culling and the empty-span test come
        // before any 3-D work, since most triangles of a detailed part cover no pixel centre.
        let area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0);
        if area == 0.0 || !area.is_finite() || (options.cull_back_faces && area > 0.0) {
            continue;
        }
        let vmin = ceil(y0.min(y1).min(y2)).max(0);
        let vmax = floor(y0.max(y1).max(y2)).min(h - 1);
        let xmin = ceil(x0.min(x1).min(x2)).max(0);
        let xmax = floor(x0.max(x1).max(x2)).min(w - 1);
        if vmin > vmax || xmin > xmax {
            continue;
        }
        let (a, b, c) = (&cam_pts[ia], &cam_pts[ib], &cam_pts[ic]);
        let n = (b - a).cross(&(c - a));
        let len = n.norm();
        if len == 0.0 {
            continue;
        }
        let nn: Vector3 = if area > 0.0 { -n / len } else { n / len };
        let inv_area = 1.0 / area;
        let normal = [nn.x as f32, nn.y as f32, nn.z as f32];
        // Barycentric weight k as an affine function of (px, py): wk = ak px + bk py + ck.
        let coef = |xa: Real, ya: Real, xb: Real, yb: Real| {
            // ((xa - px)(yb - py) - (xb - px)(ya - py)) / area
            let ak = (ya - yb) * inv_area;
            let bk = (xb - xa) * inv_area;
            let ck = (xa * yb - xb * ya) * inv_area;
            (ak, bk, ck)
        };
        let e = [coef(x1, y1, x2, y2), coef(x2, y2, x0, y0), coef(x0, y0, x1, y1)];
        // Scan along the triangle's longer extent, one line of the shorter at a time, so a
        // sliver costs few lines. Along a line `t` the span in `s` is bounded by each edge:
        // w_k = p_k s + q_k t + r_k >= 0  ⇔  s >= or <= (−q_k t − r_k) / p_k.
        let tall = vmax - vmin > xmax - xmin;
        let (t_lo, t_hi, s_lo, s_hi) = if tall { (xmin, xmax, vmin, vmax) } else { (vmin, vmax, xmin, xmax) };
        let bounds = e.map(|(ak, bk, ck)| {
            let (pk, qk) = if tall { (bk, ak) } else { (ak, bk) };
            if pk != 0.0 {
                (pk.signum(), -qk / pk, -ck / pk)
            } else {
                (0.0, qk, ck)
            }
        });
        for t in t_lo..=t_hi {
            let tf = t as Real;
            let (mut lo, mut hi) = (s_lo, s_hi);
            for &(sign, m, c0) in &bounds {
                if sign > 0.0 {
                    lo = lo.max(ceil(m * tf + c0 - 1e-9));
                } else if sign < 0.0 {
                    hi = hi.min(floor(m * tf + c0 + 1e-9));
                } else if m * tf + c0 < 0.0 {
                    hi = lo - 1;
                }
            }
            for s_ in lo..=hi {
                let (u, v) = if tall { (t, s_) } else { (s_, t) };
                let (px, py) = (u as Real, v as Real);
                let w0 = e[0].0 * px + e[0].1 * py + e[0].2;
                let w1 = e[1].0 * px + e[1].1 * py + e[1].2;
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
