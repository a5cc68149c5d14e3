//! A calibrated bin: its inner sizes, walls and pose in the camera frame, as `bin.toml` holds
//! them and as `binpick calibrate bin` finds them. Localisation drops the points on it
//! ([`CalibratedBin::background`]) and grasp planning fills the depth the sensor loses on
//! its walls with its slabs ([`CalibratedBin::slabs`]).

use crate::error::{CoreError, Result};
use crate::{Matrix3, Point3, Pose, Real, Translation3, UnitQuaternion, Vector3};

/// How close to the floor or a wall a point counts as bin by default, metres.
pub const BIN_MARGIN: Real = 0.004;

/// The walls' and floor's thickness when a calibration does not give it, metres.
pub const WALL_THICKNESS: Real = 0.01;

/// A bin (a tray with walls) at its calibrated pose. The bin frame has its origin at the
/// centre of the floor's top face, x along the length, z up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibratedBin {
    /// Inner length of the floor (bin x), metres.
    pub length: Real,
    /// Inner width of the floor (bin y), metres.
    pub width: Real,
    /// Wall height above the floor, metres.
    pub height: Real,
    /// Thickness of the walls and floor, metres.
    pub wall_thickness: Real,
    /// Outward slope of the walls from vertical, radians (0: a box).
    pub wall_slope: Real,
    /// Points this close to the floor or a wall count as bin, metres.
    pub margin: Real,
    /// `T_cam_bin`.
    pub t_cam_bin: Pose,
}

impl CalibratedBin {
    /// Checks the fields.
    ///
    /// # Errors
    /// [`CoreError::InvalidParameter`] naming the first size that is not a positive finite
    /// number, a margin that is negative or over half the width, a slope outside [0, 1.2) rad
    /// or a wall thickness outside (0, 0.5) m; [`CoreError::NonFinite`] for `t_cam_bin`.
    pub fn validate(&self) -> Result<()> {
        let bad = |name, value, reason| Err(CoreError::InvalidParameter { name, value, reason });
        for (name, v) in [("length", self.length), ("width", self.width), ("height", self.height)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(name, v, "must be a finite number > 0 (metres)");
            }
        }
        if !(self.margin.is_finite() && self.margin >= 0.0 && self.margin < self.width / 2.0) {
            return bad("margin", self.margin, "must be >= 0 and below half the width (metres)");
        }
        if !(self.wall_slope.is_finite() && (0.0..1.2).contains(&self.wall_slope)) {
            return bad("wall_slope", self.wall_slope, "must be in [0, 1.2) radians");
        }
        if !(self.wall_thickness.is_finite() && self.wall_thickness > 0.0 && self.wall_thickness < 0.5) {
            return bad("wall_thickness", self.wall_thickness, "must be in (0, 0.5) metres");
        }
        if !self.t_cam_bin.to_homogeneous().iter().all(|v| v.is_finite()) {
            return Err(CoreError::NonFinite { what: "t_cam_bin" });
        }
        Ok(())
    }

    /// The test that tells the bin's points (floor, walls, and everything outside the walls)
    /// from what lies in it, with the inverse pose computed once.
    pub fn background(&self) -> BinBackground {
        let inv = self.t_cam_bin.inverse();
        BinBackground {
            r: inv.rotation.to_rotation_matrix().into_inner(),
            t: inv.translation.vector,
            slope: self.wall_slope.tan(),
            half_length: self.length / 2.0 - self.margin,
            half_width: self.width / 2.0 - self.margin,
            margin: self.margin,
        }
    }

    /// Gravity's direction in the camera frame: down the floor's normal (the bin frame's −z).
    pub fn down(&self) -> Vector3 {
        -(self.t_cam_bin.rotation * Vector3::z())
    }

    /// The floor and the four walls as boxes (half extents, pose) in the camera frame.
    pub fn slabs(&self) -> Vec<(Vector3, Pose)> {
        bin_slabs(self.length, self.width, self.height, self.wall_slope, self.wall_thickness)
            .into_iter()
            .map(|(h, p)| (h, self.t_cam_bin * p))
            .collect()
    }
}

/// [`CalibratedBin::background`]: which camera-frame points belong to the bin.
#[derive(Debug, Clone, Copy)]
pub struct BinBackground {
    r: Matrix3,
    t: Vector3,
    slope: Real,
    half_length: Real,
    half_width: Real,
    margin: Real,
}

