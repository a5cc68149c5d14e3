//! Depth images and their back-projection to organised point clouds.
//!
//! A [`DepthImage`] holds the z coordinate of the surface seen through each pixel, metres, with
//! `0` for "no return". Values are stored as `f32`: a depth sensor's resolution is far coarser
//! than f32's (0.1 µm at 1 m), and halving the buffer halves the memory traffic of every pass
//! over a 1032x772 scan; every computation on them is f64.
//!
//! Back-projection goes through a [`RayTable`], the ideal normalised ray of every pixel,
//! computed once per camera. For a pinhole camera the table is separable (one x per column,
//! one y per row); with lens distortion it holds one ray per pixel, since undistortion is
//! iterative and too slow to repeat for each scan.
//!
//! Normals from the pixel grid: the normal at a pixel is the cross product of the surface's
//! derivatives along the image rows and columns, taken by central differences where both
//! neighbours are valid and continuous, by one-sided differences where only one is. A
//! neighbour whose depth differs by more than [`GridNormalOptions::max_depth_jump`] times the
//! pixel's depth lies across a depth edge and is not used; a pixel with no usable neighbour
//! along rows or along columns gets no normal and is left out of the oriented cloud. Normals
//! face the camera (n · p < 0).

use crate::camera::CameraIntrinsics;
use crate::cloud::{OrientedCloud, PixelGrid, PointCloud};
use crate::error::{CoreError, Result};
use crate::math::{Point2, Point3, Real, Vector3};

/// The pinhole camera and depth image behind an organised cloud (a structured-light or
/// time-of-flight sensor's cloud whose points sit on its pixel grid), recovered by fitting
/// `u = fx x/z + cx` and `v = fy y/z + cy` to every point by least squares.
///
/// `None` when the cloud has no pixels, fewer than 10 points in front of the sensor, a
/// degenerate spread, or a fit whose RMS reprojection error exceeds `max_rms_px` (the points
/// were moved off the grid, e.g. transformed or filtered): such a cloud is used as points.
pub fn depth_from_organised(cloud: &PointCloud, max_rms_px: Real) -> Option<(DepthImage, CameraIntrinsics)> {
    let grid = cloud.grid()?;
    let pts = cloud.points();
    // Normal equations of the two 1-D regressions.
    let fit = |coord: fn(&Point3) -> Real, pixel: fn(u32, u32) -> u32| -> Option<(Real, Real, Real)> {
        let (mut n, mut sx, mut sxx, mut sy, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (i, p) in pts.iter().enumerate() {
            if p.z <= 0.0 {
                continue;
            }
            let (u, v) = grid.pixel(i);
            let x = coord(p) / p.z;
            let y = pixel(u, v) as Real;
            n += 1.0;
            sx += x;
            sxx += x * x;
            sy += y;
            sxy += x * y;
        }
        let det = n * sxx - sx * sx;
        if n < 10.0 || det.abs() < 1e-12 * n * n {
            return None;
        }
        let f = (n * sxy - sx * sy) / det;
        let c = (sy - f * sx) / n;
        let mut sse = 0.0;
        for (i, p) in pts.iter().enumerate() {
            if p.z > 0.0 {
                let (u, v) = grid.pixel(i);
                let r = f * coord(p) / p.z + c - pixel(u, v) as Real;
                sse += r * r;
            }
        }
        Some((f, c, (sse / n).sqrt()))
    };
    let (fx, cx, ru) = fit(|p| p.x, |u, _| u)?;
    let (fy, cy, rv) = fit(|p| p.y, |_, v| v)?;
    if !(ru.max(rv) <= max_rms_px && fx > 0.0 && fy > 0.0) {
        return None;
    }
    let camera = CameraIntrinsics::new(fx, fy, cx, cy, grid.width, grid.height).ok()?;
    let mut depth = DepthImage::empty(grid.width, grid.height);
    for (i, p) in pts.iter().enumerate() {
        if p.z > 0.0 {
            depth.data[grid.index[i] as usize] = p.z as f32;
        }
    }
    Some((depth, camera))
}

/// A depth image: z of the surface per pixel, metres, 0 where the sensor got no return.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    width: u32,
    height: u32,
    data: Vec<f32>,
}

