//! Grippers as convex parts, and the key grasp frames of a part (section IV.A of the
//! bin-picking paper).
//!
//! The gripper frame is the tool centre point's: z is the approach direction (from the
//! gripper towards the part), x the direction the fingers open along. Finger parts are given
//! for the closed gripper and move by ∓opening/2 along x (left fingers towards −x, right
//! towards +x); the palm and the flange stay. All lengths are metres, angles radians, poses
//! `position` + `rpy` (roll, pitch, yaw about fixed x, y, z: R = Rz·Ry·Rx).

use binpick_core::{Point3, Pose, Real, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{GraspError, Result};

/// A convex solid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A box with these half extents.
    Cuboid {
        /// Half extents along its x, y, z.
        half: Vector3,
    },
    /// A cylinder about its z axis.
    Cylinder {
        /// Radius.
        radius: Real,
        /// Half its length.
        half_height: Real,
    },
}

/// Which way a part moves when the gripper opens.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Finger {
    /// It does not (palm, flange).
    #[default]
    None,
    /// Towards −x.
    Left,
    /// Towards +x.
    Right,
}

impl Finger {
    /// How far along x a part of this finger sits from its closed place at `opening`.
    pub fn offset(self, opening: Real) -> Real {
        match self {
            Finger::None => 0.0,
            Finger::Left => -opening / 2.0,
            Finger::Right => opening / 2.0,
        }
    }
}

/// One convex part of a gripper.
#[derive(Debug, Clone, PartialEq)]
pub struct GripperPart {
    /// Its name (for messages).
    pub name: String,
    /// Its solid.
    pub shape: Shape,
    /// Its pose in the gripper frame (closed gripper).
    pub pose: Pose,
    /// How it moves with the opening.
    pub finger: Finger,
}

/// How the gripper holds a part.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GraspKind {
    /// Fingers close on the part from outside (parallel jaw).
    #[default]
    External,
    /// Fingers spread inside a cavity (stretch grasp).
    Internal,
    /// A suction cup seals on a face of the part ([`Seal`]); nothing opens.
    Suction,
}

/// A suction cup's seal: the disc of `radius` about the TCP in its z = 0 plane (the cup's lip)
/// must lie on the part's surface, within `flatness` of a plane, for the vacuum to hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seal {
    /// The lip's radius, metres.
    pub radius: Real,
    /// How far the surface under the lip may stray from a plane (what the cup's bellows take
    /// up, with the sensor's noise), metres.
    pub flatness: Real,
}

/// A gripper.
#[derive(Debug, Clone, PartialEq)]
pub struct Gripper {
    /// Its convex parts.
    pub parts: Vec<GripperPart>,
    /// Smallest and largest finger opening.
    pub opening: [Real; 2],
    /// External or internal grasps.
    pub kind: GraspKind,
    /// Penalty volume that still counts as free, m³ (sensor noise, chamfered fingers).
    pub tolerance: Real,
    /// Weight of threat (occluded) volume in the penalty.
    pub threat_weight: Real,
    /// Safety margin, metres: planning grows every part by it (the sensor's noise, the
    /// localisation's error), so that a pose within the tolerance keeps clear of the real
    /// surfaces.
    pub margin: Real,
    /// The fingers' closing force, newtons (the simulator's physical picks squeeze with it);
    /// a suction cup's holding force (vacuum times the lip's area).
    pub force: Real,
    /// A suction cup's seal (`Some` exactly when `kind` is [`GraspKind::Suction`]).
    pub seal: Option<Seal>,
}

impl Gripper {
    /// The parallel jaws of `samples/gripper.toml` without its flange: two 6 x 12 x 40 mm
    /// fingers (closed at x = ±3 mm, the TCP between their tips) on a 100 x 30 x 20 mm palm
    /// 40 mm behind the TCP; opening 0 to 90 mm, 40 N, 1.5 mm margin.
    pub fn sample_jaws() -> Gripper {
        let cuboid = |name: &str, half: [Real; 3], at: [Real; 3], finger| GripperPart {
            name: name.into(),
            shape: Shape::Cuboid { half: Vector3::from(half) },
            pose: Pose::translation(at[0], at[1], at[2]),
            finger,
        };
        Gripper {
            parts: vec![
                cuboid("left finger", [0.003, 0.006, 0.02], [-0.003, 0.0, -0.02], Finger::Left),
                cuboid("right finger", [0.003, 0.006, 0.02], [0.003, 0.0, -0.02], Finger::Right),
                cuboid("palm", [0.05, 0.015, 0.01], [0.0, 0.0, -0.05], Finger::None),
            ],
            opening: [0.0, 0.09],
            kind: GraspKind::External,
            tolerance: 1e-9,
            threat_weight: 0.5,
            margin: 0.0015,
            force: 40.0,
            seal: None,
        }
    }

