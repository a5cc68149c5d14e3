//! Pistons on a belt: the push that stands a lying piston on its crown, and the two-pin
//! stretch grasp that picks a piston facing up (section 3 of the pistons paper).
//!
//! # Frames and model
//! The piston frame is the simulator's: the axis is +z, the open end of the cavity in the
//! plane z = 0, the crown (closed end) at z = `height`. The belt frame has z up with the belt
//! at z = 0. The body is a skirt of radius `radius` from the open end to the crown band, a
//! crown band of radius `radius − crown_step` and length `crown_height`, less a cavity of
//! radius `cavity_radius` and depth `cavity_depth` from the open end (the pin bore is left out
//! of the mass: 2 % of the volume for binpick's default piston). Mass properties are exact for
//! that body at uniform density.
//!
//! # The configuration-space surface (the paper's Fig. 10)
//! [`PistonSpec::support_distance`] is the paper's g(θx, θy) = d: the height above the belt
//! of O_p, the centre of the crown face, when the piston rests on the belt with its axis
//! tilted by θx about the belt's x and θy about its y (crown down at (0, 0)). It is the
//! largest of the depths of the body's rim circles below O_p, so d = (R − step)·sin t for a
//! tilt t up to 90° (lying: d ≈ R) and grows to the full height beyond; its minimum, 0, is at
//! (0, 0), the piston standing on its crown facing up. The potential that decides whether a
//! push succeeds is the height of the centre of mass, [`PistonSpec::centre_height`] =
//! g + x_g·cos t: a barrier of height √(x_g² + (R − step)²) − R between lying and standing.
//!
//! # The push and its force window (the paper's eqs. 14–17, re-derived)
//! The two pins, closed and vertical, touch the top of the open end's rim (tips at
//! [`PushOptions::push_height`], in the middle of the rim's annulus) and push horizontally,
//! along the axis towards the crown, with a constant force F. Quasi-statically, with the
//! piston turned by φ about the support point nearest the crown (the shoulder edge at first,
//! the crown's rim once φ > atan(step / crown_height)), tipping needs
//!
//!   F · (r_z − r_x·tan φ) > G · (x_G − x_p)          while the tips press the rim's face,
//!   F · (k_z − p_z)        > G · (x_G − x_p)          once they slip past its inner edge k,
//!
//! with r = contact − pivot, x_G the centre of mass's and x_p the pivot's horizontal
//! position; the largest F over φ up to the angle at which the centre of mass passes over
//! the pivot is the slow push's lower bound ([`ForceWindow::lower`]). At φ = 0 it is the
//! onset force G·a/z_p, a the centre of mass's distance from the shoulder edge
//! ([`ForceWindow::onset`]): the paper's `F·h > G·h/4` is this for a uniform cylinder as
//! tall as it is wide, pushed at its top edge, a quarter of its height from its pivot. A slow
//! push slides the piston once F > μ·G (horizontal pins, frictionless; the face's normal
//! only adds to the belt's normal force) ([`ForceWindow::upper`]). The paper's upper bound
//! μ/(1 + μ)·G (eq. 17) is what its eqs. 15–16 give when the push may also lift the piston
//! with its full force: conservative for a horizontal push.
//!
//! A real push is not slow: at the onset, with angular acceleration α = (F·z_p − G·a) /
//! I_pivot about the shoulder, the belt must supply f = F − m·α·b (b = R, the centre of
//! mass's height) with normal force N = G + m·α·a. The pivot holds while f ≤ μ·N, i.e. for
//! all F above the onset when k·z_p ≥ 1 with k = m·(b + μ·a) / I_pivot — the tip takes up the
//! push — and below G·(μ − k·a) / (1 − k·z_p) otherwise ([`ForceWindow::upper_dynamic`]);
//! when μ·G is below the onset force the piston slides before it tips. For binpick's piston
//! pushed at the rim's top, k·z_p ≈ 1.4: once μ exceeds a/z_p ≈ 0.2 no push force slides it.
//! The physics trials (`binpick-sim`'s `push`, `examples/push_eval.rs`, docs/pistons.md)
//! confirm the re-derived bounds: no tip below the onset, tipping from just above it
//! (momentum carries the piston past the slow push's harder middle), sliding from μ·G
//! when μ·G is below the onset, and no slip at the rim push otherwise.
//!
//! # Plans
//! A piston facing up gets a stretch grasp: pins over the cavity's axis, down to
//! [`PinGripper::insert_depth`], spread until they touch the wall (pin centres
//! 2·(cavity_radius − pin_radius) apart) with enough force that friction holds the weight
//! with [`PinGripper::safety`], lift. A piston facing forwards gets a push — pins down in
//! front of the open end, push with a force in the window (its middle, after shrinking the
//! window by the mass and friction uncertainties), stop over where the standing piston's
//! axis will be — then the same stretch grasp there.