impl DepthImage {
    /// A depth image from row-major depths in metres.
    ///
    /// # Errors
    /// [`CoreError::LengthMismatch`] when `data` does not hold `width * height` values;
    /// [`CoreError::InvalidParameter`] for a zero size or a negative or non-finite depth (the
    /// value is reported; use 0 for "no return").
    pub fn new(width: u32, height: u32, data: Vec<f32>) -> Result<Self> {
        if width == 0 || height == 0 {
            return Err(CoreError::InvalidParameter {
                name: "depth image size",
                value: 0.0,
                reason: "width and height must be > 0",
            });
        }
        let n = width as usize * height as usize;
        if data.len() != n {
            return Err(CoreError::LengthMismatch { what: "depth image data", left: n, right: data.len() });
        }
        if let Some(&bad) = data.iter().find(|d| !(d.is_finite() && **d >= 0.0)) {
            return Err(CoreError::InvalidParameter {
                name: "depth",
                value: bad as f64,
                reason: "depths must be finite and >= 0 (0 = no return)",
            });
        }
        Ok(Self { width, height, data })
    }

    /// An image of the given size with no valid pixel.
    pub fn empty(width: u32, height: u32) -> Self {
        Self { width, height, data: vec![0.0; width as usize * height as usize] }
    }

    /// The depth image a camera would see of points given in its frame: each point lands on
    /// the pixel nearest its projection, and the nearest point of a pixel wins. Points behind
    /// the camera or outside the image are left out. For a cloud that came from this camera
    /// (organised or not) this is the sensor's depth image back.
    pub fn from_points(camera: &CameraIntrinsics, points: &[Point3]) -> Self {
        let mut img = Self::empty(camera.width, camera.height);
        for p in points {
            if !(p.z > 0.0 && p.z.is_finite()) {
                continue;
            }
            let Some(px) = camera.project(p) else { continue };
            let (u, v) = (px.x.round(), px.y.round());
            if u < 0.0 || v < 0.0 || u >= camera.width as Real || v >= camera.height as Real {
                continue;
            }
            let i = v as usize * camera.width as usize + u as usize;
            let z = p.z as f32;
            if img.data[i] == 0.0 || z < img.data[i] {
                img.data[i] = z;
            }
        }
        img
    }

    /// Width, pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height, pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Row-major depths, metres (0 = no return).
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// The depth at pixel `(u, v)`, metres; `None` outside the image or with no return.
    pub fn get(&self, u: u32, v: u32) -> Option<Real> {
        if u >= self.width || v >= self.height {
            return None;
        }
        let d = self.data[(v * self.width + u) as usize];
        (d > 0.0).then_some(d as Real)
    }