    /// The suction gripper of `samples/suction.toml`: a 10 mm bellows cup (5 mm lip radius,
    /// 10 mm tall, its lip at the TCP) on an 8 mm tube 80 mm long and a 60 mm flange behind
    /// it; 4.5 N of hold (−60 kPa on the lip's 79 mm²), a lip that takes 1.5 mm out of plane,
    /// 1.5 mm margin.
    pub fn sample_suction() -> Gripper {
        let cylinder = |name: &str, radius: Real, half_height: Real, z: Real| GripperPart {
            name: name.into(),
            shape: Shape::Cylinder { radius, half_height },
            pose: Pose::translation(0.0, 0.0, z),
            finger: Finger::None,
        };
        Gripper {
            parts: vec![
                cylinder("cup", 0.005, 0.005, -0.005),
                cylinder("tube", 0.004, 0.04, -0.05),
                cylinder("flange", 0.03, 0.02, -0.11),
            ],
            opening: [0.0, 0.0],
            kind: GraspKind::Suction,
            tolerance: 1e-9,
            threat_weight: 0.5,
            margin: 0.0015,
            force: 4.5,
            seal: Some(Seal { radius: 0.005, flatness: 0.0015 }),
        }
    }

    /// Where the gripper is planned relative to its grasp pose: a suction cup stands back
    /// along its approach by the margin it is grown by and half the seal's flatness, so that
    /// the grown cup's lip stops short of the face it seals on (that face is the target, not
    /// an obstacle; the sensor's noise on it is well under half the flatness) while anything
    /// rising more than that above the face within the grown cup's reach is in the way;
    /// other grippers are planned at the grasp pose itself. (Of the gripper before
    /// [`Gripper::grown`], which sets the margin to zero.)
    pub fn standoff(&self) -> Pose {
        match self.seal {
            Some(seal) if self.kind == GraspKind::Suction => {
                Pose::translation(0.0, 0.0, -(self.margin + 0.5 * seal.flatness))
            }
            _ => Pose::identity(),
        }
    }

    /// The gripper with every part grown by its margin.
    pub fn grown(&self) -> Gripper {
        let m = self.margin;
        let parts = self
            .parts
            .iter()
            .map(|p| GripperPart {
                shape: match p.shape {
                    Shape::Cuboid { half } => Shape::Cuboid { half: half.add_scalar(m) },
                    Shape::Cylinder { radius, half_height } => {
                        Shape::Cylinder { radius: radius + m, half_height: half_height + m }
                    }
                },
                ..p.clone()
            })
            .collect();
        Gripper { parts, margin: 0.0, ..self.clone() }
    }
}

impl Gripper {
    /// The edges of every part's bounding box at `pose` (`T_x_tcp`) and `opening`, in frame
    /// x: what an overlay draws of the gripper.
    pub fn outline(&self, pose: &Pose, opening: Real) -> Vec<(Point3, Point3)> {
        const EDGES: [(usize, usize); 12] =
            [(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7), (0, 4), (1, 5), (2, 6), (3, 7)];
        let mut out = Vec::with_capacity(12 * self.parts.len());
        for part in &self.parts {
            let c = part.hull_corners(&(pose * part.pose_at(opening)));
            out.extend(EDGES.iter().map(|&(a, b)| (c[a], c[b])));
        }
        out
    }
}

impl GripperPart {
    /// The part's pose in the gripper frame at an opening.
    pub fn pose_at(&self, opening: Real) -> Pose {
        Pose::from_parts(Translation3::new(self.finger.offset(opening), 0.0, 0.0), UnitQuaternion::identity())
            * self.pose
    }

