//! A calibrated bin: its inner sizes, walls and pose in the camera frame, as `bin.toml` holds
//! them and as `binpick calibrate bin` finds them. Localisation drops the points on it
//! (`binpick_locate::BinModel::from`) and grasp planning fills the depth the sensor loses on
//! its walls with its slabs ([`CalibratedBin::slabs`]).

use crate::{Pose, Real, Translation3, UnitQuaternion, Vector3};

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
    /// The floor and the four walls as boxes (half extents, pose) in the camera frame.
    pub fn slabs(&self) -> Vec<(Vector3, Pose)> {
        bin_slabs(self.length, self.width, self.height, self.wall_slope, self.wall_thickness)
            .into_iter()
            .map(|(h, p)| (h, self.t_cam_bin * p))
            .collect()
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