    /// Sets the depth at `(u, v)` (metres; 0 clears it).
    ///
    /// # Errors
    /// [`CoreError::InvalidParameter`] for a pixel outside the image or a negative or
    /// non-finite depth.
    pub fn set(&mut self, u: u32, v: u32, depth: Real) -> Result<()> {
        if u >= self.width || v >= self.height {
            return Err(CoreError::InvalidParameter {
                name: "pixel",
                value: (v as f64) * self.width as f64 + u as f64,
                reason: "outside the depth image",
            });
        }
        if !(depth.is_finite() && depth >= 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "depth",
                value: depth,
                reason: "depths must be finite and >= 0",
            });
        }
        self.data[(v * self.width + u) as usize] = depth as f32;
        Ok(())
    }

    /// Number of pixels with a return.
    pub fn valid_count(&self) -> usize {
        self.data.iter().filter(|d| **d > 0.0).count()
    }

    /// Fraction of pixels with a return, in [0, 1].
    pub fn valid_fraction(&self) -> Real {
        self.valid_count() as Real / self.data.len() as Real
    }

    /// Smallest and largest valid depth, metres; `None` when no pixel is valid.
    pub fn range(&self) -> Option<(Real, Real)> {
        let mut it = self.data.iter().copied().filter(|d| *d > 0.0);
        let first = it.next()?;
        let (lo, hi) = it.fold((first, first), |(lo, hi), d| (lo.min(d), hi.max(d)));
        Some((lo as Real, hi as Real))
    }

    fn check_rays(&self, rays: &RayTable) -> Result<()> {
        if rays.width != self.width || rays.height != self.height {
            return Err(CoreError::InvalidParameter {
                name: "camera size",
                value: rays.width as f64,
                reason: "camera width/height differ from the depth image's",
            });
        }
        Ok(())
    }

    /// Back-projects every valid pixel into the camera frame: an organised cloud without normals.
    ///
    /// # Errors
    /// [`CoreError::InvalidParameter`] when the ray table is for another image size.
    pub fn to_cloud(&self, rays: &RayTable) -> Result<PointCloud> {
        self.check_rays(rays)?;
        let mut points = Vec::with_capacity(self.data.len());
        let mut index = Vec::with_capacity(self.data.len());
        for v in 0..self.height {
            for u in 0..self.width {
                let i = (v * self.width + u) as usize;
                let z = self.data[i] as Real;
                if z > 0.0 {
                    if let Some(r) = rays.ray(u, v) {
                        points.push(Point3::new(r[0] * z, r[1] * z, z));
                        index.push(i as u32);
                    }
                }
            }
        }
        let grid = PixelGrid { width: self.width, height: self.height, index };
        Ok(PointCloud::from_parts_unchecked(points, None, Some(grid)))
    }

    /// Back-projects every valid pixel that has a normal from the pixel grid (module docs).
    ///
    /// # Errors
    /// [`CoreError::InvalidParameter`] when the ray table is for another image size.
    pub fn to_oriented_cloud(&self, rays: &RayTable, options: &GridNormalOptions) -> Result<OrientedCloud> {
        let mut buffers = CloudBuffers::default();
        self.to_oriented_cloud_into(rays, options, &mut buffers)?;
        Ok(buffers.take())
    }

    /// As [`Self::to_oriented_cloud`], writing into reusable buffers: a sensor loop calls this
    /// once per frame and allocates nothing after the first.
    ///
    /// # Errors
    /// As [`Self::to_oriented_cloud`].
    pub fn to_oriented_cloud_into(
        &self,
        rays: &RayTable,
        options: &GridNormalOptions,
        out: &mut CloudBuffers,
    ) -> Result<()> {
        self.check_rays(rays)?;
        options.validate()?;
        out.points.clear();
        out.normals.clear();
        out.index.clear();
        self.rows_into(rays, options, 0..self.height as usize, out);
        Ok(())
    }

    /// As [`Self::to_oriented_cloud_into`] for the pixel rows `rows` only (their neighbours
    /// outside still give the normals), appending to `out`: the same points, normals and
    /// pixel indices, in the same order, as those rows of the whole image give. Bands of rows
    /// can be converted in parallel and their buffers joined in order.
    ///
    /// # Errors
    /// As [`Self::to_oriented_cloud`]; rows beyond the image are
    /// [`CoreError::InvalidParameter`].
    pub fn to_oriented_cloud_rows_into(
        &self,
        rays: &RayTable,
        options: &GridNormalOptions,
        rows: std::ops::Range<usize>,
        out: &mut CloudBuffers,
    ) -> Result<()> {
        self.check_rays(rays)?;
        options.validate()?;
        if rows.end > self.height as usize {
            return Err(CoreError::InvalidParameter {
                name: "rows",
                value: rows.end as Real,
                reason: "must end within the image's height",
            });
        }
        self.rows_into(rays, options, rows, out);
        Ok(())
    }

    fn rows_into(
        &self,
        rays: &RayTable,
        options: &GridNormalOptions,
        rows: std::ops::Range<usize>,
        out: &mut CloudBuffers,
    ) {
        out.width = self.width;
        out.height = self.height;
        match &rays.rays {
            Rays::Separable { xs, ys } => grid_normals(self, options, out, rows, |u, v| (xs[u], ys[v])),
            Rays::PerPixel(r) => {
                let w = self.width as usize;
                grid_normals(self, options, out, rows, |u, v| {
                    let [x, y] = r[v * w + u];
                    (x, y)
                })
            }
        }
    }
}