    /// The entry and exit distances along the ray `o + t·d` through the part placed at
    /// `pose` (the part frame in the ray's frame); `None` when it misses.
    #[inline]
    pub fn ray_interval(&self, pose_inv: &Pose, o: &Point3, d: &Vector3) -> Option<(Real, Real)> {
        self.local_interval(&(pose_inv * o), &(pose_inv * d))
    }

    /// [`Self::ray_interval`] for a ray already in the part's frame.
    #[inline]
    pub fn local_interval(&self, lo: &Point3, ld: &Vector3) -> Option<(Real, Real)> {
        let (lo, ld) = (*lo, *ld);
        match self.shape {
            Shape::Cuboid { half } => {
                let (mut t0, mut t1) = (Real::NEG_INFINITY, Real::INFINITY);
                for k in 0..3 {
                    if ld[k].abs() < 1e-15 {
                        if lo[k].abs() > half[k] {
                            return None;
                        }
                        continue;
                    }
                    let inv = 1.0 / ld[k];
                    let (a, b) = ((-half[k] - lo[k]) * inv, (half[k] - lo[k]) * inv);
                    let (a, b) = if a < b { (a, b) } else { (b, a) };
                    t0 = t0.max(a);
                    t1 = t1.min(b);
                    if t0 > t1 {
                        return None;
                    }
                }
                Some((t0, t1))
            }
            Shape::Cylinder { radius, half_height } => {
                // Caps.
                let (mut t0, mut t1) = if ld.z.abs() < 1e-15 {
                    if lo.z.abs() > half_height {
                        return None;
                    }
                    (Real::NEG_INFINITY, Real::INFINITY)
                } else {
                    let (a, b) = ((-half_height - lo.z) / ld.z, (half_height - lo.z) / ld.z);
                    if a < b {
                        (a, b)
                    } else {
                        (b, a)
                    }
                };
                // Side: (ox + t dx)² + (oy + t dy)² = r².
                let a = ld.x * ld.x + ld.y * ld.y;
                let b = 2.0 * (lo.x * ld.x + lo.y * ld.y);
                let c = lo.x * lo.x + lo.y * lo.y - radius * radius;
                if a < 1e-15 {
                    if c > 0.0 {
                        return None;
                    }
                } else {
                    let disc = b * b - 4.0 * a * c;
                    if disc < 0.0 {
                        return None;
                    }
                    let s = disc.sqrt();
                    t0 = t0.max((-b - s) / (2.0 * a));
                    t1 = t1.min((-b + s) / (2.0 * a));
                }
                (t0 <= t1).then_some((t0, t1))
            }
        }
    }

    /// Whether a point in the part's own frame lies inside its solid.
    pub fn contains(&self, p: &Point3) -> bool {
        match self.shape {
            Shape::Cuboid { half } => p.x.abs() <= half.x && p.y.abs() <= half.y && p.z.abs() <= half.z,
            Shape::Cylinder { radius, half_height } => {
                p.z.abs() <= half_height && p.x * p.x + p.y * p.y <= radius * radius
            }
        }
    }

    /// The corners of a box that holds the part, in the frame `pose` places it in.
    pub fn hull_corners(&self, pose: &Pose) -> [Point3; 8] {
        let h = match self.shape {
            Shape::Cuboid { half } => half,
            Shape::Cylinder { radius, half_height } => Vector3::new(radius, radius, half_height),
        };
        std::array::from_fn(|i| {
            pose * Point3::new(
                if i & 1 == 0 { -h.x } else { h.x },
                if i & 2 == 0 { -h.y } else { h.y },
                if i & 4 == 0 { -h.z } else { h.z },
            )
        })
    }

    /// The part's volume, m³.
    pub fn volume(&self) -> Real {
        match self.shape {
            Shape::Cuboid { half } => 8.0 * half.x * half.y * half.z,
            Shape::Cylinder { radius, half_height } => std::f64::consts::PI * radius * radius * 2.0 * half_height,
        }
    }
}

/// A degree of freedom of a key grasp frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dof {
    /// Translation along or rotation about `axis`.
    pub kind: DofKind,
    /// Unit axis in the KGF's frame.
    pub axis: Vector3,
    /// A point of a rotation's axis, in the KGF's frame (its origin by default).
    pub origin: Vector3,
    /// Smallest value (metres or radians).
    pub min: Real,
    /// Largest value.
    pub max: Real,
    /// Step.
    pub step: Real,
}

