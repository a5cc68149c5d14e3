//! The scan: what the sensor saw, prepared for matching.
//!
//! A scan keeps three views of the same data:
//! - the **dense** points (every valid pixel, or every point of an unorganised cloud) — they
//!   mark the contact grid that scores hypotheses, so a model point on the true surface always
//!   finds scan data in its cell;
//! - the **thinned** points, one per voxel of the model's sample spacing (mean position, mean
//!   normal: averaging also cuts sensor noise) — the dipoles are drawn from them and ICP
//!   matches against them;
//! - the **background**: points of the bin (floor, walls) and outside it, removed from
//!   matching with the calibrated bin pose (section III of the paper: a plastic bin scans
//!   better than metal parts, and matches into it would score high) but kept for collision
//!   checks.
//!
//! Normals come from the pixel grid when the scan is organised (central differences of
//! neighbouring pixels, see `binpick_core::DepthImage::to_oriented_cloud`), and from the
//! principal axes of the `knn` nearest thinned neighbours otherwise, turned towards the
//! sensor at the origin.

use binpick_core::{
    CalibratedBin, CameraIntrinsics, CloudBuffers, DepthImage, GridNormalOptions, Matrix3, Point3, PointCloud,
    RayTable, Real, Vector3,
};
use kiddo::SquaredEuclidean;
use rayon::prelude::*;

use crate::error::{LocateError, Result};
use crate::model::tree_of;
use crate::voxel::thin_mean;

/// A plane found in a scan.
#[derive(Debug, Clone, Copy)]
struct Plane {
    /// Unit normal, towards the sensor.
    normal: Vector3,
    /// `n·p + offset = 0` on the plane.
    offset: Real,
    /// Its reach along its longest direction (√12 σ), metres.
    extent: Real,
}

/// The least-squares plane of points: the smallest principal axis of their scatter, turned
/// towards the sensor at the origin.
pub(crate) struct PlaneFit {
    /// Unit normal, towards the sensor.
    pub normal: Vector3,
    /// `normal · p + offset = 0` on the plane.
    pub offset: Real,
    /// The scatter's largest variance (per point), m².
    pub largest_variance: Real,
}

/// Fits [`PlaneFit`] to points; `None` for fewer than three.
pub(crate) fn fit_plane(points: &[Point3]) -> Option<PlaneFit> {
    if points.len() < 3 {
        return None;
    }
    let c = points.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / points.len() as Real;
    let mut cov = Matrix3::zeros();
    for p in points {
        let e = p.coords - c;
        cov += e * e.transpose();
    }
    cov /= points.len() as Real;
    let eig = cov.symmetric_eigen();
    let (imin, _) = eig.eigenvalues.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
    let mut normal: Vector3 = eig.eigenvectors.column(imin).into();
    if normal.dot(&c) > 0.0 {
        normal = -normal;
    }
    let largest_variance = eig.eigenvalues.iter().copied().fold(0.0, Real::max);
    Some(PlaneFit { normal, offset: -normal.dot(&c), largest_variance })
}

/// A scan prepared for matching (see the module docs).
#[derive(Debug, Clone)]
pub struct Scan {
    pub(crate) dense: Vec<Point3>,
    pub(crate) points: Vec<Point3>,
    pub(crate) normals: Vec<Vector3>,
    pub(crate) background: Vec<Point3>,
    pub(crate) depth: Option<(DepthImage, CameraIntrinsics)>,
    pub(crate) edges: Option<crate::edges::EdgeDistance>,
    pub(crate) spacing: Real,
    /// Typical distance between neighbouring dense points, metres.
    pub(crate) dense_spacing: Real,
    /// Points on depth edges (near side), thinned to the spacing: the tripole search's data.
    pub(crate) edge_points: Vec<Point3>,
    /// The depth step of a depth edge, metres (NaN without a depth image).
    pub(crate) edge_jump: Real,
    /// The depth noise measured on the depth image (σ, metres; NaN without one).
    pub(crate) noise: Real,
}