/// The loop of [`DepthImage::to_oriented_cloud_into`], monomorphised per ray layout.
///
/// Each derivative is `p(next) − p(prev)` where `next`/`prev` is the neighbour if it is valid
/// and continuous and the pixel itself otherwise: central differences, one-sided ones and "no
/// derivative" (both fall back to the pixel) without a branch per case. Rays that could not be
/// undistorted are NaN and make the normal NaN, which the final length test rejects.
#[inline(always)]
fn grid_normals<R: Fn(usize, usize) -> (Real, Real)>(
    depth: &DepthImage,
    options: &GridNormalOptions,
    out: &mut CloudBuffers,
    rows: std::ops::Range<usize>,
    ray: R,
) {
    let (w, h) = (depth.width as usize, depth.height as usize);
    let jump = options.max_depth_jump as f32;
    let d = &depth.data;
    let n = rows.len() * w;
    out.points.reserve(n);
    out.normals.reserve(n);
    out.index.reserve(n);
    let pt = |u: usize, v: usize, z: f32| {
        let (x, y) = ray(u, v);
        let z = z as Real;
        Vector3::new(x * z, y * z, z)
    };
    for v in rows {
        let row = v * w;
        for u in 0..w {
            let z = d[row + u];
            if z <= 0.0 {
                continue;
            }
            let lim = jump * z;
            let near = |zn: f32| zn > 0.0 && (zn - z).abs() <= lim;
            // Along the row.
            let zl = if u > 0 { d[row + u - 1] } else { 0.0 };
            let zr = if u + 1 < w { d[row + u + 1] } else { 0.0 };
            let (ul, zl) = if near(zl) { (u - 1, zl) } else { (u, z) };
            let (ur, zr) = if near(zr) { (u + 1, zr) } else { (u, z) };
            if ul == ur {
                continue;
            }
            // Along the column.
            let zu = if v > 0 { d[row - w + u] } else { 0.0 };
            let zd = if v + 1 < h { d[row + w + u] } else { 0.0 };
            let (vu, zu) = if near(zu) { (v - 1, zu) } else { (v, z) };
            let (vd, zd) = if near(zd) { (v + 1, zd) } else { (v, z) };
            if vu == vd {
                continue;
            }
            let p = pt(u, v, z);
            let du = pt(ur, v, zr) - pt(ul, v, zl);
            let dv = pt(u, vd, zd) - pt(u, vu, zu);
            // x right, y down, z forward: dv × du points towards the camera.
            let n = dv.cross(&du);
            let len2 = n.norm_squared();
            if !(len2 > 0.0) || !p.x.is_finite() {
                continue;
            }
            // One division for the three components; flip towards the camera if needed.
            let inv = 1.0 / len2.sqrt();
            let n = if n.dot(&p) > 0.0 { n * -inv } else { n * inv };
            out.points.push(Point3::from(p));
            out.normals.push(n);
            out.index.push((row + u) as u32);
        }
    }
}

/// Reusable output buffers of [`DepthImage::to_oriented_cloud_into`].
#[derive(Debug, Clone, Default)]
pub struct CloudBuffers {
    /// Points, camera frame, metres.
    pub points: Vec<Point3>,
    /// Unit normals facing the camera.
    pub normals: Vec<Vector3>,
    /// Pixel of each point, `v * width + u`.
    pub index: Vec<u32>,
    /// Width of the image the pixels index.
    pub width: u32,
    /// Height of the image the pixels index.
    pub height: u32,
}

impl CloudBuffers {
    /// Moves the buffers out as an oriented, organised cloud (leaving them empty).
    pub fn take(&mut self) -> OrientedCloud {
        let grid = PixelGrid { width: self.width, height: self.height, index: std::mem::take(&mut self.index) };
        OrientedCloud::from_parts_unchecked(
            std::mem::take(&mut self.points),
            std::mem::take(&mut self.normals),
            Some(grid),
        )
    }
}

/// Options of normal estimation from the pixel grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridNormalOptions {
    /// A neighbour whose depth differs from the pixel's by more than this fraction of the
    /// pixel's depth lies across a depth edge and is not used. Default 0.02 (2 cm at 1 m,
    /// about a 87° slope at 1 mm pixel spacing).
    pub max_depth_jump: Real,
}

impl Default for GridNormalOptions {
    fn default() -> Self {
        Self { max_depth_jump: 0.02 }
    }
}

impl GridNormalOptions {
    /// Checks the options.
    ///
    /// # Errors
    /// [`CoreError::InvalidParameter`] for a non-finite or non-positive jump.
    pub fn validate(&self) -> Result<()> {
        if !(self.max_depth_jump.is_finite() && self.max_depth_jump > 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "max_depth_jump",
                value: self.max_depth_jump,
                reason: "must be finite and > 0",
            });
        }
        Ok(())
    }
}

/// The ideal normalised ray `(x/z, y/z)` of every pixel of a camera.
#[derive(Debug, Clone, PartialEq)]
pub struct RayTable {
    width: u32,
    height: u32,
    rays: Rays,
}

