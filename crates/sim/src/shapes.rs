//! Procedural parts and fixtures: pistons, bins, conveyor planes, spheres.
//!
//! Every mesh is closed (where the shape is a solid) with counter-clockwise faces seen from
//! outside, in metres, in the part's own frame:
//! - **piston**: a solid of revolution about +z. The open end of the inner cavity lies in the
//!   plane z = 0 with its centre at the origin; the crown (closed end) is at z = `height`.
//!   "Facing up" on a belt means the cavity opens towards the camera. The pin hole through the
//!   skirt is a horizontal bore along +x; it is described by the parameters (the camera
//!   renderer cuts it exactly) but not cut into the mesh, which needs boolean operations binpick
//!   does not have yet — the depth renderer therefore shows the skirt without the bore.
//! - **gear**: a spur gear with trapezoidal teeth, a bore and a hub on one side; the axis is +z,
//!   the origin on the axis at the middle of the toothed body, the hub on the +z side. A part
//!   with both curved and planar faces and a 2·π/teeth symmetry, as the localisation benchmarks
//!   need.
//! - **bin**: a floor slab and four wall slabs (optionally sloped outwards), each a cuboid; the
//!   bin frame has its origin at the centre of the floor's top face and +z up. The same cuboids
//!   serve as the physics colliders.

use binpick_core::{Mesh, PistonShape, Point3, Pose, Real, Vector3};

use crate::error::{Result, SimError};

/// A piston to render and simulate: its shape and the tessellation of its mesh (written flat
/// as the scene's `piston.toml`, which `binpick_grasp::PistonSpec` reads).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PistonParams {
    /// The sizes (written flat: `radius`, `height`, ...).
    #[serde(flatten)]
    pub shape: PistonShape,
    /// Segments around the axis (default 256).
    pub segments: u32,
}

impl Default for PistonParams {
    /// An 84 mm automotive piston ([`PistonShape::default`]).
    fn default() -> Self {
        Self { shape: PistonShape::default(), segments: 256 }
    }
}

impl PistonParams {
    /// The shape of a planned piston (`binpick_grasp::PistonSpec`), with the default
    /// tessellation.
    pub fn from_spec(spec: &binpick_grasp::PistonSpec) -> PistonParams {
        PistonParams { shape: spec.shape, ..PistonParams::default() }
    }

    /// Checks the shape and the tessellation.
    ///
    /// # Errors
    /// [`SimError::InvalidParameter`] naming the first bad parameter.
    pub fn validate(&self) -> Result<()> {
        self.shape.validate().map_err(|e| match e {
            binpick_core::CoreError::InvalidParameter { name, value, reason } => SimError::param(name, value, reason),
            other => SimError::Core(other),
        })?;
        if self.segments < 8 {
            return Err(SimError::param("segments", self.segments as f64, "must be >= 8"));
        }
        Ok(())
    }
}

impl PistonParams {
    /// The piston's collision shape: its skirt's cylinder.
    pub fn collider(&self) -> crate::physics::PartCollider {
        crate::physics::PartCollider::Cylinder {
            radius: self.shape.radius,
            half_height: self.shape.height / 2.0,
            center_z: self.shape.height / 2.0,
        }
    }
}

/// Revolves a closed (r, z) profile about +z. Profile points with r = 0 close the surface on
/// the axis. Faces are oriented outwards (by the sign of the enclosed volume).
pub fn revolve(profile: &[(Real, Real)], segments: u32) -> Mesh {
    let n = profile.len();
    let seg = segments as usize;
    let mut vertices = Vec::new();
    // Index of each profile point's ring (a single vertex on the axis).
    let mut ring_start = Vec::with_capacity(n);
    for &(r, z) in profile {
        ring_start.push(vertices.len() as u32);
        if r <= 0.0 {
            vertices.push(Point3::new(0.0, 0.0, z));
        } else {
            for k in 0..seg {
                let a = std::f64::consts::TAU * k as Real / seg as Real;
                vertices.push(Point3::new(r * a.cos(), r * a.sin(), z));
            }
        }
    }
    let at = |i: usize, k: usize| -> u32 {
        if profile[i].0 <= 0.0 {
            ring_start[i]
        } else {
            ring_start[i] + (k % seg) as u32
        }
    };
    let mut faces = Vec::new();
    for i in 0..n {
        let j = (i + 1) % n;
        for k in 0..seg {
            let (a, b, c, d) = (at(i, k), at(i, k + 1), at(j, k + 1), at(j, k));
            if a != b {
                faces.push([a, b, c]);
            }
            if c != d {
                faces.push([a, c, d]);
            }
        }
    }
    faces.retain(|f| f[0] != f[1] && f[1] != f[2] && f[0] != f[2]);
    let mut mesh = Mesh::new(vertices, faces).unwrap_or_default();
    if signed_volume(&mesh) < 0.0 {
        let flipped = mesh.faces().iter().map(|f| [f[0], f[2], f[1]]).collect();
        mesh = Mesh::new(mesh.vertices().to_vec(), flipped).unwrap_or_default();
    }
    mesh
}