/// Rows of a depth image per band of [`Scan::from_depth`]'s parallel conversion (fixed, so
/// that the voxel sums add up in the same order on any number of threads).
const BAND_ROWS: usize = 48;

/// One band's points of [`Scan::from_depth`].
struct Band {
    dense: Vec<Point3>,
    background: Vec<Point3>,
    thin: crate::voxel::MeanThinning,
}

/// What a scan is prepared for: the part's sample spacing (the thinning voxel) and its wall
/// thickness (below which the depth step of an edge must lie, [`crate::edges::edge_jump`]).
/// `From<&Model>` takes both from the model; `From<Real>` is a spacing alone, for a part of
/// walls at least three spacings thick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScanScale {
    /// Thinning voxel, metres: the model's sample spacing.
    pub spacing: Real,
    /// The part's wall thickness, metres ([`Model::wall`](crate::Model::wall)).
    pub wall: Real,
}

impl From<Real> for ScanScale {
    fn from(spacing: Real) -> Self {
        ScanScale { spacing, wall: 3.0 * spacing }
    }
}

impl From<&crate::Model> for ScanScale {
    fn from(model: &crate::Model) -> Self {
        ScanScale { spacing: model.spacing(), wall: model.wall() }
    }
}

impl ScanScale {
    fn check(&self) -> Result<()> {
        // The sample spacings of parts from 1 mm to 3 m across (crate::model::PART_SIZE).
        if !(self.spacing.is_finite() && (1e-5..=0.5).contains(&self.spacing)) {
            return Err(LocateError::param("spacing", self.spacing, "must be in [10 µm, 50 cm]"));
        }
        if !(self.wall.is_finite() && self.wall > 0.0) {
            return Err(LocateError::param("wall", self.wall, "must be positive"));
        }
        Ok(())
    }
}

/// Depth edges of `depth` for a part of `scale`, with the step they were found at and the
/// noise that set it.
fn depth_edges(depth: &DepthImage, scale: &ScanScale) -> (crate::edges::EdgeDistance, Real, Real) {
    let noise = crate::edges::DepthNoise::of(depth);
    let jump = crate::edges::edge_jump(&noise, scale.spacing, scale.wall);
    (crate::edges::EdgeDistance::new(depth, jump), jump, noise.sigma)
}

impl Scan {
    /// A scan from an organised depth image: normals from the pixel grid, bin points (when a
    /// bin is given) moved to the background, the rest thinned to the part's spacing; depth
    /// edges where the depth steps by more than [`crate::edges::edge_jump`] of the part's
    /// wall and the noise measured on the image. `scale` is the model (`&model`) or a spacing
    /// alone ([`ScanScale`]).
    ///
    /// # Errors
    /// A bad spacing or wall, a bad camera, a camera that does not fit the image.
    pub fn from_depth(
        depth: &DepthImage,
        camera: &CameraIntrinsics,
        bin: Option<&CalibratedBin>,
        scale: impl Into<ScanScale>,
    ) -> Result<Scan> {
        let scale = scale.into();
        scale.check()?;
        let spacing = scale.spacing;
        if let Some(b) = bin {
            b.validate()?;
        }
        let rays = RayTable::new(camera);
        let test = bin.map(CalibratedBin::background);
        // Bands of rows in parallel, joined in order (the same points on any number of
        // threads), beside the depth edges: per band, the oriented points, then background or
        // matching point, the matching points feeding the band's voxel means.
        let band = |rows: std::ops::Range<usize>| -> Result<Band> {
            let mut buf = CloudBuffers::default();
            depth.to_oriented_cloud_rows_into(&rays, &GridNormalOptions::default(), rows, &mut buf)?;
            let mut b = Band {
                dense: Vec::with_capacity(buf.points.len()),
                background: Vec::new(),
                thin: crate::voxel::MeanThinning::new(spacing),
            };
            for (p, n) in buf.points.iter().zip(&buf.normals) {
                if test.as_ref().is_some_and(|t| t.contains(p)) {
                    b.background.push(*p);
                } else {
                    b.dense.push(*p);
                    b.thin.add(p, n);
                }
            }
            Ok(b)
        };
        let h = depth.height() as usize;
        let (bands, edges) = rayon::join(
            || {
                (0..h.div_ceil(BAND_ROWS))
                    .into_par_iter()
                    .map(|k| band(k * BAND_ROWS..((k + 1) * BAND_ROWS).min(h)))
                    .collect::<Result<Vec<Band>>>()
            },
            // Depth edges: jumps well above the noise and below the part's wall.
            || depth_edges(depth, &scale),
        );
        let (edges, edge_jump, noise) = edges;
        let bands = bands?;
        let (mut dense, mut background) = (Vec::with_capacity(bands.iter().map(|b| b.dense.len()).sum()), Vec::new());
        let mut thin = crate::voxel::MeanThinning::new(spacing);
        for b in bands {
            dense.extend_from_slice(&b.dense);
            background.extend_from_slice(&b.background);
            thin.append(b.thin);
        }
        let (points, normals, _) = thin.finish();
        let edges = Some(edges);
        // A pixel's footprint at the median depth.
        let dense_spacing = median_depth(&dense).map_or(0.0, |z| z / camera.fx.min(camera.fy));
        let edge_points = edge_points_of(depth, camera, edges.as_ref(), bin, spacing);
        Ok(Scan {
            edge_points,
            dense,
            points,
            normals,
            background,
            depth: Some((depth.clone(), *camera)),
            edges,
            spacing,
            dense_spacing,
            edge_jump,
            noise,
        })
    }

