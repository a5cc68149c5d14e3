//! The calibrated bin from a depth scan of the empty bin: its floor and walls found as planes,
//! and from them `T_cam_bin` (origin at the centre of the floor's top face, z up towards the
//! sensor, x along the bin's length) with its inner length, width, wall height and slope — what
//! `bin.toml` holds.
//!
//! 1. The **floor** is the plane seen at the image's centre (the sensor looks into the bin): a
//!    RANSAC plane through the valid pixels nearest the centre, refitted by least squares.
//! 2. The **walls** are the largest planes among the rest that stand within 30° of the floor's
//!    normal's perpendicular and whose points rise from the floor, found one after another.
//!    A plane through the sensor is not a wall (the curtain of mixed pixels past a rim).
//! 3. Each side of the floor is where the floor's points end (their 99.95 % quantile outward):
//!    the floor reaches the foot of every wall, seen or not (many sensors return nothing from
//!    a wall seen at a grazing angle), and it holds far more points than a wall. The walls give
//!    the directions, the height and the slope. Opposite sides give a size at floor level and
//!    a centre line; the longer direction is x. The height is the 99th percentile of the wall
//!    points' height above the floor; the slope the walls' mean tilt from vertical, weighted by
//!    their points (upright when the walls seen hold under 2 % of the floor's points).
//!
//! Limits: the floor must be in view at the image's centre and reach the image nowhere (a
//! floor cut by the image's edge gives a size too small); a bin seen from far off its axis
//! hides the floor's foot behind the near walls.

use binpick_core::{
    CameraIntrinsics, DepthImage, Matrix3, Point3, Pose, RayTable, Real, Rotation3, UnitQuaternion, Vector3,
};
use rand::{RngExt, SeedableRng};

use crate::error::{LocateError, Result};

/// A bin found in a scan.
#[derive(Debug, Clone, PartialEq)]
pub struct BinCalibration {
    /// Inner length (x), width (y) at floor level and wall height, metres.
    pub size: [Real; 3],
    /// Outward slope of the walls from vertical, radians.
    pub wall_slope: Real,
    /// `T_cam_bin`.
    pub t_cam_bin: Pose,
    /// RMS distance of the floor's points from its plane, metres.
    pub floor_rms: Real,
    /// RMS distance of each wall's points from its plane, metres.
    pub wall_rms: Vec<Real>,
    /// Points on the floor and on each wall.
    pub points: (usize, Vec<usize>),
}

#[derive(Debug, Clone, Copy)]
struct Plane {
    n: Vector3,
    d: Real,
}

impl Plane {
    fn dist(&self, p: &Point3) -> Real {
        self.n.dot(&p.coords) + self.d
    }
}

/// The least-squares plane of points ([`crate::scan::fit_plane`]).
fn fit(points: &[Point3]) -> Option<Plane> {
    crate::scan::fit_plane(points).map(|f| Plane { n: f.normal, d: f.offset })
}

/// RANSAC: the plane with the most points within `tol` among those `accept` allows. Each
/// hypothesis is a random point and two of its 40 nearest neighbours: a wall seen at a grazing
/// angle holds few of the points, and three points drawn from all of them would rarely lie on it.
fn ransac(points: &[Point3], tol: Real, iters: usize, seed: u64, accept: impl Fn(&Vector3) -> bool) -> Option<Plane> {
    use kiddo::SquaredEuclidean;
    let n = points.len();
    if n < 3 {
        return None;
    }
    let tree = crate::model::tree_of(points);
    let k = std::num::NonZero::new(40.min(n))?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut best: Option<(Plane, usize)> = None;
    for _ in 0..iters {
        let a = points[rng.random_range(0..n)];
        let nn = tree.nearest_n::<SquaredEuclidean>(&[a.x, a.y, a.z], k);
        if nn.len() < 3 {
            continue;
        }
        let b = points[nn[rng.random_range(1..nn.len())].item as usize];
        let c = points[nn[rng.random_range(1..nn.len())].item as usize];
        let Some(nrm) = (b - a).cross(&(c - a)).try_normalize(1e-12) else { continue };
        if !accept(&nrm) {
            continue;
        }
        let pl = Plane { n: nrm, d: -nrm.dot(&a.coords) };
        let count = points.iter().filter(|p| pl.dist(p).abs() <= tol).count();
        if best.is_none_or(|(_, k)| count > k) {
            best = Some((pl, count));
        }
    }
    let (pl, _) = best?;
    // Refit on the inliers, twice.
    let mut pl = pl;
    for _ in 0..2 {
        let inl: Vec<Point3> = points.iter().filter(|p| pl.dist(p).abs() <= tol).copied().collect();
        pl = fit(&inl)?;
    }
    Some(pl)
}