impl BinBackground {
    /// Whether a camera-frame point lies within the margin of the floor or a wall, below the
    /// floor, or outside the walls.
    #[inline]
    pub fn contains(&self, p: &Point3) -> bool {
        let b = self.r * p.coords + self.t;
        let grow = b.z.max(0.0) * self.slope;
        b.z < self.margin || b.x.abs() > self.half_length + grow || b.y.abs() > self.half_width + grow
    }
}

/// The floor and four walls of a bin of inner `length` × `width`, walls `height` high
/// sloping outwards by `wall_slope`, as boxes `thickness` thick grown outwards (the inner faces
/// stay where they are): (half extents, pose in the bin frame), the floor first.
pub fn bin_slabs(length: Real, width: Real, height: Real, wall_slope: Real, thickness: Real) -> Vec<(Vector3, Pose)> {
    let (l, w, h, t, s) = (length / 2.0, width / 2.0, height, thickness, wall_slope);
    // The wall's slanted length, so that it reaches height h.
    let wall_len = h / s.cos();
    let mut out = vec![(
        Vector3::new(l + t * 2.0 + h * s.tan(), w + t * 2.0 + h * s.tan(), t / 2.0),
        Pose::from_parts(Translation3::new(0.0, 0.0, -t / 2.0), UnitQuaternion::identity()),
    )];
    // Each wall in its own frame: x along the wall, y outwards through its thickness, z up
    // the slope; its inner face starts at the floor's edge and leans out by the slope.
    let lean = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -s);
    let walls = [
        (Vector3::new(0.0, w, 0.0), 0.0, l),
        (Vector3::new(0.0, -w, 0.0), std::f64::consts::PI, l),
        (Vector3::new(l, 0.0, 0.0), -std::f64::consts::FRAC_PI_2, w),
        (Vector3::new(-l, 0.0, 0.0), std::f64::consts::FRAC_PI_2, w),
    ];
    for (edge, yaw, half_inner) in walls {
        let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * lean;
        let he = Vector3::new(half_inner + 2.0 * t + wall_len * s.sin(), t / 2.0, wall_len / 2.0);
        let centre = edge + rot * Vector3::new(0.0, t / 2.0, wall_len / 2.0);
        out.push((he, Pose::from_parts(Translation3::from(centre), rot)));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bin() -> CalibratedBin {
        CalibratedBin {
            length: 0.6,
            width: 0.4,
            height: 0.25,
            wall_thickness: WALL_THICKNESS,
            wall_slope: 0.0,
            margin: BIN_MARGIN,
            t_cam_bin: Pose::from_parts(Translation3::new(0.0, 0.0, 1.0), UnitQuaternion::identity()),
        }
    }

    #[test]
    fn bin_points_are_background() {
        let t = bin().background();
        assert!(t.contains(&Point3::new(0.0, 0.0, 1.001)));
        assert!(!t.contains(&Point3::new(0.0, 0.0, 1.02)));
        assert!(t.contains(&Point3::new(0.299, 0.0, 1.1)));
        assert!(!t.contains(&Point3::new(0.29, 0.0, 1.1)));
        assert!(t.contains(&Point3::new(0.0, 0.5, 1.1)));
        // A sloped wall leans out: the same point is inside once the walls open up.
        let sloped = CalibratedBin { wall_slope: 0.3, ..bin() }.background();
        assert!(!sloped.contains(&Point3::new(0.299, 0.0, 1.1)));
        assert!(sloped.contains(&Point3::new(0.299 + 0.1 * 0.3_f64.tan() + 0.01, 0.0, 1.1)));
    }

    #[test]
    fn bad_fields_are_named() {
        assert!(bin().validate().is_ok());
        let name = |b: CalibratedBin| match b.validate() {
            Err(CoreError::InvalidParameter { name, .. }) => name,
            Err(CoreError::NonFinite { what }) => what,
            other => panic!("{other:?}"),
        };
        assert_eq!(name(CalibratedBin { width: -0.1, ..bin() }), "width");
        assert_eq!(name(CalibratedBin { margin: 0.3, ..bin() }), "margin");
        assert_eq!(name(CalibratedBin { wall_slope: Real::NAN, ..bin() }), "wall_slope");
        assert_eq!(name(CalibratedBin { wall_thickness: 0.0, ..bin() }), "wall_thickness");
        let mut far = bin();
        far.t_cam_bin.translation.vector.x = Real::INFINITY;
        assert_eq!(name(far), "t_cam_bin");
    }
}