    /// A scan from an unorganised cloud with the sensor at the origin: its normals when it has
    /// them, else principal axes of the `knn` nearest thinned neighbours; depth edges as in
    /// [`Scan::from_depth`], on the cloud's z-buffer.
    ///
    /// # Errors
    /// A bad spacing, wall or `knn`, non-finite points.
    pub fn from_cloud(
        cloud: &PointCloud,
        bin: Option<&CalibratedBin>,
        scale: impl Into<ScanScale>,
        knn: usize,
    ) -> Result<Scan> {
        let scale = scale.into();
        scale.check()?;
        let spacing = scale.spacing;
        if !(3..=200).contains(&knn) {
            return Err(LocateError::param("knn", knn as f64, "must be in 3..=200"));
        }
        if let Some(b) = bin {
            b.validate()?;
        }
        if cloud.points().iter().any(|p| !p.coords.iter().all(|v| v.is_finite())) {
            return Err(LocateError::NonFinite { what: "scan point" });
        }
        let (mut dense, mut dn, mut background) = (Vec::new(), Vec::new(), Vec::new());
        split_background(cloud.points(), cloud.normals(), bin, &mut dense, &mut dn, &mut background);
        let (points, normals) = if cloud.normals().is_some() {
            let (p, n, _) = thin_mean(&dense, &dn, spacing);
            (p, n)
        } else {
            // Thin positions first (normals are placeholders), then fit normals on the thinned set.
            let ones = vec![Vector3::z(); dense.len()];
            let (p, _, _) = thin_mean(&dense, &ones, spacing);
            let n = pca_normals(&p, knn);
            let keep: Vec<usize> = (0..p.len()).filter(|&i| n[i].is_some()).collect();
            (keep.iter().map(|&i| p[i]).collect(), keep.iter().filter_map(|&i| n[i]).collect())
        };
        // A single-view cloud is a depth image in disguise: its z-buffer, seen from the
        // sensor at the origin, gives the free-space and depth-edge checks.
        let depth = virtual_depth(cloud.points(), spacing);
        let found = depth.as_ref().map(|(d, _)| depth_edges(d, &scale));
        let (edge_jump, noise) = found.as_ref().map_or((Real::NAN, Real::NAN), |f| (f.1, f.2));
        let edges = found.map(|f| f.0);
        let dense_spacing = nearest_spacing(&dense);
        let edge_points = match &depth {
            Some((d, cam)) => edge_points_of(d, cam, edges.as_ref(), bin, spacing),
            None => Vec::new(),
        };
        Ok(Scan {
            dense,
            points,
            normals,
            background,
            depth,
            edges,
            spacing,
            dense_spacing,
            edge_points,
            edge_jump,
            noise,
        })
    }