/// The signed volume enclosed by a closed mesh (positive for outward faces).
pub fn signed_volume(mesh: &Mesh) -> Real {
    (0..mesh.faces().len())
        .map(|i| {
            let [a, b, c] = mesh.triangle(i);
            a.coords.dot(&b.coords.cross(&c.coords)) / 6.0
        })
        .sum()
}

/// The piston mesh (see the module docs for its frame).
///
/// # Errors
/// [`SimError::InvalidParameter`] for inconsistent parameters.
pub fn piston(p: &PistonParams) -> Result<Mesh> {
    p.validate()?;
    let crown_r = p.shape.radius - p.shape.crown_step;
    let profile = [
        (0.0, p.shape.height),
        (crown_r, p.shape.height),
        (crown_r, p.shape.height - p.shape.crown_height),
        (p.shape.radius, p.shape.height - p.shape.crown_height),
        (p.shape.radius, 0.0),
        (p.shape.cavity_radius, 0.0),
        (p.shape.cavity_radius, p.shape.cavity_depth),
        (0.0, p.shape.cavity_depth),
    ];
    Ok(revolve(&profile, p.segments))
}

/// Parameters of a spur gear, metres.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GearParams {
    /// Number of teeth.
    pub teeth: u32,
    /// Radius of the tooth tips.
    pub tip_radius: Real,
    /// Radius of the tooth roots.
    pub root_radius: Real,
    /// Radius of the bore.
    pub bore_radius: Real,
    /// Thickness of the toothed body.
    pub thickness: Real,
    /// Outer radius of the hub.
    pub hub_radius: Real,
    /// How far the hub stands above the body.
    pub hub_height: Real,
    /// Segments of each tooth-root arc (the tip and the flanks are single segments).
    pub root_segments: u32,
}

impl Default for GearParams {
    /// A 70 mm, 16-tooth gear, 12 mm thick, with a 10 mm hub and a 16 mm bore.
    fn default() -> Self {
        Self {
            teeth: 16,
            tip_radius: 0.035,
            root_radius: 0.029,
            bore_radius: 0.008,
            thickness: 0.012,
            hub_radius: 0.015,
            hub_height: 0.010,
            root_segments: 2,
        }
    }
}

impl GearParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`SimError::InvalidParameter`] naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        if !(3..=400).contains(&self.teeth) {
            return Err(SimError::param("teeth", self.teeth as Real, "must be in 3..=400"));
        }
        if !(1..=64).contains(&self.root_segments) {
            return Err(SimError::param("root_segments", self.root_segments as Real, "must be in 1..=64"));
        }
        for (name, v) in [
            ("tip_radius", self.tip_radius),
            ("root_radius", self.root_radius),
            ("bore_radius", self.bore_radius),
            ("thickness", self.thickness),
            ("hub_radius", self.hub_radius),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(SimError::param(name, v, "must be finite and > 0"));
            }
        }
        if !(self.hub_height.is_finite() && self.hub_height >= 0.0) {
            return Err(SimError::param("hub_height", self.hub_height, "must be finite and >= 0"));
        }
        if !(self.bore_radius < self.hub_radius && self.hub_radius < self.root_radius) {
            return Err(SimError::param("hub_radius", self.hub_radius, "must lie between the bore and the roots"));
        }
        if !(self.root_radius < self.tip_radius) {
            return Err(SimError::param("root_radius", self.root_radius, "must be below the tip radius"));
        }
        Ok(())
    }
}