fn rms(points: &[Point3], pl: &Plane, tol: Real) -> (Real, usize) {
    let d: Vec<Real> = points.iter().map(|p| pl.dist(p)).filter(|d| d.abs() <= tol).collect();
    ((d.iter().map(|x| x * x).sum::<Real>() / d.len().max(1) as Real).sqrt(), d.len())
}

/// Finds the bin in a depth scan of it empty (module docs). `size`, when given, is the bin's
/// inner length, width and height: then no wall need be seen, and the sizes are taken from it
/// rather than measured.
///
/// # Errors
/// [`LocateError::InvalidParameter`] for a scan with too few valid pixels;
/// [`LocateError::Model`] (with what is missing) when no floor is seen at the image's centre
/// or too few walls are found.
pub fn calibrate_bin(
    depth: &DepthImage,
    camera: &CameraIntrinsics,
    size: Option<[Real; 3]>,
    seed: u64,
) -> Result<BinCalibration> {
    let cloud = depth.to_cloud(&RayTable::new(camera))?;
    // At most ~400k points: every k-th pixel.
    let step = (cloud.len() / 400_000).max(1);
    let pts: Vec<Point3> = cloud.points().iter().step_by(step).copied().collect();
    if pts.len() < 1000 {
        return Err(LocateError::param("scan valid pixels", pts.len() as f64, "an empty-bin scan needs at least 1000"));
    }
    // Noise grows with depth; 3 mm at 1 m, scaled.
    let zmed = {
        let mut z: Vec<Real> = pts.iter().map(|p| p.z).collect();
        let m = z.len() / 2;
        *z.select_nth_unstable_by(m, |a, b| a.total_cmp(b)).1
    };
    let (floor, tol) = find_floor(&cloud, camera, &pts, (0.003 * zmed * zmed).max(0.0015), seed)?;
    let (floor_rms, floor_n) = rms(&pts, &floor, tol);
    let walls = find_walls(&pts, &floor, tol, zmed, seed);
    let up = floor.n; // towards the sensor
    let fc = {
        let inl: Vec<Point3> = pts.iter().filter(|p| floor.dist(p).abs() <= tol).copied().collect();
        inl.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / inl.len().max(1) as Real
    };
    // Each wall's horizontal inward direction (facing the floor's centroid) and tilt.
    let ws: Vec<(Vector3, Real)> = walls
        .iter()
        .filter_map(|pl| {
            let n = if pl.n.dot(&fc) + pl.d < 0.0 { -pl.n } else { pl.n };
            let h = n - up * n.dot(&up);
            let hn = h.norm();
            (hn > 1e-6).then(|| (h / hn, n.dot(&up).abs().asin()))
        })
        .collect();
    let (t_cam_bin, length, width) = footprint(&pts, &floor, tol, fc, &ws, size)?;
    // Height: how far the wall points rise above the floor.
    let mut heights: Vec<Real> =
        pts.iter().filter(|p| walls.iter().any(|w| w.dist(p).abs() <= tol)).map(|p| floor.dist(p)).collect();
    heights.sort_by(Real::total_cmp);
    let measured_h = heights.get(heights.len() * 99 / 100).copied().unwrap_or(0.0);
    let height = size.map_or(measured_h, |s| s[2]);
    let (wall_rms, wall_n): (Vec<Real>, Vec<usize>) = walls.iter().map(|w| rms(&pts, w, tol)).unzip();
    // The slope, weighted by the walls' points; walls with a few points seen at a grazing angle
    // (together under 2 % of the floor's) tell too little, and the walls are taken as upright.
    let total: usize = wall_n.iter().sum();
    let wall_slope = if ws.len() != walls.len() || (total as Real) < 0.02 * floor_n as Real {
        0.0
    } else {
        ws.iter().zip(&wall_n).map(|((_, tilt), &n)| tilt * n as Real).sum::<Real>() / total.max(1) as Real
    };
    Ok(BinCalibration {
        size: [length, width, height],
        wall_slope,
        t_cam_bin,
        floor_rms,
        wall_rms,
        points: (floor_n * step, wall_n.iter().map(|n| n * step).collect()),
    })
}