    /// Moves the largest plane of the scan (a floor, a table, a bin's bottom when no bin pose
    /// is calibrated) to the background, when it holds at least `min_fraction` of the
    /// matching points: RANSAC over the thinned points (seeded, 300 trials), a least-squares
    /// refit on its inliers, then every point within `tolerance` of it leaves the matching set.
    /// Returns the plane's unit normal and offset (`n·p + d = 0`) when one was removed.
    pub fn remove_dominant_plane(&mut self, tolerance: Real, min_fraction: Real, seed: u64) -> Option<(Vector3, Real)> {
        let plane = self.dominant_plane(tolerance, min_fraction, seed)?;
        self.remove_plane(&plane, tolerance);
        Some((plane.normal, plane.offset))
    }

    /// Moves the scan's support surface — the floor or table the parts lie on — to the
    /// background, when it is one: the largest plane ([`Scan::remove_dominant_plane`]'s
    /// search, at least a tenth of the points within the tolerance) that reaches wider than
    /// 1.5 part diameters (no face of the part is that large) and has next to nothing behind
    /// it within its footprint (at most 2 % of the points lie farther from the sensor than the
    /// plane and within the rectangle its points span: seen from the sensor, a support hides
    /// what is under it, whereas the tops of a layer of parts show the floor between them; the
    /// table around a bin's floor lies behind the floor but beyond its edge). The tolerance is a third of the sample spacing, at
    /// least 2 mm, or three times the sensor noise measured on the plane where that is more.
    /// Returns the plane when one was removed.
    pub fn remove_support_plane(&mut self, diameter: Real, seed: u64) -> Option<(Vector3, Real)> {
        self.remove_support_plane_with(diameter, seed, 0.1)
    }

    /// The supports of a scene without a bin model, one after another: the floor, the table
    /// around the bin, the bin's walls — each a [`Scan::remove_support_plane`] (a plane wider
    /// than 1.5 part diameters with nothing behind it in its footprint) holding at least 3 % of
    /// the remaining points; at most `max` of them. Returns how many were removed.
    pub fn remove_support_planes(&mut self, diameter: Real, seed: u64, max: usize) -> usize {
        let mut n = 0;
        while n < max {
            let fraction = if n == 0 { 0.1 } else { 0.03 };
            if self.remove_support_plane_with(diameter, seed.wrapping_add(n as u64), fraction).is_none() {
                break;
            }
            n += 1;
        }
        n
    }

    fn remove_support_plane_with(&mut self, diameter: Real, seed: u64, fraction: Real) -> Option<(Vector3, Real)> {
        let mut tol = (self.spacing / 3.0).max(0.002);
        let mut plane = self.dominant_plane(tol, fraction, seed)?;
        let noise = self.noise_about(&plane, 3.0 * tol);
        if 3.0 * noise > tol {
            tol = 3.0 * noise;
            plane = self.dominant_plane(tol, fraction, seed)?;
        }
        // Points behind the plane within its own footprint: a support hides everything behind
        // it there. Behind it beyond its edges (the table around a bin's floor) is allowed.
        let inside = self.footprint(&plane, tol);
        let behind =
            self.points.iter().filter(|p| plane.normal.dot(&p.coords) + plane.offset < -tol && inside(p)).count();
        if plane.extent < 1.5 * diameter || behind as Real > 0.02 * self.points.len() as Real {
            return None;
        }
        self.remove_plane(&plane, tol);
        Some((plane.normal, plane.offset))
    }