use binpick_core::{PistonShape, Point3, Real, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{GraspError, Result};

/// Standard gravity, m/s².
pub const GRAVITY: Real = 9.81;

/// A piston and the two-pin gripper that handles it (`piston.toml`: the shape's sizes at the
/// top level, `mass`, `friction`, `[gripper]`; an unknown field is refused by name, and the
/// simulator's `segments` is accepted).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "PistonFile")]
pub struct PistonSpec {
    /// The piston's sizes (the file's top-level `radius`, `height`, ...).
    #[serde(flatten)]
    pub shape: PistonShape,
    /// Mass, kilograms (default 0.45).
    pub mass: Real,
    /// Coulomb friction between the piston and the belt (default 0.6).
    pub friction: Real,
    /// The gripper.
    pub gripper: PinGripper,
}

fn default_mass() -> Real {
    0.45
}

fn default_friction() -> Real {
    0.6
}

/// `piston.toml` as written: [`PistonSpec`] with the shape's fields flat. (serde's `flatten`
/// would take the shape but let a misspelt field pass unnoticed; this reader refuses it.)
#[derive(Deserialize)]
#[serde(default, deny_unknown_fields)]
struct PistonFile {
    radius: Real,
    height: Real,
    crown_height: Real,
    crown_step: Real,
    cavity_radius: Real,
    cavity_depth: Real,
    pin_hole_radius: Real,
    pin_hole_height: Real,
    mass: Real,
    friction: Real,
    gripper: PinGripper,
    /// The simulator's tessellation (`binpick sim conveyor` writes it); not the planner's.
    #[allow(dead_code)]
    segments: Option<u32>,
}

impl Default for PistonFile {
    fn default() -> Self {
        let (s, d) = (PistonShape::default(), PistonSpec::default());
        Self {
            radius: s.radius,
            height: s.height,
            crown_height: s.crown_height,
            crown_step: s.crown_step,
            cavity_radius: s.cavity_radius,
            cavity_depth: s.cavity_depth,
            pin_hole_radius: s.pin_hole_radius,
            pin_hole_height: s.pin_hole_height,
            mass: d.mass,
            friction: d.friction,
            gripper: d.gripper,
            segments: None,
        }
    }
}

impl From<PistonFile> for PistonSpec {
    fn from(f: PistonFile) -> Self {
        let shape = PistonShape {
            radius: f.radius,
            height: f.height,
            crown_height: f.crown_height,
            crown_step: f.crown_step,
            cavity_radius: f.cavity_radius,
            cavity_depth: f.cavity_depth,
            pin_hole_radius: f.pin_hole_radius,
            pin_hole_height: f.pin_hole_height,
        };
        PistonSpec { shape, mass: f.mass, friction: f.friction, gripper: f.gripper }
    }
}

/// A two-pin gripper that grasps a cavity from inside by spreading its pins.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PinGripper {
    /// Pin diameter, metres.
    pub pin_diameter: Real,
    /// Smallest distance between the pins' centres (closed).
    pub spread_min: Real,
    /// Largest distance between the pins' centres (open).
    pub spread_max: Real,
    /// Largest spreading force per pin, newtons.
    pub max_force: Real,
    /// Friction between a pin and the cavity wall.
    pub pin_friction: Real,
    /// How far the pins go into the cavity, metres.
    pub insert_depth: Real,
    /// Factor by which friction must exceed the weight.
    pub safety: Real,
}

impl Default for PinGripper {
    fn default() -> Self {
        Self {
            pin_diameter: 0.008,
            spread_min: 0.010,
            spread_max: 0.075,
            max_force: 60.0,
            pin_friction: 0.4,
            insert_depth: 0.03,
            safety: 2.0,
        }
    }
}

impl PinGripper {
    /// How far the pins reach above the piston's rim when they are in the cavity, metres.
    const PIN_ABOVE_RIM: Real = 0.02;

    /// The pins as a gripper of two cylinders along the tool's z, their tips at the TCP, each
    /// reaching [`PinGripper::insert_depth`] and 2 cm more back towards the flange: an internal
    /// grasp (the pins spread) whose opening is the distance between the pins' centres, from
    /// `spread_min` to `spread_max`, each pin pressing with `force` newtons. The simulator's
    /// physical stretch grasps use it.
    pub fn jaws(&self, force: Real) -> crate::Gripper {
        use crate::gripper::{Finger, GraspKind, GripperPart, Shape};
        let half = (self.insert_depth + Self::PIN_ABOVE_RIM) / 2.0;
        let pin = |name: &str, finger| GripperPart {
            name: name.into(),
            shape: Shape::Cylinder { radius: self.pin_diameter / 2.0, half_height: half },
            pose: binpick_core::Pose::translation(0.0, 0.0, -half),
            finger,
        };
        crate::Gripper {
            parts: vec![pin("left pin", Finger::Left), pin("right pin", Finger::Right)],
            opening: [self.spread_min, self.spread_max],
            kind: GraspKind::Internal,
            tolerance: 0.0,
            threat_weight: 0.0,
            margin: 0.0,
            force,
            seal: None,
        }
    }
}