/// Translation or rotation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum DofKind {
    /// Along the axis, metres.
    Translation,
    /// About the axis, radians.
    Rotation,
}

impl Dof {
    /// The number of values from `min` to `max` in steps of `step`.
    pub fn steps(&self) -> usize {
        ((self.max - self.min) / self.step + 1e-9).floor() as usize + 1
    }

    /// The `k`-th value.
    pub fn value(&self, k: usize) -> Real {
        self.min + k as Real * self.step
    }

    /// The motion of the value `v` in the KGF frame.
    pub fn motion(&self, v: Real) -> Pose {
        match self.kind {
            DofKind::Translation => Pose::from_parts(Translation3::from(self.axis * v), UnitQuaternion::identity()),
            DofKind::Rotation => {
                let r = UnitQuaternion::from_scaled_axis(self.axis * v);
                Pose::from_parts(Translation3::from(self.origin - r * self.origin), r)
            }
        }
    }
}

/// A key grasp frame: a TCP pose relative to the part, the freedoms around it, the finger
/// opening, and a priority (lower first among equals).
#[derive(Debug, Clone, PartialEq)]
pub struct Kgf {
    /// Its name.
    pub name: String,
    /// `T_part_tcp` at the nominal pose.
    pub base: Pose,
    /// Its degrees of freedom (at most two are searched jointly).
    pub dofs: Vec<Dof>,
    /// Finger opening at the approach, metres.
    pub opening: Real,
    /// Priority: lower is preferred when penalties tie.
    pub priority: i32,
}

// ---- file forms ----

fn pose_of(position: [Real; 3], rpy: [Real; 3]) -> Pose {
    Pose::from_parts(
        Translation3::new(position[0], position[1], position[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

fn finite(what: &str, v: &[Real]) -> Result<()> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(GraspError::invalid(what, "must be finite numbers"))
    }
}

/// `gripper.toml` as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GripperFile {
    /// `external`, `internal` or `suction`.
    #[serde(default)]
    pub kind: GraspKind,
    /// [min, max] finger opening, metres (none for a suction gripper).
    #[serde(default)]
    pub opening: Option<[Real; 2]>,
    /// Penalty volume that counts as free, m³.
    #[serde(default = "default_tolerance")]
    pub tolerance: Real,
    /// Weight of threat volume.
    #[serde(default = "default_threat_weight")]
    pub threat_weight: Real,
    /// Safety margin, metres.
    #[serde(default = "default_margin")]
    pub margin: Real,
    /// Closing force, newtons (default 40); a suction cup's holding force.
    #[serde(default = "default_force")]
    pub force: Real,
    /// A suction cup's seal (`[seal]`, required for `kind = "suction"`).
    #[serde(default)]
    pub seal: Option<SealFile>,
    /// The parts.
    pub parts: Vec<PartFile>,
}

/// `[seal]` of a suction gripper.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SealFile {
    /// The cup's lip radius, metres.
    pub radius: Real,
    /// How far the surface under the lip may stray from a plane, metres (default 1.5 mm).
    #[serde(default = "default_flatness")]
    pub flatness: Real,
}

fn default_flatness() -> Real {
    0.0015
}

fn default_tolerance() -> Real {
    // 1 mm³ of the grown gripper: noise, not contact. (10 mm³ let a finger's corner sink the
    // whole margin into a part: measured with `grasp_eval`, grasps then passed 0–0.6 mm from
    // true parts despite a 1.5 mm margin.)
    1e-9
}

fn default_force() -> Real {
    // A small electric parallel gripper's (20–140 N is the range of the common ones).
    40.0
}

fn default_threat_weight() -> Real {
    0.5
}

fn default_margin() -> Real {
    0.002
}

/// One `[[parts]]` entry.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartFile {
    /// Name (default `parts[i]`).
    #[serde(default)]
    pub name: Option<String>,
    /// `cuboid` or `cylinder`.
    pub shape: String,
    /// Cuboid half extents.
    #[serde(default)]
    pub half: Option<[Real; 3]>,
    /// Cylinder radius.
    #[serde(default)]
    pub radius: Option<Real>,
    /// Cylinder half length.
    #[serde(default)]
    pub half_height: Option<Real>,
    /// Position in the gripper frame.
    #[serde(default)]
    pub position: [Real; 3],
    /// Orientation (roll, pitch, yaw).
    #[serde(default)]
    pub rpy: [Real; 3],
    /// `left`, `right` or `none`.
    #[serde(default)]
    pub finger: Finger,
}

