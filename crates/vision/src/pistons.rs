//! Pistons from detected ellipses: facing up or facing forwards (pistons paper, §2.3 and
//! Figure 8), the piston's centre and, for one facing forwards, the direction of its axis.
//!
//! Seen from above, a piston **facing up** shows its open end: two concentric, nearly circular
//! rims (outer and cavity). A piston **facing forwards** lies on its skirt and shows the pin
//! hole, a much smaller near-circle. Concentric ellipses are first joined into one object with
//! the paper's neighbouring field (a centre within [`PistonOptions::field`] of the larger's
//! semi-axes); each object is then classified
//! - **with a model** ([`PistonModel`]: camera focal length, distance to the belt and the
//!   piston's radii), by the nearest of the expected image radii `f R / (D − H)` (outer rim),
//!   `f r_c / (D − H)` (cavity rim) and `f r_pin / (D − 2R)` (pin hole), within
//!   [`PistonOptions::size_tolerance`];
//! - **without one**, by splitting the objects' sizes into two clusters (the split of log a
//!   with the largest between-class variance); when the sizes do not fall into two clusters
//!   (ratio of the cluster means below 1.6), objects with a concentric inner rim face up and the
//!   rest follow the majority.
//!
//! The axis of a piston facing forwards: its skirt is a lying cylinder, whose shading changes
//! across the axis and not along it, so the dominant gradient direction (the structure tensor)
//! in a ring around the pin hole (1.4–2.6 hole radii, inside the piston's footprint), leaving
//! out pixels on edges (a bar lying across the piston), is perpendicular to the axis. The axis is a line: its angle is given modulo π (which end is the
//! crown is not told by the image from above).

use binpick_core::{CameraIntrinsics, Ellipse, PistonShape, Point2, Point3, Pose, Real};
use image::GrayImage;

use crate::detect::Detection;
use crate::error::VisionError;

/// Which way a piston faces.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Facing {
    /// The cavity opens towards the camera.
    Up,
    /// Lying on its skirt, the pin hole towards the camera.
    Forward,
}

impl Facing {
    /// `up` or `forward`.
    pub fn as_str(&self) -> &'static str {
        match self {
            Facing::Up => "up",
            Facing::Forward => "forward",
        }
    }
}

/// What is known of the camera and the piston, metres and pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PistonModel {
    /// Focal length, pixels.
    pub focal_px: Real,
    /// Distance from the camera centre to the belt along the optical axis, metres.
    pub belt_distance: Real,
    /// The piston: its rims' sizes, its height standing on its crown, and the pin hole's
    /// height above the open end (which end is the crown, when only one end of a lying piston
    /// is in the image).
    pub piston: PistonShape,
}

impl PistonModel {
    /// Expected semi-axes, pixels: (outer rim, cavity rim, pin hole).
    pub fn expected_radii(&self) -> (Real, Real, Real) {
        let up = self.focal_px / (self.belt_distance - self.piston.height);
        let lying = self.focal_px / (self.belt_distance - 2.0 * self.piston.radius);
        (self.piston.radius * up, self.piston.cavity_radius * up, self.piston.pin_hole_radius * lying)
    }

    /// Checks that the sizes are positive and the belt is beyond the pistons.
    ///
    /// # Errors
    /// [`VisionError::InvalidOption`] naming the bad value.
    pub fn validate(&self) -> Result<(), VisionError> {
        for (name, v) in [
            ("focal_px", self.focal_px),
            ("belt_distance", self.belt_distance),
            ("radius", self.piston.radius),
            ("cavity_radius", self.piston.cavity_radius),
            ("pin_hole_radius", self.piston.pin_hole_radius),
            ("height", self.piston.height),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(VisionError::InvalidOption { name, value: v, reason: "must be finite and > 0" });
            }
        }
        if self.belt_distance <= self.piston.height.max(2.0 * self.piston.radius) {
            return Err(VisionError::InvalidOption {
                name: "belt_distance",
                value: self.belt_distance,
                reason: "the camera must be farther from the belt (m) than the pistons are tall",
            });
        }
        Ok(())
    }
}