impl Default for PistonSpec {
    /// binpick's default piston ([`PistonShape::default`]), 0.45 kg, μ 0.6.
    fn default() -> Self {
        Self {
            shape: PistonShape::default(),
            mass: default_mass(),
            friction: default_friction(),
            gripper: PinGripper::default(),
        }
    }
}

/// Mass, centre of mass and inertia of the piston (piston frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MassProperties {
    /// Kilograms.
    pub mass: Real,
    /// Centre of mass on the axis: its z in the piston frame, metres.
    pub com_z: Real,
    /// Moment of inertia about the axis, kg·m².
    pub inertia_axial: Real,
    /// Moment of inertia about a transverse axis through the centre of mass, kg·m².
    pub inertia_transverse: Real,
}

/// The force window of a push (module docs), newtons.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ForceWindow {
    /// Weight G = m·g.
    pub weight: Real,
    /// Smallest force that starts the piston tipping (about the shoulder edge, at rest).
    pub onset: Real,
    /// Smallest force that keeps it tipping quasi-statically all the way to the critical
    /// tilt (the largest over the path): the lower bound a slow push needs.
    pub lower: Real,
    /// Largest force a slow push may use before the belt's friction gives way: μ·G.
    pub upper: Real,
    /// Largest force before the pivot slips at the onset of a rigid-body tip (module docs);
    /// `None` when the pivot never slips (the push is high enough that tipping takes up the
    /// force) — provided μ·G exceeds the onset force.
    pub upper_dynamic: Option<Real>,
    /// The paper's lower bound, G/4.
    pub paper_lower: Real,
    /// The paper's upper bound, μ/(1 + μ)·G.
    pub paper_upper: Real,
    /// Tilt at which the centre of mass passes over the pivot, radians from lying.
    pub critical_angle: Real,
    /// Tilt at which the lower bound is needed, radians from lying.
    pub worst_angle: Real,
}

/// How a push is chosen (the cell's `[push]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PushOptions {
    /// Height of the pin tips above the belt, metres; `None` (default): the middle of the open
    /// end's rim annulus at its top, `2R − (R − r_c)/2`.
    pub push_height: Option<Real>,
    /// Relative uncertainty of the mass (default 0.1).
    pub mass_uncertainty: Real,
    /// Relative uncertainty of the belt friction (default 0.2).
    pub friction_uncertainty: Real,
    /// Height above the piston from which the pins come down, metres (default 0.05).
    pub clearance: Real,
    /// Lift after the grasp, metres (default 0.1).
    pub lift: Real,
}

impl Default for PushOptions {
    fn default() -> Self {
        Self { push_height: None, mass_uncertainty: 0.1, friction_uncertainty: 0.2, clearance: 0.05, lift: 0.1 }
    }
}

impl PushOptions {
    /// Checks the options.
    ///
    /// # Errors
    /// [`GraspError::InvalidParameter`] naming the bad one.
    pub fn validate(&self) -> Result<()> {
        let bad = |name, value, reason| Err(GraspError::InvalidParameter { name, value, reason });
        for (name, v) in
            [("mass_uncertainty", self.mass_uncertainty), ("friction_uncertainty", self.friction_uncertainty)]
        {
            if !(v.is_finite() && (0.0..0.9).contains(&v)) {
                return bad(name, v, "must be in [0, 0.9)");
            }
        }
        for (name, v) in [("clearance", self.clearance), ("lift", self.lift)] {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return bad(name, v, "must be in [0, 1] m");
            }
        }
        if let Some(h) = self.push_height {
            if !(h.is_finite() && h > 0.0 && h < 1.0) {
                return bad("push_height", h, "must be in (0, 1) m");
            }
        }
        Ok(())
    }
}

/// A piston on the belt as the vision sees it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BeltPiston {
    /// Centre of its footprint on the belt (x, y), metres.
    pub position: [Real; 2],
    /// Standing on its crown, the cavity open upwards.
    pub facing_up: bool,
    /// Lying: the direction of its axis on the belt, from the open end to the crown, radians
    /// from the belt's +x.
    pub axis_angle: Option<Real>,
}

/// A gripper pose on the way: the pins' midpoint at their tips, the direction across which
/// they spread (radians from the belt's +x), and their spread.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Waypoint {
    /// What the gripper does on its way here.
    pub name: &'static str,
    /// The pins' tips' midpoint, belt frame, metres.
    pub position: [Real; 3],
    /// The direction across the two pins, radians from the belt's +x.
    pub yaw: Real,
    /// Distance between the pins' centres, metres.
    pub spread: Real,
    /// Horizontal force the pins push with on the way here (a push), newtons; 0 otherwise.
    pub force: Real,
}

/// The push that stands a lying piston up.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PushPlan {
    /// Where the pins touch the rim first (belt frame).
    pub contact: [Real; 3],
    /// Push direction (unit, horizontal): along the axis towards the crown.
    pub direction: [Real; 3],
    /// The force to push with, newtons.
    pub force: Real,
    /// The window it was chosen in.
    pub window: ForceWindow,
    /// Horizontal travel of the pins during the push, metres.
    pub stroke: Real,
    /// Where the standing piston's axis will be.
    pub standing_position: [Real; 2],
    /// Gripper waypoints: above, down to the rim, the push.
    pub waypoints: Vec<Waypoint>,
}