impl GripperFile {
    /// Checks and converts.
    ///
    /// # Errors
    /// [`GraspError::Invalid`] naming the entry: no parts, a shape without its sizes, a size
    /// that is not positive, a bad opening range, a negative tolerance or weight.
    pub fn into_gripper(self) -> Result<Gripper> {
        if self.parts.is_empty() {
            return Err(GraspError::invalid("parts", "a gripper needs at least one part"));
        }
        let opening = match (self.kind, self.opening) {
            (GraspKind::Suction, None) => [0.0, 0.0],
            (GraspKind::Suction, Some(o)) => {
                return Err(GraspError::invalid("opening", format!("{o:?}: a suction gripper has no opening")))
            }
            (_, None) => return Err(GraspError::invalid("opening", "missing: [min, max] finger opening, metres")),
            (_, Some(o)) => o,
        };
        finite("opening", &opening)?;
        if !(opening[0] >= 0.0 && opening[0] <= opening[1] && opening[1] < 1.0) {
            return Err(GraspError::invalid(
                "opening",
                format!("{opening:?}: must be [min, max] with 0 <= min <= max < 1 m"),
            ));
        }
        let seal = match (self.kind, self.seal) {
            (GraspKind::Suction, None) => {
                return Err(GraspError::invalid("seal", "a suction gripper needs `[seal]` with the cup's `radius`"))
            }
            (GraspKind::Suction, Some(s)) => {
                if !(s.radius.is_finite() && s.radius > 0.0 && s.radius < 0.5) {
                    return Err(GraspError::invalid("seal.radius", format!("{}: must be in (0, 0.5) m", s.radius)));
                }
                if !(s.flatness.is_finite() && s.flatness > 0.0 && s.flatness < s.radius) {
                    return Err(GraspError::invalid(
                        "seal.flatness",
                        format!("{}: must be in (0, radius) m", s.flatness),
                    ));
                }
                Some(Seal { radius: s.radius, flatness: s.flatness })
            }
            (_, Some(_)) => return Err(GraspError::invalid("seal", "only a suction gripper has a seal")),
            (_, None) => None,
        };
        if seal.is_some() && self.parts.iter().any(|p| p.finger != Finger::None) {
            return Err(GraspError::invalid("parts", "a suction gripper has no fingers (`finger` must be `none`)"));
        }
        if !(self.tolerance.is_finite() && self.tolerance >= 0.0) {
            return Err(GraspError::invalid("tolerance", format!("{}: must be >= 0 (m³)", self.tolerance)));
        }
        if !(self.margin.is_finite() && (0.0..0.05).contains(&self.margin)) {
            return Err(GraspError::invalid("margin", format!("{}: must be in [0, 0.05) m", self.margin)));
        }
        if !(self.force.is_finite() && self.force > 0.0 && self.force <= 10_000.0) {
            return Err(GraspError::invalid("force", format!("{}: must be in (0, 10000] N", self.force)));
        }
        if !(self.threat_weight.is_finite() && self.threat_weight >= 0.0) {
            return Err(GraspError::invalid("threat_weight", format!("{}: must be >= 0", self.threat_weight)));
        }
        let mut parts = Vec::with_capacity(self.parts.len());
        for (i, p) in self.parts.into_iter().enumerate() {
            let what = |f: &str| format!("parts[{i}].{f}");
            finite(&what("position"), &p.position)?;
            finite(&what("rpy"), &p.rpy)?;
            let pos = |v: Real| v.is_finite() && v > 0.0 && v < 1.0;
            let shape = match p.shape.as_str() {
                "cuboid" => {
                    let h =
                        p.half.ok_or_else(|| GraspError::invalid(what("half"), "a cuboid needs `half` = [x, y, z]"))?;
                    if !h.iter().all(|&v| pos(v)) {
                        return Err(GraspError::invalid(what("half"), format!("{h:?}: must be in (0, 1) m")));
                    }
                    Shape::Cuboid { half: Vector3::from(h) }
                }
                "cylinder" => {
                    let (Some(r), Some(hh)) = (p.radius, p.half_height) else {
                        return Err(GraspError::invalid(what("shape"), "a cylinder needs `radius` and `half_height`"));
                    };
                    if !(pos(r) && pos(hh)) {
                        return Err(GraspError::invalid(
                            what("radius"),
                            format!("radius {r}, half_height {hh}: must be in (0, 1) m"),
                        ));
                    }
                    Shape::Cylinder { radius: r, half_height: hh }
                }
                other => {
                    return Err(GraspError::invalid(
                        what("shape"),
                        format!("`{other}`: must be `cuboid` or `cylinder`"),
                    ))
                }
            };
            parts.push(GripperPart {
                name: p.name.unwrap_or_else(|| format!("parts[{i}]")),
                shape,
                pose: pose_of(p.position, p.rpy),
                finger: p.finger,
            });
        }
        Ok(Gripper {
            parts,
            opening,
            kind: self.kind,
            tolerance: self.tolerance,
            threat_weight: self.threat_weight,
            margin: self.margin,
            force: self.force,
            seal,
        })
    }
}