    /// The largest plane of the thinned points (see [`Scan::remove_dominant_plane`]), its
    /// normal turned towards the sensor; `None` when it holds fewer than `min_fraction`.
    fn dominant_plane(&self, tolerance: Real, min_fraction: Real, seed: u64) -> Option<Plane> {
        use rand::{RngExt, SeedableRng};
        let n = self.points.len();
        if n < 30 || !(tolerance > 0.0) {
            return None;
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x91a4e);
        let count =
            |nrm: &Vector3, d: Real| self.points.iter().filter(|p| (nrm.dot(&p.coords) + d).abs() <= tolerance).count();
        let mut best: Option<(Vector3, Real, usize)> = None;
        for _ in 0..300 {
            let (a, b, c) = (rng.random_range(0..n), rng.random_range(0..n), rng.random_range(0..n));
            let (pa, pb, pc) = (self.points[a], self.points[b], self.points[c]);
            let Some(nrm) = (pb - pa).cross(&(pc - pa)).try_normalize(1e-12) else { continue };
            let d = -nrm.dot(&pa.coords);
            let k = count(&nrm, d);
            if best.is_none_or(|b| k > b.2) {
                best = Some((nrm, d, k));
            }
        }
        let (nrm, d, k) = best?;
        if (k as Real) < min_fraction * n as Real {
            return None;
        }
        // Refit: the smallest principal axis of the inliers.
        let inl: Vec<Point3> =
            self.points.iter().filter(|p| (nrm.dot(&p.coords) + d).abs() <= tolerance).copied().collect();
        let fit = fit_plane(&inl)?;
        Some(Plane {
            normal: fit.normal,
            offset: fit.offset,
            // A uniformly covered strip of length L has σ = L / √12 along it.
            extent: (12.0 * fit.largest_variance).sqrt(),
        })
    }

    /// Whether a point's projection onto the plane falls within the rectangle its inliers (of
    /// the thinned points, within `tol`) span along their two principal directions.
    fn footprint(&self, plane: &Plane, tol: Real) -> impl Fn(&Point3) -> bool + use<> {
        let n = plane.normal;
        let inl: Vec<Point3> =
            self.points.iter().filter(|p| (n.dot(&p.coords) + plane.offset).abs() <= tol).copied().collect();
        let c = inl.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / inl.len().max(1) as Real;
        let mut cov = Matrix3::zeros();
        for p in &inl {
            let e = p.coords - c;
            let e = e - n * n.dot(&e);
            cov += e * e.transpose();
        }
        let eig = cov.symmetric_eigen();
        let mut idx = [0usize, 1, 2];
        idx.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let axes: [Vector3; 2] = [eig.eigenvectors.column(idx[0]).into(), eig.eigenvectors.column(idx[1]).into()];
        let mut lo = [Real::INFINITY; 2];
        let mut hi = [Real::NEG_INFINITY; 2];
        for p in &inl {
            for k in 0..2 {
                let t = axes[k].dot(&(p.coords - c));
                lo[k] = lo[k].min(t);
                hi[k] = hi[k].max(t);
            }
        }
        move |p: &Point3| (0..2).all(|k| (lo[k]..=hi[k]).contains(&axes[k].dot(&(p.coords - c))))
    }

    /// The sensor noise seen on a plane: 1.4826 × the median distance from it of the dense
    /// points (every 7th) within `window` (the robust σ of a Gaussian).
    fn noise_about(&self, plane: &Plane, window: Real) -> Real {
        let mut d: Vec<Real> = self
            .dense
            .iter()
            .step_by(7)
            .map(|p| (plane.normal.dot(&p.coords) + plane.offset).abs())
            .filter(|&d| d <= window)
            .collect();
        if d.is_empty() {
            return 0.0;
        }
        let mid = d.len() / 2;
        let (_, m, _) = d.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
        1.4826 * *m
    }

    fn remove_plane(&mut self, plane: &Plane, tolerance: Real) {
        let (nrm, d) = (plane.normal, plane.offset);
        let on = |p: &Point3| (nrm.dot(&p.coords) + d).abs() <= tolerance;
        let (bg, dense): (Vec<Point3>, Vec<Point3>) = self.dense.iter().partition(|p| on(p));
        self.background.extend(bg);
        self.dense = dense;
        self.edge_points.retain(|p| !on(p));
        let keep: Vec<usize> = (0..self.points.len()).filter(|&i| !on(&self.points[i])).collect();
        self.points = keep.iter().map(|&i| self.points[i]).collect();
        self.normals = keep.iter().map(|&i| self.normals[i]).collect();
    }