/// Options of [`classify_pistons`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PistonOptions {
    /// The model; `None` splits the sizes into two clusters.
    pub model: Option<PistonModel>,
    /// Ellipses flatter than this (b / a) are not a rim seen from above (default 0.6).
    pub min_roundness: Real,
    /// The neighbouring field: centres within this fraction of the larger ellipse's semi-axes
    /// are concentric (default 0.25).
    pub field: Real,
    /// With a model, the largest relative difference from an expected radius (default 0.25).
    pub size_tolerance: Real,
}

impl Default for PistonOptions {
    fn default() -> Self {
        Self { model: None, min_roundness: 0.6, field: 0.25, size_tolerance: 0.25 }
    }
}

/// A piston found in an image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PistonDetection {
    /// Which way it faces.
    pub facing: Facing,
    /// Centre in the image, pixels: the outer rim's centre (up) or the pin hole's (forward).
    pub center: Point2,
    /// The defining ellipse: the outer rim (up; the cavity rim when only that was found) or
    /// the pin hole (forward).
    pub ellipse: Ellipse,
    /// The concentric inner rim, when found (up).
    pub inner: Option<Ellipse>,
    /// Facing forwards: the axis's direction in the image, radians in [0, π) from +x towards
    /// +y (a line: modulo π).
    pub axis_angle: Option<Real>,
    /// Facing forwards: the axis's direction in the image from the open end to the crown,
    /// radians in (−π, π], when the image tells the ends apart (see [`crown_direction`]).
    pub crown_angle: Option<Real>,
    /// The defining ellipse's detection score.
    pub score: Real,
}

/// Groups ellipses into pistons and classifies them (module docs). `image` is the gray image
/// the ellipses came from (for the axes of pistons facing forwards).
pub fn classify_pistons(image: &GrayImage, detections: &[Detection], options: &PistonOptions) -> Vec<PistonDetection> {
    // Round ellipses, largest first.
    let mut round: Vec<&Detection> =
        detections.iter().filter(|d| d.ellipse.b >= options.min_roundness * d.ellipse.a).collect();
    round.sort_by(|a, b| b.ellipse.a.total_cmp(&a.ellipse.a));
    // Concentric objects: (outer, inner).
    let mut objects: Vec<(&Detection, Option<&Detection>)> = Vec::new();
    for d in round {
        let joined = objects.iter_mut().find(|(o, _)| {
            let field = Ellipse { a: o.ellipse.a * options.field, b: o.ellipse.b * options.field, ..o.ellipse };
            field.contains(&d.ellipse.center())
        });
        match joined {
            Some((_, inner)) => {
                if inner.is_none() {
                    *inner = Some(d);
                }
            }
            None => objects.push((d, None)),
        }
    }
    let facings: Vec<Option<Facing>> = match &options.model {
        Some(m) => objects.iter().map(|(o, inner)| by_model(m, o, inner.is_some(), options.size_tolerance)).collect(),
        None => by_clusters(&objects),
    };
    let mut out = Vec::new();
    for ((outer, inner), facing) in objects.iter().zip(facings) {
        let Some(facing) = facing else { continue };
        let ellipse = outer.ellipse;
        let axis_angle = (facing == Facing::Forward).then(|| axis_from_shading(image, &ellipse)).flatten();
        // Distances from the pin hole to the crown and to the open end, in hole radii.
        let ends = options.model.map(|m| {
            (
                (m.piston.height - m.piston.pin_hole_height) / m.piston.pin_hole_radius,
                m.piston.pin_hole_height / m.piston.pin_hole_radius,
            )
        });
        let crown_angle = axis_angle.and_then(|a| crown_direction(image, &ellipse, a, ends));
        out.push(PistonDetection {
            facing,
            center: ellipse.center(),
            ellipse,
            inner: if facing == Facing::Up { inner.map(|d| d.ellipse) } else { None },
            axis_angle,
            crown_angle,
            score: outer.score,
        });
    }
    out
}