/// The stretch grasp of a piston facing up.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StretchPlan {
    /// Distance between the pins' centres when they touch the cavity wall, metres.
    pub spread: Real,
    /// Spreading force per pin, newtons.
    pub force: Real,
    /// Gripper waypoints: above, in, spread, lift.
    pub waypoints: Vec<Waypoint>,
}

/// What to do with one piston.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "action", rename_all = "snake_case")]
pub enum PistonAction {
    /// It faces up: grasp it.
    StretchGrasp {
        /// The grasp.
        grasp: StretchPlan,
    },
    /// It lies: push it up, then grasp it where it will stand.
    PushThenStretchGrasp {
        /// The push.
        push: PushPlan,
        /// The grasp after it.
        grasp: StretchPlan,
    },
}

impl PistonSpec {
    /// Checks every size and the gripper.
    ///
    /// # Errors
    /// [`GraspError::Invalid`] naming the field.
    pub fn validate(&self) -> Result<()> {
        self.shape.validate().map_err(|e| match e {
            binpick_core::CoreError::InvalidParameter { name, value, reason } => {
                GraspError::invalid(name, format!("{value}: {reason}"))
            }
            other => GraspError::invalid("piston", other.to_string()),
        })?;
        let fields = [
            ("mass", self.mass),
            ("friction", self.friction),
            ("gripper.pin_diameter", self.gripper.pin_diameter),
            ("gripper.spread_min", self.gripper.spread_min),
            ("gripper.spread_max", self.gripper.spread_max),
            ("gripper.max_force", self.gripper.max_force),
            ("gripper.pin_friction", self.gripper.pin_friction),
            ("gripper.insert_depth", self.gripper.insert_depth),
            ("gripper.safety", self.gripper.safety),
        ];
        for (name, v) in fields {
            if !(v.is_finite() && v > 0.0) {
                return Err(GraspError::invalid(name, format!("{v}: must be finite and > 0")));
            }
        }
        let g = &self.gripper;
        if g.spread_min < g.pin_diameter {
            return Err(GraspError::invalid("gripper.spread_min", "closed pins would overlap (< pin_diameter)"));
        }
        if g.spread_max <= g.spread_min {
            return Err(GraspError::invalid("gripper.spread_max", "must exceed spread_min"));
        }
        if g.insert_depth >= self.shape.cavity_depth {
            return Err(GraspError::invalid("gripper.insert_depth", "must be less than the cavity's depth"));
        }
        if self.friction > 5.0 || g.pin_friction > 5.0 {
            return Err(GraspError::invalid("friction", "a friction coefficient above 5 is not physical"));
        }
        Ok(())
    }

    fn crown_radius(&self) -> Real {
        self.shape.radius - self.shape.crown_step
    }

    /// Solid pieces along the axis: (radius, z from, z to, sign) — skirt, crown band, cavity.
    fn pieces(&self) -> [(Real, Real, Real, Real); 3] {
        let h = self.shape.height;
        [
            (self.shape.radius, 0.0, h - self.shape.crown_height, 1.0),
            (self.crown_radius(), h - self.shape.crown_height, h, 1.0),
            (self.shape.cavity_radius, 0.0, self.shape.cavity_depth, -1.0),
        ]
    }

    /// Exact mass properties of the body (module docs) at the given mass.
    pub fn mass_properties(&self) -> MassProperties {
        let pieces = self.pieces();
        let vol = |r: Real, a: Real, b: Real| std::f64::consts::PI * r * r * (b - a);
        let volume: Real = pieces.iter().map(|&(r, a, b, s)| s * vol(r, a, b)).sum();
        let density = self.mass / volume;
        let com_z = pieces.iter().map(|&(r, a, b, s)| s * vol(r, a, b) * (a + b) / 2.0).sum::<Real>() / volume;
        let (mut ia, mut it) = (0.0, 0.0);
        for &(r, a, b, s) in &pieces {
            let m = s * density * vol(r, a, b);
            let l = b - a;
            ia += m * r * r / 2.0;
            it += m * (3.0 * r * r + l * l) / 12.0 + m * ((a + b) / 2.0 - com_z).powi(2);
        }
        MassProperties { mass: self.mass, com_z, inertia_axial: ia, inertia_transverse: it }
    }

    /// The centre of mass's distance from the crown face, metres.
    pub fn com_from_crown(&self) -> Real {
        self.shape.height - self.mass_properties().com_z
    }

    /// The axis (crown to open end, belt frame) tilted by θx about x and θy about y.
    pub fn axis(theta_x: Real, theta_y: Real) -> Vector3 {
        Vector3::new(theta_y.sin() * theta_x.cos(), -theta_x.sin(), theta_x.cos() * theta_y.cos())
    }