/// The gear mesh (see the module docs for its frame): closed, outward faces.
///
/// The outline is star-shaped about the axis, so every face is a quad between two rings that
/// share their angles: the outline, the hub and the bore.
///
/// # Errors
/// [`SimError::InvalidParameter`] for inconsistent parameters.
pub fn gear(p: &GearParams) -> Result<Mesh> {
    p.validate()?;
    // One tooth period: root arc, rising flank, tip, falling flank (fractions of the period).
    let mut fractions: Vec<(Real, bool)> = Vec::new();
    let rs = p.root_segments as usize;
    for k in 0..rs {
        fractions.push((0.3 * k as Real / rs as Real, false));
    }
    fractions.extend([(0.3, false), (0.42, true), (0.58, true), (0.7, false)]);
    for k in 1..rs {
        fractions.push((0.7 + 0.3 * k as Real / rs as Real, false));
    }
    let period = std::f64::consts::TAU / p.teeth as Real;
    let mut angles = Vec::new();
    let mut outline = Vec::new();
    for t in 0..p.teeth {
        for &(f, tip) in &fractions {
            angles.push(period * (t as Real + f));
            outline.push(if tip { p.tip_radius } else { p.root_radius });
        }
    }
    let m = angles.len();
    let (z0, z1, z2) = (-p.thickness / 2.0, p.thickness / 2.0, p.thickness / 2.0 + p.hub_height);
    let mut vertices = Vec::new();
    let mut ring = |radius: &dyn Fn(usize) -> Real, z: Real| -> u32 {
        let start = vertices.len() as u32;
        for (k, a) in angles.iter().enumerate() {
            let r = radius(k);
            vertices.push(Point3::new(r * a.cos(), r * a.sin(), z));
        }
        start
    };
    let out_lo = ring(&|k| outline[k], z0);
    let out_hi = ring(&|k| outline[k], z1);
    let bore_lo = ring(&|_| p.bore_radius, z0);
    let bore_hi = ring(&|_| p.bore_radius, z2);
    let hub_lo = ring(&|_| p.hub_radius, z1);
    let hub_hi = ring(&|_| p.hub_radius, z2);
    let mut faces = Vec::new();
    // A quad strip from ring a to ring b; its normal follows (b − a) × tangent (ccw).
    let mut strip = |a: u32, b: u32, flip: bool| {
        for k in 0..m {
            let k1 = (k + 1) % m;
            let (a0, a1, b0, b1) = (a + k as u32, a + k1 as u32, b + k as u32, b + k1 as u32);
            if flip {
                faces.push([a0, a1, b1]);
                faces.push([a0, b1, b0]);
            } else {
                faces.push([a0, b0, b1]);
                faces.push([a0, b1, a1]);
            }
        }
    };
    strip(hub_lo, out_hi, false); // top of the body, +z
    strip(bore_hi, hub_hi, false); // top of the hub, +z
    strip(bore_lo, out_lo, true); // bottom, −z
    strip(out_lo, out_hi, true); // outer wall, outwards
    strip(hub_lo, hub_hi, true); // hub wall, outwards
    strip(bore_lo, bore_hi, false); // bore wall, towards the axis
    let mesh = Mesh::new(vertices, faces).map_err(|e| SimError::Mesh(e.to_string()))?;
    debug_assert!(signed_volume(&mesh) > 0.0);
    Ok(mesh)
}

/// A UV sphere of `radius` centred at the origin with `rings` latitude bands and `2 * rings`
/// meridians.
pub fn sphere(radius: Real, rings: u32) -> Mesh {
    let rings = rings.max(3);
    let profile: Vec<(Real, Real)> = (0..=rings)
        .map(|i| {
            let t = std::f64::consts::PI * i as Real / rings as Real;
            (radius * t.sin(), -radius * t.cos())
        })
        .map(|(r, z)| if r.abs() < 1e-15 { (0.0, z) } else { (r, z) })
        .collect();
    revolve(&profile, 2 * rings)
}

