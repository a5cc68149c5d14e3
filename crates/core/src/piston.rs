//! The piston's shape: the one description of binpick's 2D part that the detector
//! (`binpick_vision::pistons::PistonModel`), the planner (`binpick_grasp::PistonSpec`, which
//! adds mass, friction and the gripper) and the simulator (`binpick_sim::shapes::PistonParams`,
//! which adds the tessellation) all hold.
//!
//! The piston frame: the axis is +z, the open end of the cavity at z = 0, the crown at
//! z = `height`; the pin hole's axis runs along x at z = `pin_hole_height`.

use serde::{Deserialize, Serialize};

use crate::{CoreError, Real};

/// A piston's sizes, metres (`piston.toml`'s top-level fields).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PistonShape {
    /// Outer radius of the skirt (default 0.042).
    pub radius: Real,
    /// Overall height, open end to crown (default 0.070).
    pub height: Real,
    /// Height of the crown band at the closed end, whose radius is `radius - crown_step`
    /// (default 0.012).
    pub crown_height: Real,
    /// How much narrower the crown band is than the skirt (default 0.0015).
    pub crown_step: Real,
    /// Radius of the inner cavity (default 0.034).
    pub cavity_radius: Real,
    /// Depth of the cavity from the open end (default 0.055).
    pub cavity_depth: Real,
    /// Radius of the pin hole through the skirt (default 0.011).
    pub pin_hole_radius: Real,
    /// Height of the pin-hole axis above the open end (default 0.042: nearer the crown, which
    /// is how binpick tells a lying piston's ends apart).
    pub pin_hole_height: Real,
}

impl Default for PistonShape {
    /// An 84 mm automotive piston.
    fn default() -> Self {
        Self {
            radius: 0.042,
            height: 0.070,
            crown_height: 0.012,
            crown_step: 0.0015,
            cavity_radius: 0.034,
            cavity_depth: 0.055,
            pin_hole_radius: 0.011,
            pin_hole_height: 0.042,
        }
    }
}

impl PistonShape {
    /// Checks that every size is positive and the parts fit inside each other.
    ///
    /// # Errors
    /// [`CoreError::InvalidParameter`] naming the first bad size.
    pub fn validate(&self) -> Result<(), CoreError> {
        let bad = |name, value, reason| Err(CoreError::InvalidParameter { name, value, reason });
        for (name, v) in [
            ("radius", self.radius),
            ("height", self.height),
            ("cavity_radius", self.cavity_radius),
            ("cavity_depth", self.cavity_depth),
            ("pin_hole_radius", self.pin_hole_radius),
            ("pin_hole_height", self.pin_hole_height),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(name, v, "must be finite and > 0");
            }
        }
        for (name, v) in [("crown_height", self.crown_height), ("crown_step", self.crown_step)] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(name, v, "must be finite and >= 0");
            }
        }
        if self.crown_step >= self.radius {
            return bad("crown_step", self.crown_step, "must be smaller than the radius");
        }
        if self.cavity_radius >= self.radius - self.crown_step {
            return bad("cavity_radius", self.cavity_radius, "must be smaller than the crown band's radius");
        }
        if self.crown_height >= self.height {
            return bad("crown_height", self.crown_height, "must be smaller than the height");
        }
        if self.cavity_depth + self.crown_height > self.height || self.cavity_depth >= self.height - 1e-4 {
            return bad("cavity_depth", self.cavity_depth, "the cavity reaches into the crown band");
        }
        if self.pin_hole_height - self.pin_hole_radius <= 0.0
            || self.pin_hole_height + self.pin_hole_radius >= self.cavity_depth
        {
            return bad("pin_hole_height", self.pin_hole_height, "the pin hole must lie within the skirt");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_piston_is_valid_and_bad_sizes_are_named() {
        assert!(PistonShape::default().validate().is_ok());
        let d = PistonShape::default();
        for (shape, name) in [
            (PistonShape { radius: -1.0, ..d }, "radius"),
            (PistonShape { cavity_radius: 0.05, ..d }, "cavity_radius"),
            (PistonShape { cavity_depth: 0.065, ..d }, "cavity_depth"),
            (PistonShape { pin_hole_height: 0.05, ..d }, "pin_hole_height"),
            (PistonShape { crown_step: Real::NAN, ..d }, "crown_step"),
        ] {
            let e = shape.validate().unwrap_err().to_string();
            assert!(e.contains(name), "{e}");
        }
    }
}