/// Step 1: the floor, and the tolerance from the sensor's noise measured on it (4 σ, at
/// least 1 mm, at most the first guess `tol`): loose enough for the noise, tight enough that
/// a wall's fit takes no floor.
fn find_floor(
    cloud: &binpick_core::PointCloud,
    camera: &CameraIntrinsics,
    pts: &[Point3],
    tol: Real,
    seed: u64,
) -> Result<(Plane, Real)> {
    let grid = cloud.grid().ok_or_else(|| LocateError::Model("the scan has no pixel grid".into()))?;
    // The plane through the pixels nearest the image's centre.
    let (cu, cv) = (camera.cx, camera.cy);
    let mut near: Vec<(Real, usize)> = (0..cloud.len())
        .map(|i| {
            let (u, v) = grid.pixel(i);
            ((u as Real - cu).powi(2) + (v as Real - cv).powi(2), i)
        })
        .collect();
    let k = near.len().min(4000);
    near.select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0));
    let centre_pts: Vec<Point3> = near[..k].iter().map(|&(_, i)| cloud.points()[i]).collect();
    let seed_plane = ransac(&centre_pts, tol, 200, seed, |_| true).ok_or_else(|| {
        LocateError::Model("no plane at the image's centre: is the sensor looking into the bin?".into())
    })?;
    let refit = |pl: &Plane, tol: Real| {
        let inl: Vec<Point3> = pts.iter().filter(|p| pl.dist(p).abs() <= tol).copied().collect();
        fit(&inl).ok_or_else(|| LocateError::Model("the floor has too few points".into()))
    };
    let floor = refit(&seed_plane, tol)?;
    let tol = {
        let mut d: Vec<Real> = pts.iter().map(|p| floor.dist(p).abs()).filter(|d| *d <= tol).collect();
        let m = d.len() / 2;
        let med = if d.is_empty() { 0.0 } else { *d.select_nth_unstable_by(m, |a, b| a.total_cmp(b)).1 };
        (4.0 * 1.4826 * med).clamp(0.001, tol)
    };
    Ok((refit(&floor, tol)?, tol))
}

/// Step 2: near-vertical planes whose points stand on the floor (above it, not below), the
/// largest first, at most four.
fn find_walls(pts: &[Point3], floor: &Plane, tol: Real, zmed: Real, seed: u64) -> Vec<Plane> {
    let up = floor.n;
    let mut rest: Vec<Point3> = pts.iter().filter(|p| floor.dist(p) > tol).copied().collect();
    let mut walls: Vec<Plane> = Vec::new();
    let min_points = (pts.len() / 1000).max(50);
    for w in 0..8 {
        if walls.len() == 4 || rest.len() < min_points {
            break;
        }
        let Some(pl) = ransac(&rest, tol, 400, seed.wrapping_add(w + 1), |n| n.dot(&up).abs() < 0.5) else { break };
        if pl.n.dot(&up).abs() >= 0.5 {
            break;
        }
        let (_, count) = rms(&rest, &pl, tol);
        if count < min_points {
            break;
        }
        // Its points must reach down to the floor (a wall, not a box standing beside the bin).
        let lowest =
            rest.iter().filter(|p| pl.dist(p).abs() <= tol).map(|p| floor.dist(p)).fold(Real::INFINITY, Real::min);
        rest.retain(|p| pl.dist(p).abs() > tol);
        // A plane through the sensor is no wall: the curtain of mixed pixels along the rays
        // past a rim, or a wall seen edge-on.
        if lowest < 0.02 && pl.d.abs() > 0.05 * zmed {
            walls.push(pl);
        }
    }
    walls
}