    /// The paper's g(θx, θy) = d: the height of the crown face's centre above the belt when
    /// the piston rests on it with its axis (crown to open end) [`PistonSpec::axis`] (module docs).
    pub fn support_distance(&self, theta_x: Real, theta_y: Real) -> Real {
        let a = Self::axis(theta_x, theta_y);
        let s = (1.0 - a.z * a.z).max(0.0).sqrt();
        // Rim circles: (distance from the crown face along the axis, radius).
        let rims = [
            (0.0, self.crown_radius()),
            (self.shape.crown_height, self.crown_radius()),
            (self.shape.crown_height, self.shape.radius),
            (self.shape.height, self.shape.radius),
        ];
        rims.iter().map(|&(t, r)| r * s - t * a.z).fold(Real::NEG_INFINITY, Real::max)
    }

    /// Height of the centre of mass above the belt in the same resting pose.
    pub fn centre_height(&self, theta_x: Real, theta_y: Real) -> Real {
        self.support_distance(theta_x, theta_y) + self.com_from_crown() * Self::axis(theta_x, theta_y).z
    }

    /// The default push height: the middle of the open end's rim annulus at its top.
    pub fn default_push_height(&self) -> Real {
        2.0 * self.shape.radius - (self.shape.radius - self.shape.cavity_radius) / 2.0
    }

    /// The horizontal force needed to keep tipping at tilt `phi` with the pins' tips at
    /// `push_height` (module docs); `None` once the centre of mass is past the pivot (it
    /// falls upright by itself), infinite where the pins cannot tip it (they would slip
    /// over the top).
    pub fn tipping_force(&self, push_height: Real, phi: Real) -> Option<Real> {
        let (r, h) = (self.shape.radius, self.shape.height);
        let xg = self.com_from_crown();
        // The profile through the axis: x from the crown face towards the open end, z up
        // from the skirt's lowest line.
        let (c, s) = (phi.cos(), phi.sin());
        let turn = |x: Real, z: Real| (x * c - z * s, x * s + z * c);
        let outline = [
            (0.0, self.shape.crown_step),
            (0.0, 2.0 * r - self.shape.crown_step),
            (self.shape.crown_height, 0.0),
            (self.shape.crown_height, 2.0 * r),
            (h, 0.0),
            (h, 2.0 * r),
        ];
        // Pivot: the lowest point (the one nearest the crown among ties).
        let turned: Vec<(Real, Real)> = outline.iter().map(|&(x, z)| turn(x, z)).collect();
        let low = turned.iter().map(|p| p.1).fold(Real::INFINITY, Real::min);
        let pivot = turned.iter().filter(|p| p.1 <= low + 1e-9).copied().fold((Real::INFINITY, 0.0), |a, p| {
            if p.0 < a.0 {
                p
            } else {
                a
            }
        });
        let lift = -low;
        let g = turn(xg, r);
        let arm_g = g.0 - pivot.0;
        if arm_g <= 0.0 {
            return None;
        }
        let weight = self.mass * GRAVITY;
        // The open end's face: body x = h. The tips at world height push_height meet it at
        // body z* (measured from the skirt's lowest line).
        let z_star = (push_height - lift - h * s) / c;
        let arm = if z_star >= r + self.shape.cavity_radius && z_star <= 2.0 * r {
            let contact = (h * c - z_star * s, push_height);
            (contact.1 - (pivot.1 + lift)) - (contact.0 - pivot.0) * s / c
        } else if z_star < r + self.shape.cavity_radius {
            // Past the rim's inner edge: the pins' sides press on it horizontally.
            let k = turn(h, r + self.shape.cavity_radius);
            (k.1 + lift) - (pivot.1 + lift)
        } else {
            0.0
        };
        if arm <= 0.0 {
            return Some(Real::INFINITY);
        }
        Some(weight * arm_g / arm)
    }