/// `part.grasps.toml` as written.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct GraspsFile {
    /// What the part weighs (`[part]`), for a suction cup's hold; without it a cup's grasps
    /// are not checked against the part's weight.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub part: Option<PartMassFile>,
    /// The key grasp frames.
    pub grasps: Vec<KgfFile>,
}

/// `[part]` of a grasps file.
#[derive(Debug, Clone, Copy, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PartMassFile {
    /// Mass, kg.
    pub mass: Real,
    /// Centre of mass in the part's frame, metres (default: the centroid of the part's mesh
    /// where the planner has the mesh, else the frame's origin).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub com: Option<[Real; 3]>,
}

/// One `[[grasps]]` entry.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct KgfFile {
    /// Name (default `grasps[i]`).
    #[serde(default)]
    pub name: Option<String>,
    /// TCP position in the part frame.
    pub position: [Real; 3],
    /// TCP orientation in the part frame (roll, pitch, yaw).
    #[serde(default)]
    pub rpy: [Real; 3],
    /// Finger opening, metres.
    pub opening: Real,
    /// Priority (lower first).
    #[serde(default)]
    pub priority: i32,
    /// Degrees of freedom.
    #[serde(default)]
    pub dofs: Vec<DofFile>,
}

/// One `[[grasps.dofs]]` entry.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct DofFile {
    /// `translation` or `rotation`.
    pub kind: DofKind,
    /// Axis in the KGF frame.
    pub axis: [Real; 3],
    /// A point of a rotation's axis in the KGF frame (default its origin).
    #[serde(default)]
    pub origin: [Real; 3],
    /// Range.
    pub min: Real,
    /// Range.
    pub max: Real,
    /// Step.
    pub step: Real,
}

/// Most values one DOF may take (and two DOFs together).
pub const MAX_STEPS: usize = 4096;

impl GraspsFile {
    /// The part's [`Load`](crate::Load) from `[part]`, its centre of mass defaulting to the
    /// centroid of `mesh` when given (else the part frame's origin); `None` without `[part]`.
    ///
    /// # Errors
    /// [`GraspError::Invalid`] for a mass that is not a positive, finite number of at most a
    /// tonne, or a centre of mass that is not finite.
    pub fn load(&self, mesh: Option<&binpick_core::Mesh>) -> Result<Option<crate::Load>> {
        let Some(part) = self.part else { return Ok(None) };
        if !(part.mass.is_finite() && part.mass > 0.0 && part.mass <= 1000.0) {
            return Err(GraspError::invalid("part.mass", format!("{}: must be in (0, 1000] kg", part.mass)));
        }
        let com = match part.com {
            Some(c) => {
                finite("part.com", &c)?;
                Point3::from(c)
            }
            None => mesh.and_then(binpick_core::Mesh::volume_and_centroid).map_or(Point3::origin(), |(_, c)| c),
        };
        Ok(Some(crate::Load { mass: part.mass, com }))
    }