    /// The depth-edge points (tripole mode's data), camera frame.
    pub fn edge_points(&self) -> &[Point3] {
        &self.edge_points
    }

    /// The thinned matching points, camera frame.
    pub fn points(&self) -> &[Point3] {
        &self.points
    }

    /// Their unit normals, facing the sensor.
    pub fn normals(&self) -> &[Vector3] {
        &self.normals
    }

    /// The points removed as bin or outside it (for collision checks).
    pub fn background(&self) -> &[Point3] {
        &self.background
    }

    /// Number of dense matching points.
    pub fn dense_len(&self) -> usize {
        self.dense.len()
    }

    /// The thinning spacing, metres.
    pub fn spacing(&self) -> Real {
        self.spacing
    }

    /// The depth step that made a depth edge, metres ([`crate::edges::edge_jump`]; NaN for
    /// a cloud that gave no depth image).
    pub fn edge_jump(&self) -> Real {
        self.edge_jump
    }

    /// The depth noise measured on the scan's depth image (σ, metres,
    /// [`crate::edges::DepthNoise`]; NaN for a cloud that gave no depth image).
    pub fn depth_noise(&self) -> Real {
        self.noise
    }
}

fn median_depth(points: &[Point3]) -> Option<Real> {
    if points.is_empty() {
        return None;
    }
    let step = (points.len() / 1000).max(1);
    let mut z: Vec<Real> = points.iter().step_by(step).map(|p| p.z).collect();
    let mid = z.len() / 2;
    Some(*z.select_nth_unstable_by(mid, |a, b| a.total_cmp(b)).1)
}

/// The median distance from a point to its nearest neighbour, over up to 1000 points.
fn nearest_spacing(points: &[Point3]) -> Real {
    if points.len() < 2 {
        return 0.0;
    }
    let tree = tree_of(points);
    let step = (points.len() / 1000).max(1);
    let mut d: Vec<Real> = points
        .iter()
        .step_by(step)
        .filter_map(|p| {
            let nn = tree.nearest_n::<SquaredEuclidean>(&[p.x, p.y, p.z], std::num::NonZero::new(2)?);
            nn.get(1).map(|n| n.distance.sqrt())
        })
        .collect();
    if d.is_empty() {
        return 0.0;
    }
    let mid = d.len() / 2;
    *d.select_nth_unstable_by(mid, |a, b| a.total_cmp(b)).1
}

/// The depth-edge pixels (near side) as camera-frame points, bin points left out, thinned to
/// `spacing`.
fn edge_points_of(
    depth: &DepthImage,
    camera: &CameraIntrinsics,
    edges: Option<&crate::edges::EdgeDistance>,
    bin: Option<&CalibratedBin>,
    spacing: Real,
) -> Vec<Point3> {
    let Some(e) = edges else { return Vec::new() };
    let test = bin.map(CalibratedBin::background);
    let mut pts = Vec::new();
    for v in 0..depth.height() {
        for u in 0..depth.width() {
            if e.at(u as Real, v as Real) != 0.0 {
                continue;
            }
            let Some(z) = depth.get(u, v) else { continue };
            let Some(p) = camera.unproject(&binpick_core::Point2::new(u as Real, v as Real), z) else { continue };
            if !test.as_ref().is_some_and(|t| t.contains(&p)) {
                pts.push(p);
            }
        }
    }
    crate::voxel::thin_nearest(&pts, spacing).into_iter().map(|i| pts[i]).collect()
}

/// Most pixels of a virtual depth image.
const MAX_VIRTUAL_PIXELS: usize = 4_000_000;