/// Classifies by the expected radii (a lone cavity rim is a piston facing up too).
fn by_model(m: &PistonModel, o: &Detection, has_inner: bool, tol: Real) -> Option<Facing> {
    let (outer, cavity, pin) = m.expected_radii();
    let r = (o.ellipse.a + o.ellipse.b) / 2.0;
    let rel = |e: Real| (r / e).ln().abs();
    let limit = (1.0 + tol).ln();
    let best = [(rel(outer), Facing::Up), (rel(cavity), Facing::Up), (rel(pin), Facing::Forward)]
        .into_iter()
        .filter(|(d, _)| *d <= limit)
        .min_by(|a, b| a.0.total_cmp(&b.0))?;
    // A pin hole has no concentric rim; an object that has one is a piston facing up.
    if has_inner {
        return Some(Facing::Up);
    }
    Some(best.1)
}

/// Classifies without a model: two size clusters (module docs).
fn by_clusters(objects: &[(&Detection, Option<&Detection>)]) -> Vec<Option<Facing>> {
    if objects.is_empty() {
        return Vec::new();
    }
    let mut logs: Vec<Real> = objects.iter().map(|(o, _)| o.ellipse.a.ln()).collect();
    logs.sort_by(Real::total_cmp);
    // The split of the sorted sizes with the largest between-class variance.
    let n = logs.len();
    let mut best: Option<(Real, Real)> = None; // (variance, threshold)
    let (mut mean_low, mut mean_high) = (0.0, 0.0);
    for k in 1..n {
        let lo = logs[..k].iter().sum::<Real>() / k as Real;
        let hi = logs[k..].iter().sum::<Real>() / (n - k) as Real;
        let var = k as Real * (n - k) as Real * (hi - lo).powi(2);
        if best.is_none_or(|(v, _)| var > v) {
            best = Some((var, (logs[k - 1] + logs[k]) / 2.0));
            (mean_low, mean_high) = (lo, hi);
        }
    }
    let two_clusters = best.is_some() && (mean_high - mean_low) > 1.6f64.ln();
    if two_clusters {
        let threshold = best.map(|b| b.1).unwrap_or(0.0);
        return objects
            .iter()
            .map(
                |(o, inner)| {
                    if o.ellipse.a.ln() > threshold || inner.is_some() {
                        Some(Facing::Up)
                    } else {
                        Some(Facing::Forward)
                    }
                },
            )
            .collect();
    }
    // One size: concentric rims say "up"; the rest follow the majority.
    let with_inner = objects.iter().filter(|(_, i)| i.is_some()).count();
    let rest = if with_inner * 2 >= objects.len() { Facing::Up } else { Facing::Forward };
    objects.iter().map(|(_, inner)| Some(if inner.is_some() { Facing::Up } else { rest })).collect()
}