    /// Checks and converts against the gripper (openings must be within its range).
    ///
    /// # Errors
    /// [`GraspError::Invalid`] naming the entry.
    pub fn into_kgfs(self, gripper: &Gripper) -> Result<Vec<Kgf>> {
        if self.grasps.is_empty() {
            return Err(GraspError::invalid("grasps", "no key grasp frames"));
        }
        let mut out = Vec::with_capacity(self.grasps.len());
        for (i, g) in self.grasps.into_iter().enumerate() {
            let what = |f: &str| format!("grasps[{i}].{f}");
            finite(&what("position"), &g.position)?;
            finite(&what("rpy"), &g.rpy)?;
            if !(g.opening.is_finite() && g.opening >= gripper.opening[0] && g.opening <= gripper.opening[1]) {
                return Err(GraspError::invalid(
                    what("opening"),
                    format!("{}: outside the gripper's range {:?}", g.opening, gripper.opening),
                ));
            }
            if g.dofs.len() > 2 {
                return Err(GraspError::invalid(what("dofs"), "at most two degrees of freedom per grasp"));
            }
            let mut dofs = Vec::new();
            let mut total = 1usize;
            for (k, d) in g.dofs.into_iter().enumerate() {
                let w = format!("grasps[{i}].dofs[{k}]");
                finite(
                    &w,
                    &[d.axis[0], d.axis[1], d.axis[2], d.origin[0], d.origin[1], d.origin[2], d.min, d.max, d.step],
                )?;
                let axis = Vector3::from(d.axis)
                    .try_normalize(1e-9)
                    .ok_or_else(|| GraspError::invalid(format!("{w}.axis"), "must not be zero"))?;
                if !(d.min <= d.max && d.step > 0.0) {
                    return Err(GraspError::invalid(
                        &w,
                        format!("min {} max {} step {}: need min <= max and step > 0", d.min, d.max, d.step),
                    ));
                }
                let dof =
                    Dof { kind: d.kind, axis, origin: Vector3::from(d.origin), min: d.min, max: d.max, step: d.step };
                if dof.steps() > MAX_STEPS {
                    return Err(GraspError::invalid(&w, format!("{} steps: more than {MAX_STEPS}", dof.steps())));
                }
                total *= dof.steps();
                dofs.push(dof);
            }
            if total > MAX_STEPS {
                return Err(GraspError::invalid(what("dofs"), format!("{total} poses: more than {MAX_STEPS}")));
            }
            out.push(Kgf {
                name: g.name.unwrap_or_else(|| format!("grasps[{i}]")),
                base: pose_of(g.position, g.rpy),
                dofs,
                opening: g.opening,
                priority: g.priority,
            });
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sample_jaws_are_the_sample_file_without_its_flange() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../samples/gripper.toml");
        let file: GripperFile = binpick_io::config::read_toml(&path).unwrap();
        let mut g = file.into_gripper().unwrap();
        g.parts.retain(|p| p.name != "flange");
        assert_eq!(g, Gripper::sample_jaws());
    }

    #[test]
    fn the_sample_suction_cup_is_the_sample_file() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../samples/suction.toml");
        let file: GripperFile = binpick_io::config::read_toml(&path).unwrap();
        assert_eq!(file.into_gripper().unwrap(), Gripper::sample_suction());
        let g = Gripper::sample_suction();
        // Grown by its margin, the cup's lip stops half the seal's flatness short of the face.
        let lip = g.grown().parts[0].hull_corners(&(g.standoff() * g.parts[0].pose))[4].z;
        assert!((lip + 0.00075).abs() < 1e-12, "{lip}");
    }