    /// The force window of a push at `push_height` (module docs).
    pub fn force_window(&self, push_height: Real) -> ForceWindow {
        let weight = self.mass * GRAVITY;
        let (mut lower, mut worst, mut critical) = (0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let steps = 900;
        for i in 0..=steps {
            let phi = std::f64::consts::FRAC_PI_2 * i as Real / steps as Real;
            match self.tipping_force(push_height, phi) {
                Some(f) => {
                    if f > lower {
                        (lower, worst) = (f, phi);
                    }
                }
                None => {
                    critical = phi;
                    break;
                }
            }
        }
        let mu = self.friction;
        // The onset: at rest on the shoulder edge, the centre of mass a ahead of it (towards
        // the open end) and b = R above it. A tip with angular acceleration α needs friction
        // f = F − m·α·b and gets N = G + m·α·a, with α = (F·z_p − G·a) / I_pivot; the pivot
        // holds while f ≤ μ·N.
        let mp = self.mass_properties();
        let a = self.com_from_crown() - self.shape.crown_height;
        let b = self.shape.radius;
        let onset = weight * a / push_height;
        let i_pivot = mp.inertia_transverse + self.mass * (a * a + b * b);
        let k = self.mass * (b + mu * a) / i_pivot;
        let upper_dynamic = if onset > mu * weight {
            // It slides before it starts to tip.
            Some(mu * weight)
        } else if k * push_height < 1.0 {
            Some(weight * (mu - k * a) / (1.0 - k * push_height))
        } else {
            None
        };
        ForceWindow {
            weight,
            onset,
            lower: lower.max(onset),
            upper: mu * weight,
            upper_dynamic,
            paper_lower: weight / 4.0,
            paper_upper: mu / (1.0 + mu) * weight,
            critical_angle: critical,
            worst_angle: worst,
        }
    }

    /// The stretch grasp of a piston standing at `position` (belt frame), pins spreading across
    /// `yaw`.
    ///
    /// # Errors
    /// [`GraspError::Invalid`] when the pins cannot reach the wall or cannot hold the weight.
    pub fn plan_stretch(&self, position: [Real; 2], yaw: Real, o: &PushOptions) -> Result<StretchPlan> {
        let g = &self.gripper;
        let pin_r = g.pin_diameter / 2.0;
        let spread = 2.0 * (self.shape.cavity_radius - pin_r);
        if spread > g.spread_max || spread < g.spread_min {
            return Err(GraspError::invalid(
                "gripper.spread_max",
                format!(
                    "the pins touch the cavity wall {:.1} mm apart, outside the spread range {:.1}-{:.1} mm",
                    spread * 1e3,
                    g.spread_min * 1e3,
                    g.spread_max * 1e3
                ),
            ));
        }
        // Two pins, each with friction μ_p·F against the wall, hold the weight with the margin.
        let force = g.safety * self.mass * GRAVITY / (2.0 * g.pin_friction);
        if force > g.max_force {
            return Err(GraspError::invalid(
                "gripper.max_force",
                format!(
                    "{:.1} N per pin is needed to hold {:.2} kg, the gripper gives {:.1} N",
                    force, self.mass, g.max_force
                ),
            ));
        }
        let top = self.shape.height;
        let [x, y] = position;
        let wp = |name, z: Real, spread: Real| Waypoint { name, position: [x, y, z], yaw, spread, force: 0.0 };
        Ok(StretchPlan {
            spread,
            force,
            waypoints: vec![
                wp("above the cavity", top + o.clearance, g.spread_min),
                wp("pins in the cavity", top - g.insert_depth, g.spread_min),
                wp("spread to the wall", top - g.insert_depth, spread),
                wp("lift", top - g.insert_depth + o.lift, spread),
            ],
        })
    }

    /// The push that stands a lying piston up (module docs).
    ///
    /// # Errors
    /// [`GraspError::Invalid`] when the window, shrunk by the uncertainties, is empty.
    pub fn plan_push(&self, position: [Real; 2], axis_angle: Real, o: &PushOptions) -> Result<PushPlan> {
        let z_p = o.push_height.unwrap_or_else(|| self.default_push_height());
        if !(z_p > self.shape.radius + self.shape.cavity_radius && z_p < 2.0 * self.shape.radius) {
            return Err(GraspError::invalid(
                "push_height",
                format!(
                    "{z_p} m: the pins must touch the open end's rim annulus, between {:.4} and {:.4} m",
                    self.shape.radius + self.shape.cavity_radius,
                    2.0 * self.shape.radius
                ),
            ));
        }
        let window = self.force_window(z_p);
        let lo = window.lower * (1.0 + o.mass_uncertainty);
        // The slow push's friction bound (and the rigid-body one where that is lower), for the
        // least friction and mass the uncertainties allow.
        let slide = window.upper_dynamic.map_or(window.upper, |d| d.min(window.upper));
        let hi = slide * (1.0 - o.friction_uncertainty) * (1.0 - o.mass_uncertainty);
        if !(lo < hi) {
            return Err(GraspError::invalid(
                "friction",
                format!(
                    "no push force works for every mass within ±{:.0} % and friction within ±{:.0} %: needs more than {:.2} N and less than {:.2} N",
                    o.mass_uncertainty * 100.0,
                    o.friction_uncertainty * 100.0,
                    lo,
                    hi
                ),
            ));
        }
        let force = (lo * hi).sqrt();
        let u = Vector3::new(axis_angle.cos(), axis_angle.sin(), 0.0);
        let c = Point3::new(position[0], position[1], 0.0);
        let pin_r = self.gripper.pin_diameter / 2.0;
        let h = self.shape.height;
        let open_end = c - u * (h / 2.0);
        let start = open_end - u * (pin_r + 0.0005);
        // Standing on its crown, the axis is a crown radius beyond the crown's rim.
        let standing = c + u * (h / 2.0 + self.crown_radius());
        let stroke = (standing - start).dot(&u);
        let across = axis_angle + std::f64::consts::FRAC_PI_2;
        let spread = self.gripper.spread_min;
        let wp = |name, p: Point3, z: Real, force: Real| Waypoint {
            name,
            position: [p.x, p.y, z],
            yaw: across,
            spread,
            force,
        };
        let contact = open_end + Vector3::new(0.0, 0.0, z_p);
        Ok(PushPlan {
            contact: [contact.x, contact.y, contact.z],
            direction: [u.x, u.y, 0.0],
            force,
            window,
            stroke,
            standing_position: [standing.x, standing.y],
            waypoints: vec![
                wp("above the open end", start, 2.0 * self.shape.radius + o.clearance, 0.0),
                wp("pins down before the rim", start, z_p, 0.0),
                wp("push to where the piston will stand", standing, z_p, force),
            ],
        })
    }

    /// The action for one piston.
    ///
    /// # Errors
    /// As [`PistonSpec::plan_push`] and [`PistonSpec::plan_stretch`]; a lying piston without an
    /// axis direction.
    pub fn plan(&self, p: &BeltPiston, o: &PushOptions) -> Result<PistonAction> {
        o.validate()?;
        if p.facing_up {
            return Ok(PistonAction::StretchGrasp { grasp: self.plan_stretch(p.position, 0.0, o)? });
        }
        let angle = p
            .axis_angle
            .ok_or_else(|| GraspError::invalid("axis_angle", "a piston facing forwards needs its axis direction"))?;
        let push = self.plan_push(p.position, angle, o)?;
        let grasp = self.plan_stretch(push.standing_position, angle + std::f64::consts::FRAC_PI_2, o)?;
        Ok(PistonAction::PushThenStretchGrasp { push, grasp })
    }
}

/// A piston's footprint on the belt: a disc (standing) or a rectangle (lying).
fn footprint_distance(spec: &PistonSpec, p: &BeltPiston, q: [Real; 2]) -> Real {
    let (dx, dy) = (q[0] - p.position[0], q[1] - p.position[1]);
    match (p.facing_up, p.axis_angle) {
        (false, Some(a)) => {
            // Along and across the axis: a rectangle height × 2R.
            let (c, s) = (a.cos(), a.sin());
            let (u, v) =
                ((dx * c + dy * s).abs() - spec.shape.height / 2.0, (-dx * s + dy * c).abs() - spec.shape.radius);
            let outside = (u.max(0.0)).hypot(v.max(0.0));
            if outside > 0.0 {
                outside
            } else {
                u.max(v)
            }
        }
        _ => dx.hypot(dy) - spec.shape.radius,
    }
}

/// Whether the push `push` of one piston would run into another of `others`: the pins'
/// path from their start to where the piston will stand, and the standing piston's disc,
/// with a margin, against the others' footprints.
pub fn push_blocked(spec: &PistonSpec, push: &PushPlan, others: &[BeltPiston], margin: Real) -> bool {
    let start = push.waypoints[1].position;
    let end = push.standing_position;
    let pin_reach = spec.gripper.spread_min / 2.0 + spec.gripper.pin_diameter / 2.0;
    others.iter().any(|o| {
        // The standing piston.
        if footprint_distance(spec, o, end) < spec.shape.radius + margin {
            return true;
        }
        // The pins on their way.
        (0..=20).any(|k| {
            let t = k as Real / 20.0;
            let q = [start[0] + (end[0] - start[0]) * t, start[1] + (end[1] - start[1]) * t];
            footprint_distance(spec, o, q) < pin_reach + margin
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn piston_files_read_flat_take_defaults_and_refuse_unknown_fields() {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../samples/piston.toml")).unwrap();
        let spec: PistonSpec = toml::from_str(&text).unwrap();
        assert_eq!(spec, PistonSpec::default());
        // The simulator's file (sizes and segments only): the rest are defaults.
        let sim: PistonSpec = toml::from_str("radius = 0.05\nsegments = 64\n").unwrap();
        assert_eq!(sim.shape.radius, 0.05);
        assert_eq!(sim.shape.height, PistonShape::default().height);
        assert_eq!(sim.gripper, PinGripper::default());
        // A round trip writes the same file.
        let again: PistonSpec = toml::from_str(&toml::to_string(&spec).unwrap()).unwrap();
        assert_eq!(again, spec);
        for bad in ["radus = 0.05\n", "[gripper]\nmax_forse = 3.0\n"] {
            let e = toml::from_str::<PistonSpec>(bad).unwrap_err().to_string();
            assert!(e.contains("unknown field"), "{bad}: {e}");
        }
    }

    #[test]
    fn mass_properties_of_a_solid_cylinder_are_closed_form() {
        // No cavity to speak of, no crown band: a uniform cylinder.
        let shape = PistonShape { crown_step: 0.0, cavity_radius: 1e-6, cavity_depth: 1e-6, ..PistonShape::default() };
        let p = PistonSpec { shape, ..PistonSpec::default() };
        let m = p.mass_properties();
        let (r, h) = (p.shape.radius, p.shape.height);
        assert!((m.com_z - h / 2.0).abs() < 1e-9);
        assert!((m.inertia_axial - p.mass * r * r / 2.0).abs() < 1e-9);
        assert!((m.inertia_transverse - p.mass * (3.0 * r * r + h * h) / 12.0).abs() < 1e-9);
        // A hollow skirt puts the centre of mass towards the crown.
        assert!(PistonSpec::default().com_from_crown() < h / 2.0 - 0.005);
    }

    #[test]
    fn the_surface_has_its_minimum_standing_on_the_crown() {
        let p = PistonSpec::default();
        assert!(p.support_distance(0.0, 0.0).abs() < 1e-12);
        let mut min = (Real::INFINITY, 0.0, 0.0);
        for i in -30..=30 {
            for j in -30..=30 {
                let (tx, ty) = (i as Real * 0.05, j as Real * 0.05);
                let d = p.support_distance(tx, ty);
                assert!(d >= -1e-12);
                if d < min.0 {
                    min = (d, tx, ty);
                }
            }
        }
        assert_eq!((min.1, min.2), (0.0, 0.0));
        // Lying: d is the crown's radius; a small tilt t: (R − step)·sin t.
        let half = std::f64::consts::FRAC_PI_2;
        assert!((p.support_distance(half, 0.0) - p.shape.radius).abs() < 1e-9);
        assert!((p.support_distance(0.0, 0.1) - (p.shape.radius - p.shape.crown_step) * 0.1f64.sin()).abs() < 1e-12);
        // The centre of mass must climb a barrier between lying and standing.
        let lying = p.centre_height(0.0, half);
        let barrier = (0..=90).map(|k| p.centre_height(0.0, k as Real * half / 90.0)).fold(0.0, Real::max);
        assert!((lying - p.shape.radius).abs() < 1e-9);
        assert!(barrier > lying + 0.001 && p.centre_height(0.0, 0.0) < lying);
    }

    #[test]
    fn the_window_matches_the_closed_form_at_the_start() {
        let p = PistonSpec::default();
        let z_p = p.default_push_height();
        // At φ = 0 the pivot is the shoulder edge and the push acts at the tip height.
        let f0 = p.tipping_force(z_p, 0.0).unwrap();
        let expect = p.mass * GRAVITY * (p.com_from_crown() - p.shape.crown_height) / z_p;
        assert!((f0 - expect).abs() < 1e-9, "{f0} vs {expect}");
        let w = p.force_window(z_p);
        assert!(w.lower >= f0 && w.lower < w.upper);
        assert!((w.upper - p.friction * w.weight).abs() < 1e-12);
        // The centre of mass passes over the crown's rim at atan(x_g / (R − step)).
        let crit = (p.com_from_crown() / (p.shape.radius - p.shape.crown_step)).atan();
        assert!((w.critical_angle - crit).abs() < 0.01, "{} vs {crit}", w.critical_angle);
        // The paper's bounds for comparison.
        assert!((w.paper_lower - w.weight / 4.0).abs() < 1e-12);
        assert!(w.paper_upper < w.upper);
    }

    #[test]
    fn plans_push_towards_the_crown_then_grasp_where_it_stands() {
        let p = PistonSpec::default();
        let o = PushOptions::default();
        let lying = BeltPiston { position: [0.1, -0.05], facing_up: false, axis_angle: Some(0.5) };
        let PistonAction::PushThenStretchGrasp { push, grasp } = p.plan(&lying, &o).unwrap() else {
            panic!("a lying piston needs a push")
        };
        assert!(push.force > push.window.lower * 1.1 && push.force < push.window.upper * 0.72);
        let d = Vector3::from(push.direction);
        assert!((d - Vector3::new(0.5f64.cos(), 0.5f64.sin(), 0.0)).norm() < 1e-12);
        // The grasp happens where the push ends.
        let end = push.waypoints.last().unwrap().position;
        let g0 = grasp.waypoints[0].position;
        assert!((end[0] - g0[0]).hypot(end[1] - g0[1]) < 1e-12);
        assert!((grasp.spread - 2.0 * (p.shape.cavity_radius - p.gripper.pin_diameter / 2.0)).abs() < 1e-12);
        let up = BeltPiston { position: [0.0, 0.0], facing_up: true, axis_angle: None };
        assert!(matches!(p.plan(&up, &o).unwrap(), PistonAction::StretchGrasp { .. }));
        // Too little friction for the uncertainties: no push.
        let slippery = PistonSpec { friction: 0.3, ..p };
        assert!(slippery.plan(&lying, &o).is_err());
        // A gripper too weak to hold it.
        let weak = PistonSpec { gripper: PinGripper { max_force: 1.0, ..p.gripper }, ..p };
        assert!(weak.plan(&up, &o).is_err());
        assert!(PistonSpec { shape: PistonShape { cavity_radius: 0.05, ..p.shape }, ..p }.validate().is_err());
        // A piston standing where this one would land blocks the push; one behind it does not.
        let PistonAction::PushThenStretchGrasp { push, .. } = p.plan(&lying, &o).unwrap() else { unreachable!() };
        let at = |x: [Real; 2]| BeltPiston { position: x, facing_up: true, axis_angle: None };
        assert!(push_blocked(&p, &push, &[at(push.standing_position)], 0.005));
        let behind = [0.1 - 0.2 * 0.5f64.cos(), -0.05 - 0.2 * 0.5f64.sin()];
        assert!(!push_blocked(&p, &push, &[at(behind)], 0.005));
        assert!(PistonSpec { mass: Real::NAN, ..p }.validate().is_err());
    }
}