/// Which way along the axis `axis_angle` (a line, modulo π) the crown of a lying piston lies,
/// from the bright run of its skirt's top on either side of the pin hole `hole`: a piston's
/// pin sits nearer its crown than its open end, so the shorter run ends at the crown. The
/// profile is taken on the skirt's top line (through the hole, along the axis), where the
/// skirt is brightest and seen at one depth, averaged over 5 pixels across; a run ends where
/// the brightness falls below four fifths of the way from the darkest level beyond to the
/// skirt's (an end face seen obliquely, lit from the side, stays below that).
/// When the image edge cuts one run and `ends` gives the distances from the hole to the
/// crown and to the open end (in hole radii), the other run alone decides: it ends within
/// 15 % of one of them.
/// Returns the image direction from the open end to the crown, radians in (−π, π], or `None`
/// when the runs differ by less than 8 % (a piston with its pin in the middle, or a profile
/// cut by another object).
pub fn crown_direction(
    image: &GrayImage,
    hole: &Ellipse,
    axis_angle: Real,
    ends: Option<(Real, Real)>,
) -> Option<Real> {
    let (w, h) = (image.width() as i64, image.height() as i64);
    let r = (hole.a + hole.b) / 2.0;
    let (dx, dy) = (axis_angle.cos(), axis_angle.sin());
    let sample = |t: Real| -> Option<Real> {
        let mut sum = 0.0;
        for k in -2..=2 {
            let x = hole.cx + t * dx - k as Real * dy;
            let y = hole.cy + t * dy + k as Real * dx;
            let (xi, yi) = (x.round() as i64, y.round() as i64);
            if xi < 0 || yi < 0 || xi >= w || yi >= h {
                return None;
            }
            sum += image.get_pixel(xi as u32, yi as u32)[0] as Real;
        }
        Some(sum / 5.0)
    };
    // Out to 12 hole radii each way (the default piston's runs are 4.3 and 6.4 radii).
    let reach = (12.0 * r).ceil() as usize;
    let profile = |sign: Real| -> Vec<Real> {
        (0..reach).map_while(|i| sample(sign * (1.5 * r + i as Real))).collect::<Vec<_>>()
    };
    let (ahead, behind) = (profile(1.0), profile(-1.0));
    if ahead.len() < 4 || behind.len() < 4 {
        return None;
    }
    let skirt = {
        let mut near: Vec<Real> = ahead[..4].iter().chain(&behind[..4]).copied().collect();
        near.sort_by(Real::total_cmp);
        (near[3] + near[4]) / 2.0
    };
    let dark = ahead.iter().chain(&behind).copied().fold(Real::INFINITY, Real::min);
    if skirt - dark < 20.0 {
        return None;
    }
    let threshold = dark + 0.8 * (skirt - dark);
    // The run: until three samples in a row fall below the threshold.
    let run = |p: &[Real]| p.windows(3).position(|q| q.iter().all(|&v| v < threshold)).map(|i| i as Real + 1.5 * r);
    let toward = match (run(&ahead), run(&behind), ends) {
        (Some(ra), Some(rb), _) => {
            if (ra - rb).abs() < 0.08 * (ra + rb) {
                return None;
            }
            if ra < rb {
                axis_angle
            } else {
                axis_angle + std::f64::consts::PI
            }
        }
        // One run leaves the image: the other one's length tells which end it reaches.
        (Some(one), None, Some((crown, open))) | (None, Some(one), Some((crown, open))) => {
            let near = |d: Real| (one / r - d).abs() < 0.15 * d;
            let ahead_ran = run(&ahead).is_some();
            let reaches_crown = match (near(crown), near(open)) {
                (true, false) => true,
                (false, true) => false,
                _ => return None,
            };
            if reaches_crown == ahead_ran {
                axis_angle
            } else {
                axis_angle + std::f64::consts::PI
            }
        }
        _ => return None,
    };
    Some(binpick_core::wrap_angle(toward))
}

/// Largest change of the box-smoothed image over four pixels that counts as shading.
const MAX_SHADING_STEP: Real = 12.0;

/// The axis of a lying piston from the shading around its pin hole (module docs).
fn axis_from_shading(image: &GrayImage, hole: &Ellipse) -> Option<Real> {
    let r = (hole.a + hole.b) / 2.0;
    let (r0, r1) = (1.4 * r, 2.6 * r);
    let (w, h) = (image.width() as i64, image.height() as i64);
    let px = |x: i64, y: i64| image.get_pixel(x.clamp(0, w - 1) as u32, y.clamp(0, h - 1) as u32)[0] as Real;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    let (cx, cy) = (hole.cx.round() as i64, hole.cy.round() as i64);
    let reach = r1.ceil() as i64;
    // Derivatives of a 5x5 box-smoothed image (central differences two pixels apart), which
    // keeps the slow shading and averages out the noise.
    let smooth = |x: i64, y: i64| {
        let mut s = 0.0;
        for dy in -2..=2 {
            for dx in -2..=2 {
                s += px(x + dx, y + dy);
            }
        }
        s / 25.0
    };
    for y in cy - reach..=cy + reach {
        for x in cx - reach..=cx + reach {
            let d = ((x - cx) as Real).hypot((y - cy) as Real);
            if d < r0 || d > r1 || x < 0 || y < 0 || x >= w || y >= h {
                continue;
            }
            let gx = smooth(x + 2, y) - smooth(x - 2, y);
            let gy = smooth(x, y + 2) - smooth(x, y - 2);
            // Shading changes by a few grey levels over four pixels; an edge (a bar across the
            // piston, the hole's own rim) by tens: edges would swamp the shading.
            if gx.hypot(gy) > MAX_SHADING_STEP {
                continue;
            }
            sxx += gx * gx;
            sxy += gx * gy;
            syy += gy * gy;
        }
    }
    if sxx + syy <= 0.0 {
        return None;
    }
    // The dominant gradient direction, and the axis perpendicular to it.
    let gradient = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    Some((gradient + std::f64::consts::FRAC_PI_2).rem_euclid(std::f64::consts::PI))
}