/// The z-buffer of a cloud seen from the origin along +z by a pinhole camera whose pixels
/// are `spacing` wide at the median depth; `None` when too few points lie in front of the
/// origin or they span more than ~150° of view.
fn virtual_depth(points: &[Point3], spacing: Real) -> Option<(DepthImage, CameraIntrinsics)> {
    let front: Vec<&Point3> = points.iter().filter(|p| p.z > 1e-6).collect();
    if front.len() < 100 {
        return None;
    }
    let (mut u0, mut u1, mut v0, mut v1) = (Real::INFINITY, Real::NEG_INFINITY, Real::INFINITY, Real::NEG_INFINITY);
    for p in &front {
        let (u, v) = (p.x / p.z, p.y / p.z);
        u0 = u0.min(u);
        u1 = u1.max(u);
        v0 = v0.min(v);
        v1 = v1.max(v);
    }
    if !(u1 - u0 < 8.0 && v1 - v0 < 8.0) {
        return None;
    }
    let mut zs: Vec<Real> = front.iter().map(|p| p.z).collect();
    let mid = zs.len() / 2;
    let z_med = *zs.select_nth_unstable_by(mid, |a, b| a.total_cmp(b)).1;
    let mut f = z_med / spacing;
    let dims = |f: Real| (((u1 - u0) * f).ceil() as usize + 1, ((v1 - v0) * f).ceil() as usize + 1);
    while dims(f).0 * dims(f).1 > MAX_VIRTUAL_PIXELS {
        f *= 0.8;
    }
    let (w, h) = dims(f);
    let camera = CameraIntrinsics::new(f, f, -u0 * f, -v0 * f, w as u32, h as u32).ok()?;
    let mut z = vec![0.0f32; w * h];
    for p in &front {
        let u = (f * p.x / p.z + camera.cx + 0.5) as usize;
        let v = (f * p.y / p.z + camera.cy + 0.5) as usize;
        if u < w && v < h {
            let cell = &mut z[v * w + u];
            if *cell == 0.0 || (p.z as f32) < *cell {
                *cell = p.z as f32;
            }
        }
    }
    Some((DepthImage::new(w as u32, h as u32, z).ok()?, camera))
}

fn split_background(
    points: &[Point3],
    normals: Option<&[Vector3]>,
    bin: Option<&CalibratedBin>,
    keep: &mut Vec<Point3>,
    keep_n: &mut Vec<Vector3>,
    background: &mut Vec<Point3>,
) {
    let test = bin.map(CalibratedBin::background);
    keep.reserve(points.len());
    for (i, p) in points.iter().enumerate() {
        if test.as_ref().is_some_and(|t| t.contains(p)) {
            background.push(*p);
        } else {
            keep.push(*p);
            if let Some(n) = normals {
                keep_n.push(n[i]);
            }
        }
    }
}

/// Normals by principal component analysis of each point's `k` nearest neighbours, turned
/// towards the origin; `None` where the neighbourhood is degenerate.
pub fn pca_normals(points: &[Point3], k: usize) -> Vec<Option<Vector3>> {
    use rayon::prelude::*;
    if points.len() < 3 {
        return vec![None; points.len()];
    }
    let tree = tree_of(points);
    let k = k.min(points.len());
    points
        .par_iter()
        .map(|p| {
            let nn = tree.nearest_n::<SquaredEuclidean>(&[p.x, p.y, p.z], std::num::NonZero::new(k)?);
            let c = nn.iter().fold(Vector3::zeros(), |a, n| a + points[n.item as usize].coords) / nn.len() as Real;
            let mut cov = Matrix3::zeros();
            for n in &nn {
                let d = points[n.item as usize].coords - c;
                cov += d * d.transpose();
            }
            let eig = cov.symmetric_eigen();
            let (imin, _) = eig.eigenvalues.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
            let mut n: Vector3 = eig.eigenvectors.column(imin).into();
            // Degenerate (a line or a point): the middle eigenvalue vanishes too.
            let mut ev: Vec<Real> = eig.eigenvalues.iter().copied().collect();
            ev.sort_by(|a, b| a.total_cmp(b));
            if !(ev[1] > 1e-18) {
                return None;
            }
            if n.dot(&p.coords) > 0.0 {
                n = -n;
            }
            n.try_normalize(1e-12)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pca_normals_of_a_plane_face_the_origin() {
        let pts: Vec<Point3> =
            (0..400).map(|i| Point3::new((i % 20) as Real * 0.002, (i / 20) as Real * 0.002, 0.8)).collect();
        let n = pca_normals(&pts, 10);
        assert!(n.iter().all(|n| n.is_some_and(|n| (n - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9)));
    }
}