/// Step 3: the bin's frame, length and width from the floor's extent along the walls'
/// directions (`ws`: each wall's inward direction and tilt); `fc` is the floor's centroid.
fn footprint(
    pts: &[Point3],
    floor: &Plane,
    tol: Real,
    fc: Vector3,
    ws: &[(Vector3, Real)],
    size: Option<[Real; 3]>,
) -> Result<(Pose, Real, Real)> {
    let up = floor.n;
    // The floor's points: the floor reaches each wall's foot, seen or not (a wall seen at a
    // grazing angle returns nothing to many sensors).
    let floor_pts: Vec<Vector3> = pts.iter().filter(|p| floor.dist(p).abs() <= tol).map(|p| p.coords - fc).collect();
    // Two directions: the first wall's (else the floor's longest axis) and its perpendicular.
    let d0 = match ws.first() {
        Some((u, _)) => *u,
        None => {
            let mut cov = Matrix3::zeros();
            for e in &floor_pts {
                cov += e * e.transpose();
            }
            let eig = cov.symmetric_eigen();
            let (k, _) = eig.eigenvalues.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap_or((0, &0.0));
            let v: Vector3 = eig.eigenvectors.column(k).into();
            (v - up * v.dot(&up)).normalize()
        }
    };
    let d1 = up.cross(&d0).normalize();
    // Per direction: the two sides' floor-level distances from the floor's centroid, from the
    // floor's extent (its 99.95 % quantile outward). The floor's own edge is where it meets
    // the wall (a box's or a tray's): measured on the floor's many points rather than on a
    // wall's few, seen at a grazing angle.
    let extent = |dir: &Vector3, sign: Real| -> Real {
        let mut t: Vec<Real> = floor_pts.iter().map(|e| -sign * e.dot(dir)).collect();
        if t.is_empty() {
            return 0.0;
        }
        let k = ((t.len() as Real * 0.9995) as usize).min(t.len() - 1);
        *t.select_nth_unstable_by(k, |a, b| a.total_cmp(b)).1
    };
    // A wall on the side of -sign·dir faces inward along +sign·dir.
    let seen = [(d0, 1.0), (d0, -1.0), (d1, 1.0), (d1, -1.0)]
        .iter()
        .filter(|(dir, sign)| ws.iter().any(|(u, _)| u.dot(dir) * sign > 0.9))
        .count();
    let (a_lo, a_hi, b_lo, b_hi) = (extent(&d0, 1.0), extent(&d0, -1.0), extent(&d1, 1.0), extent(&d1, -1.0));
    if seen == 0 && size.is_none() {
        return Err(LocateError::Model(
            "no wall found beside the floor (is the whole bin in view? or give its size)".into(),
        ));
    }
    let (ua, mut sa, sh_a) = (d0, a_lo + a_hi, (a_hi - a_lo) / 2.0);
    let (ub, mut sb, sh_b) = (d1, b_lo + b_hi, (b_hi - b_lo) / 2.0);
    if let Some([l, w, _]) = size {
        // With the size known it replaces the measured one; the centre stays midway between
        // the floor's edges.
        (sa, sb) = if sa >= sb { (l, w) } else { (w, l) };
    }
    let centre = fc + ua * sh_a + ub * sh_b;
    let centre = centre - up * (up.dot(&centre) + floor.d);
    // x along the longer size; pointing along the camera's +x where it can (a bin looks the
    // same turned half a turn about z).
    let (mut x, length, width) = if sa >= sb { (ua, sa, sb) } else { (ub, sb, sa) };
    x = (x - up * x.dot(&up)).normalize();
    if x.x < 0.0 {
        x = -x;
    }
    let y = up.cross(&x);
    let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, up]));
    let t_cam_bin =
        Pose::from_parts(binpick_core::Translation3::from(centre), UnitQuaternion::from_rotation_matrix(&rot));
    Ok((t_cam_bin, length, width))
}