/// A square plane of half size `half` in z = 0, facing +z (two triangles).
pub fn plane(half: Real) -> Mesh {
    let v = vec![
        Point3::new(-half, -half, 0.0),
        Point3::new(half, -half, 0.0),
        Point3::new(half, half, 0.0),
        Point3::new(-half, half, 0.0),
    ];
    Mesh::new(v, vec![[0, 1, 2], [0, 2, 3]]).unwrap_or_default()
}

/// Parameters of a bin (a tray with walls), metres and radians.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BinParams {
    /// Inner length of the floor (x).
    pub length: Real,
    /// Inner width of the floor (y).
    pub width: Real,
    /// Wall height above the floor.
    pub height: Real,
    /// Wall and floor thickness.
    pub wall_thickness: Real,
    /// Outward slope of the walls from vertical, radians (0 = box).
    pub wall_slope: Real,
}

impl Default for BinParams {
    /// A 60 x 40 x 25 cm bin (the common small-load-carrier footprint) with 1 cm walls.
    fn default() -> Self {
        Self { length: 0.60, width: 0.40, height: 0.25, wall_thickness: 0.01, wall_slope: 0.0 }
    }
}

impl BinParams {
    /// Checks the sizes.
    ///
    /// # Errors
    /// [`SimError::InvalidParameter`] naming the first bad parameter.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("length", self.length),
            ("width", self.width),
            ("height", self.height),
            ("wall_thickness", self.wall_thickness),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(SimError::param(name, v, "must be finite and > 0"));
            }
        }
        if !(self.wall_slope.is_finite() && (0.0..1.2).contains(&self.wall_slope)) {
            return Err(SimError::param("wall_slope", self.wall_slope, "must be in [0, 1.2) radians"));
        }
        Ok(())
    }

    /// The bin's slabs as (half extents, pose in the bin frame).
    pub fn slabs(&self) -> Vec<(Vector3, Pose)> {
        self.slabs_of_thickness(self.wall_thickness)
    }

    /// The slabs with another thickness, grown outwards (the inner faces stay where they are):
    /// physics uses thick colliders so that fast parts cannot tunnel through a thin wall.
    pub fn slabs_of_thickness(&self, t: Real) -> Vec<(Vector3, Pose)> {
        binpick_core::bin::bin_slabs(self.length, self.width, self.height, self.wall_slope, t)
    }

    /// This bin calibrated at `T_cam_bin`, its points within `margin` of it counted as bin.
    pub fn calibrated(&self, t_cam_bin: Pose, margin: Real) -> binpick_core::CalibratedBin {
        binpick_core::CalibratedBin {
            length: self.length,
            width: self.width,
            height: self.height,
            wall_thickness: self.wall_thickness,
            wall_slope: self.wall_slope,
            margin,
            t_cam_bin,
        }
    }

    /// The bin as one mesh (its slabs' cuboids together), in the bin frame.
    pub fn mesh(&self) -> Mesh {
        let mut vertices = Vec::new();
        let mut faces = Vec::new();
        for (he, pose) in self.slabs() {
            let c = Mesh::cuboid(he).transformed(&pose);
            let base = vertices.len() as u32;
            vertices.extend_from_slice(c.vertices());
            faces.extend(c.faces().iter().map(|f| f.map(|k| k + base)));
        }
        Mesh::new(vertices, faces).unwrap_or_default()
    }

    /// Whether a point (bin frame) is inside the bin's inner volume, with a tolerance.
    pub fn contains(&self, p: &Point3, tol: Real) -> bool {
        let grow = p.z.max(0.0) * self.wall_slope.tan();
        p.z >= -tol
            && p.z <= self.height + tol
            && p.x.abs() <= self.length / 2.0 + grow + tol
            && p.y.abs() <= self.width / 2.0 + grow + tol
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gear_is_closed_outward_and_has_the_expected_volume() {
        let p = GearParams::default();
        let mesh = gear(&p).unwrap();
        // The outline polygon's area by the shoelace formula over one period times the teeth.
        let period = std::f64::consts::TAU / p.teeth as Real;
        let pts: Vec<(Real, Real)> = [
            (0.0, p.root_radius),
            (0.15, p.root_radius),
            (0.3, p.root_radius),
            (0.42, p.tip_radius),
            (0.58, p.tip_radius),
            (0.7, p.root_radius),
            (0.85, p.root_radius),
            (1.0, p.root_radius),
        ]
        .iter()
        .map(|&(f, r)| (r * (period * f).cos(), r * (period * f).sin()))
        .collect();
        let sector: Real = pts.windows(2).map(|w| (w[0].0 * w[1].1 - w[1].0 * w[0].1) / 2.0).sum();
        // Bore and hub are polygons on the outline's (uneven) angles.
        let steps = [0.15, 0.15, 0.12, 0.16, 0.12, 0.15, 0.15];
        let poly = |r: Real| -> Real {
            p.teeth as Real * steps.iter().map(|f| r * r * (period * f).sin() / 2.0).sum::<Real>()
        };
        let expected = p.teeth as Real * sector * p.thickness - poly(p.bore_radius) * p.thickness
            + (poly(p.hub_radius) - poly(p.bore_radius)) * p.hub_height;
        let v = signed_volume(&mesh);
        assert!((v - expected).abs() < 1e-12, "{v} vs {expected}");
        // Closed: every edge is used once in each direction.
        let mut edges = std::collections::HashMap::new();
        for f in mesh.faces() {
            for (a, b) in [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])] {
                *edges.entry((a, b)).or_insert(0) += 1;
            }
        }
        assert!(edges.iter().all(|(&(a, b), &c)| c == 1 && edges.get(&(b, a)) == Some(&1)));
        assert!(gear(&GearParams { hub_radius: 0.04, ..p }).is_err());
    }

    #[test]
    fn piston_volume_matches_closed_form() {
        let p = PistonParams { segments: 1024, ..Default::default() };
        let m = piston(&p).unwrap();
        let cr = p.shape.radius - p.shape.crown_step;
        let exact = std::f64::consts::PI
            * (p.shape.radius.powi(2) * (p.shape.height - p.shape.crown_height) + cr.powi(2) * p.shape.crown_height
                - p.shape.cavity_radius.powi(2) * p.shape.cavity_depth);
        let v = signed_volume(&m);
        // A 1024-gon loses (2π/1024)²/6 of each disc's area.
        assert!((v - exact).abs() / exact < 1e-5, "{v} vs {exact}");
        assert!(piston(&PistonParams { shape: PistonShape { cavity_radius: 0.05, ..p.shape }, ..p }).is_err());
        assert!(piston(&PistonParams { shape: PistonShape { radius: -1.0, ..p.shape }, ..p }).is_err());
    }

    #[test]
    fn sphere_and_cuboid_volumes() {
        let s = sphere(0.05, 200);
        let exact = 4.0 / 3.0 * std::f64::consts::PI * 0.05f64.powi(3);
        assert!((signed_volume(&s) - exact).abs() / exact < 1e-3);
        assert!((signed_volume(&Mesh::cuboid(Vector3::new(0.1, 0.2, 0.3))) - 0.048).abs() < 1e-12);
    }

    #[test]
    fn bin_walls_enclose_the_floor() {
        for slope in [0.0, 0.2] {
            let b = BinParams { wall_slope: slope, ..Default::default() };
            b.validate().unwrap();
            let slabs = b.slabs();
            assert_eq!(slabs.len(), 5);
            // Each wall's inner face touches the floor edge and its top reaches the wall height.
            for (he, pose) in &slabs[1..] {
                let top = pose * Point3::new(0.0, -he.y, he.z);
                assert!((top.z - b.height).abs() < 1e-9, "{top}");
                let foot = pose * Point3::new(0.0, -he.y, -he.z);
                assert!(foot.z.abs() < 1e-9);
                let inner = (foot.x.abs() - b.length / 2.0).abs().min((foot.y.abs() - b.width / 2.0).abs());
                assert!(inner < 1e-9, "foot {foot}");
            }
            assert!(b.contains(&Point3::new(0.0, 0.0, 0.05), 0.0));
            assert!(!b.contains(&Point3::new(b.length / 2.0 + 0.1, 0.0, 0.05), 0.0));
        }
        assert!(BinParams { wall_slope: 2.0, ..Default::default() }.validate().is_err());
    }
}