/// A piston's place on the belt, from its detection and the camera's calibration over the
/// belt (the belt frame has z up, the belt at z = 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PistonOnBelt {
    /// Which way it faces.
    pub facing: Facing,
    /// Centre of its footprint on the belt (x, y), metres.
    pub position: [Real; 2],
    /// Lying: its axis's direction on the belt from the open end to the crown, radians from
    /// the belt's +x; `None` when the image did not tell the ends apart.
    pub crown_angle: Option<Real>,
    /// Lying: its axis as a line on the belt, radians in [0, π).
    pub axis_line: Option<Real>,
}

/// Where the ray through `pixel` meets the horizontal plane at `height` above the belt
/// (`t_belt_cam` maps camera coordinates to belt coordinates); `None` for a ray that does
/// not reach it.
pub fn belt_point(camera: &CameraIntrinsics, t_belt_cam: &Pose, pixel: &Point2, height: Real) -> Option<Point3> {
    let p = camera.unproject(pixel, 1.0)?;
    let o = t_belt_cam.translation.vector;
    let d = t_belt_cam.rotation * p.coords;
    if d.z.abs() < 1e-12 {
        return None;
    }
    let t = (height - o.z) / d.z;
    (t > 0.0).then(|| Point3::from(o + d * t))
}

/// The piston's place on the belt: a piston facing up from its open end's rim (at its height
/// above the belt); a lying one from its pin hole, on the skirt's top 2·R above the belt,
/// its footprint centre `height / 2 − pin_hole_height` from the hole towards the crown.
pub fn on_belt(
    d: &PistonDetection,
    camera: &CameraIntrinsics,
    t_belt_cam: &Pose,
    piston: &PistonShape,
) -> Option<PistonOnBelt> {
    let (radius, height, pin_hole_height) = (piston.radius, piston.height, piston.pin_hole_height);
    match d.facing {
        Facing::Up => {
            let p = belt_point(camera, t_belt_cam, &d.center, height)?;
            Some(PistonOnBelt { facing: d.facing, position: [p.x, p.y], crown_angle: None, axis_line: None })
        }
        Facing::Forward => {
            let hole = belt_point(camera, t_belt_cam, &d.center, 2.0 * radius)?;
            let toward = |angle: Real| -> Option<Real> {
                let q = Point2::new(d.center.x + 20.0 * angle.cos(), d.center.y + 20.0 * angle.sin());
                let b = belt_point(camera, t_belt_cam, &q, 2.0 * radius)?;
                Some((b.y - hole.y).atan2(b.x - hole.x))
            };
            let axis_line = d.axis_angle.and_then(toward).map(|a| a.rem_euclid(std::f64::consts::PI));
            let crown_angle = d.crown_angle.and_then(toward);
            let shift = height / 2.0 - pin_hole_height;
            let position = match crown_angle {
                Some(a) => [hole.x + shift * a.cos(), hole.y + shift * a.sin()],
                None => [hole.x, hole.y],
            };
            Some(PistonOnBelt { facing: d.facing, position, crown_angle, axis_line })
        }
    }
}