    #[test]
    fn the_small_sample_cup_reads_as_a_5_mm_cup() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../samples/suction_small.toml");
        let g = binpick_io::config::read_toml::<GripperFile>(&path).unwrap().into_gripper().unwrap();
        let seal = g.seal.unwrap();
        assert!(g.kind == GraspKind::Suction && seal.radius == 0.0025 && g.force < Gripper::sample_suction().force);
        // Its lip is the cup's face: the cup's cylinder ends at the TCP.
        assert!((g.parts[0].hull_corners(&g.parts[0].pose)[4].z).abs() < 1e-12);
    }

    #[test]
    fn suction_files_are_checked() {
        let parse = |t: &str| toml::from_str::<GripperFile>(t).unwrap().into_gripper();
        let cup = "[[parts]]\nshape = \"cylinder\"\nradius = 0.01\nhalf_height = 0.005\n";
        assert!(parse(&format!("kind = \"suction\"\n[seal]\nradius = 0.01\n{cup}")).is_ok());
        for (bad, what) in [
            (format!("kind = \"suction\"\n{cup}"), "seal"),
            (format!("kind = \"suction\"\nopening = [0.0, 0.01]\n[seal]\nradius = 0.01\n{cup}"), "opening"),
            (format!("kind = \"suction\"\n[seal]\nradius = -0.01\n{cup}"), "seal.radius"),
            (format!("kind = \"suction\"\n[seal]\nradius = 0.01\nflatness = 0.02\n{cup}"), "seal.flatness"),
            (format!("opening = [0.0, 0.05]\n[seal]\nradius = 0.01\n{cup}"), "seal"),
            (cup.to_string(), "opening"),
        ] {
            let e = parse(&bad).unwrap_err().to_string();
            assert!(e.contains(what), "{bad}: {e}");
        }
    }

    #[test]
    fn a_grasps_files_part_gives_the_load_and_bad_masses_are_named() {
        let frames = "[[grasps]]\nposition = [0, 0, 0]\nopening = 0.0\n";
        let load = |t: &str, mesh: Option<&binpick_core::Mesh>| toml::from_str::<GraspsFile>(t).unwrap().load(mesh);
        assert_eq!(load(frames, None).unwrap(), None);
        // The centre of mass defaults to the mesh's centroid, else the origin.
        let cube = binpick_core::Mesh::cuboid(Vector3::repeat(0.01)).transformed(&Pose::translation(0.0, 0.0, 0.02));
        let part = format!("[part]\nmass = 0.2\n{frames}");
        let l = load(&part, Some(&cube)).unwrap().unwrap();
        assert!(l.mass == 0.2 && (l.com - Point3::new(0.0, 0.0, 0.02)).norm() < 1e-12, "{l:?}");
        assert_eq!(load(&part, None).unwrap().unwrap().com, Point3::origin());
        let given = format!("[part]\nmass = 0.2\ncom = [0.001, 0, 0]\n{frames}");
        assert_eq!(load(&given, Some(&cube)).unwrap().unwrap().com, Point3::new(0.001, 0.0, 0.0));
        for bad in ["mass = 0.0", "mass = -1.0", "mass = 2000.0", "mass = nan", "mass = 0.1\ncom = [inf, 0, 0]"] {
            let e = load(&format!("[part]\n{bad}\n{frames}"), None).unwrap_err().to_string();
            assert!(e.contains("part."), "{bad}: {e}");
        }
    }

    #[test]
    fn ray_intervals_of_a_box_and_a_cylinder() {
        let b = GripperPart {
            name: "b".into(),
            shape: Shape::Cuboid { half: Vector3::new(0.01, 0.02, 0.03) },
            pose: Pose::translation(0.0, 0.0, 0.1),
            finger: Finger::None,
        };
        let inv = b.pose.inverse();
        let (t0, t1) = b.ray_interval(&inv, &Point3::new(0.005, 0.0, 0.0), &Vector3::z()).unwrap();
        assert!((t0 - 0.07).abs() < 1e-12 && (t1 - 0.13).abs() < 1e-12);
        assert!(b.ray_interval(&inv, &Point3::new(0.011, 0.0, 0.0), &Vector3::z()).is_none());
        let c = GripperPart { shape: Shape::Cylinder { radius: 0.01, half_height: 0.02 }, ..b.clone() };
        // Along the axis: the caps.
        let (t0, t1) = c.ray_interval(&inv, &Point3::new(0.0, 0.0, 0.0), &Vector3::z()).unwrap();
        assert!((t0 - 0.08).abs() < 1e-12 && (t1 - 0.12).abs() < 1e-12);
        // Across it: the side, a chord.
        let (t0, t1) = c.ray_interval(&inv, &Point3::new(-1.0, 0.006, 0.1), &Vector3::x()).unwrap();
        assert!(((t1 - t0) - 2.0 * 0.008).abs() < 1e-12);
        assert!((c.volume() - std::f64::consts::PI * 1e-4 * 0.04).abs() < 1e-15);
    }

    #[test]
    fn fingers_move_with_the_opening() {
        let f = GripperPart {
            name: "f".into(),
            shape: Shape::Cuboid { half: Vector3::repeat(0.005) },
            pose: Pose::translation(-0.005, 0.0, 0.0),
            finger: Finger::Left,
        };
        assert!((f.pose_at(0.04).translation.x + 0.025).abs() < 1e-12);
    }
}