#[derive(Debug, Clone, PartialEq)]
enum Rays {
    /// Pinhole: x depends on the column only, y on the row only.
    Separable { xs: Vec<Real>, ys: Vec<Real> },
    /// With distortion: one ray per pixel; NaN where undistortion failed.
    PerPixel(Vec<[Real; 2]>),
}

impl RayTable {
    /// The rays of a camera's pixels.
    pub fn new(camera: &CameraIntrinsics) -> Self {
        let (w, h) = (camera.width, camera.height);
        let rays = match camera.distortion {
            None => Rays::Separable {
                xs: (0..w).map(|u| (u as Real - camera.cx) / camera.fx).collect(),
                ys: (0..h).map(|v| (v as Real - camera.cy) / camera.fy).collect(),
            },
            Some(_) => {
                let mut rays = Vec::with_capacity(w as usize * h as usize);
                for v in 0..h {
                    for u in 0..w {
                        let r = camera.pixel_to_normalized(&Point2::new(u as Real, v as Real));
                        rays.push(r.map_or([Real::NAN; 2], |r| [r.x, r.y]));
                    }
                }
                Rays::PerPixel(rays)
            }
        };
        Self { width: w, height: h, rays }
    }

    /// The normalised ray of pixel `(u, v)`; `None` where the lens model cannot be inverted.
    #[inline]
    pub fn ray(&self, u: u32, v: u32) -> Option<[Real; 2]> {
        match &self.rays {
            Rays::Separable { xs, ys } => Some([xs[u as usize], ys[v as usize]]),
            Rays::PerPixel(r) => {
                let r = r[(v * self.width + u) as usize];
                r[0].is_finite().then_some(r)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::BrownConrady;

    fn cam(w: u32, h: u32) -> CameraIntrinsics {
        CameraIntrinsics::new(500.0, 500.0, (w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0, w, h).unwrap()
    }

    #[test]
    fn an_organised_cloud_gives_back_its_camera_and_depth() {
        let c = CameraIntrinsics::new(612.5, 608.0, 161.3, 118.7, 320, 240).unwrap();
        let mut depth = plane_depth(&c, Vector3::new(0.2, -0.1, 1.0).normalize(), 0.8);
        depth.data[5] = 0.0; // a hole stays a hole
        let cloud = depth.to_cloud(&RayTable::new(&c)).unwrap();
        let (back, cam) = depth_from_organised(&cloud, 0.1).expect("a pinhole grid");
        assert!((cam.fx - c.fx).abs() < 1e-6 && (cam.fy - c.fy).abs() < 1e-6);
        assert!((cam.cx - c.cx).abs() < 1e-6 && (cam.cy - c.cy).abs() < 1e-6);
        assert_eq!(back, depth);
        // Points moved off their pixels are no grid: refused rather than misread.
        let (mut pts, _, grid) = cloud.clone().into_parts();
        for p in pts.iter_mut().step_by(2) {
            p.x += 0.01;
        }
        let g = grid.unwrap();
        let moved = PointCloud::new(pts).with_pixels(g.width, g.height, g.index).unwrap();
        assert!(depth_from_organised(&moved, 0.5).is_none());
        assert!(depth_from_organised(&PointCloud::new(cloud.points().to_vec()), 0.5).is_none(), "no pixels");
        // Projecting the points (in any order) through the camera gives the image back.
        let mut shuffled = cloud.points().to_vec();
        shuffled.reverse();
        let projected = DepthImage::from_points(&c, &shuffled);
        assert_eq!(projected.valid_count(), depth.valid_count());
        assert!(projected.data().iter().zip(depth.data()).all(|(a, b)| (a - b).abs() < 1e-6));
    }

    /// Depth of the plane n·p = d seen through each pixel.
    fn plane_depth(c: &CameraIntrinsics, n: Vector3, d: f64) -> DepthImage {
        let rays = RayTable::new(c);
        let mut img = DepthImage::empty(c.width, c.height);
        for v in 0..c.height {
            for u in 0..c.width {
                let r = rays.ray(u, v).unwrap();
                let dir = Vector3::new(r[0], r[1], 1.0);
                img.set(u, v, d / n.dot(&dir)).unwrap();
            }
        }
        img
    }

    #[test]
    fn rejects_bad_data() {
        assert!(DepthImage::new(2, 2, vec![0.0; 3]).is_err());
        assert!(DepthImage::new(2, 1, vec![1.0, f32::NAN]).is_err());
        assert!(DepthImage::new(2, 1, vec![1.0, -0.5]).is_err());
        assert!(DepthImage::new(0, 1, vec![]).is_err());
        let img = DepthImage::new(2, 1, vec![0.0, 1.5]).unwrap();
        assert_eq!(img.valid_count(), 1);
        assert_eq!(img.range(), Some((1.5, 1.5)));
        assert_eq!(img.get(0, 0), None);
        assert_eq!(img.get(5, 0), None);
    }

    #[test]
    fn tilted_plane_gives_its_normal_everywhere() {
        let c = cam(64, 48);
        let n = Vector3::new(0.2, -0.3, -1.0).normalize();
        let img = plane_depth(&c, n, -0.8);
        let cloud = img.to_oriented_cloud(&RayTable::new(&c), &GridNormalOptions::default()).unwrap();
        assert_eq!(cloud.len(), 64 * 48);
        for (p, m) in cloud.points().iter().zip(cloud.normals()) {
            // points lie on the plane to f32 precision of the stored depth
            assert!((n.dot(&p.coords) + 0.8).abs() < 1e-6);
            // f32 depths (6e-8 relative) over a 2-pixel baseline: ~3e-5 rad of normal noise.
            assert!((m - n).norm() < 1e-4, "{m} vs {n}");
        }
        let grid = cloud.grid().unwrap();
        assert_eq!(grid.pixel(65), (1, 1));
    }

    #[test]
    fn bands_of_rows_joined_are_the_whole_image() {
        // A tilted plane with a step and holes: band borders cut through edges and holes.
        let c = cam(40, 30);
        let mut img = plane_depth(&c, Vector3::new(0.1, 0.3, -1.0).normalize(), -0.9);
        for v in 0..30 {
            for u in 0..40 {
                if u > 25 {
                    let z = img.get(u, v).unwrap();
                    img.set(u, v, z + 0.2).unwrap();
                }
                if (u * 7 + v * 3) % 11 == 0 {
                    img.set(u, v, 0.0).unwrap();
                }
            }
        }
        let (rays, o) = (RayTable::new(&c), GridNormalOptions::default());
        let whole = img.to_oriented_cloud(&rays, &o).unwrap();
        let mut joined = CloudBuffers::default();
        for rows in [0..7, 7..8, 8..20, 20..30] {
            img.to_oriented_cloud_rows_into(&rays, &o, rows, &mut joined).unwrap();
        }
        let joined = joined.take();
        assert_eq!(joined.points(), whole.points());
        assert_eq!(joined.normals(), whole.normals());
        assert_eq!(joined.grid().unwrap().index, whole.grid().unwrap().index);
        assert!(img.to_oriented_cloud_rows_into(&rays, &o, 20..31, &mut CloudBuffers::default()).is_err());
    }

    #[test]
    fn depth_edges_do_not_bend_normals() {
        // Two fronto-parallel planes, a step of 0.5 m between columns 31 and 32.
        let c = cam(64, 8);
        let data: Vec<f32> = (0..8 * 64).map(|i| if i % 64 < 32 { 1.0 } else { 1.5 }).collect();
        let img = DepthImage::new(64, 8, data).unwrap();
        let cloud = img.to_oriented_cloud(&RayTable::new(&c), &GridNormalOptions::default()).unwrap();
        for m in cloud.normals() {
            assert!((m - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-6);
        }
        // An isolated pixel has no neighbours and so no normal.
        let mut img = DepthImage::empty(64, 8);
        img.set(10, 4, 1.0).unwrap();
        let rays = RayTable::new(&c);
        assert!(img.to_oriented_cloud(&rays, &GridNormalOptions::default()).unwrap().is_empty());
        assert_eq!(img.to_cloud(&rays).unwrap().len(), 1);
    }

    #[test]
    fn distorted_rays_match_unproject() {
        let c = cam(40, 30).with_distortion(Some(BrownConrady { k1: -0.2, k2: 0.05, ..Default::default() }));
        let rays = RayTable::new(&c);
        let p = c.unproject(&Point2::new(3.0, 7.0), 2.0).unwrap();
        let r = rays.ray(3, 7).unwrap();
        assert!((r[0] * 2.0 - p.x).abs() < 1e-15 && (r[1] * 2.0 - p.y).abs() < 1e-15);
        assert!(DepthImage::empty(41, 30).to_cloud(&rays).is_err());
    }
}
