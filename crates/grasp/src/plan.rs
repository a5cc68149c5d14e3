//! Grasp evaluation with depth-image collision and threat volumes (section IV of the
//! bin-picking paper), and the search over each key grasp frame's degrees of freedom.
//!
//! For a located part and one of its KGFs, the scan is rendered "through the gripper": an
//! orthographic depth image in the KGF's frame, looking along its approach axis z, keeping at
//! each pixel the nearest scan point (bin and background points included). A gripper part at
//! a pose covers, at each pixel, the depth interval from its upper to its lower face (an
//! exact ray–solid intersection for cuboids and cylinders). Per pixel:
//! - upper face in front of the scan surface, lower face behind it: **collision**, volume
//!   `(lower − surface) × pixel area`;
//! - both behind the surface: **threat** — the part would be in space the sensor could not
//!   see, free or not — volume `(lower − upper) × pixel area`;
//! - both in front, or no scan data: free.
//!
//! The penalty is `collision + k · threat`; a pose is feasible when it is at most the
//! gripper's tolerance (sensor noise and chamfered fingers make a little harmless).
//!
//! The DOFs (one, or two searched jointly) are stepped through; each value's penalty is
//! evaluated on the same scan image. Among feasible values binpick takes the one farthest, in
//! DOF steps, from any infeasible value (the paper's distance map: the most room for error),
//! then the nearest to the nominal pose; with none feasible, the least penalty. The chosen
//! pose is re-checked against the original depth image along the camera's rays, where a
//! tilted approach sees occlusion differently, and that penalty is the one reported.
//!
//! Choices where the paper is silent or binpick differs: the gripper is planned grown by its
//! safety margin (2 mm by default: sensor noise and localisation error), so that the
//! tolerance buys robustness against noise rather than contact; in the re-check a pixel
//! without a return counts as threat (steep walls and shiny faces return nothing); pixels of
//! 2 mm by default; every
//! value is evaluated directly (the gripper's footprint at a 2 mm pitch is a few hundred
//! pixels, so a 64-step DOF costs about a millisecond without the paper's integral images and
//! polar transform, and the direct form handles any DOF axis and any convex part alike).

use binpick_core::{CameraIntrinsics, DepthImage, Mesh, Point3, Pose, Real, Vector3};
use rayon::prelude::*;

use crate::error::{GraspError, Result};
use crate::gripper::{Dof, Gripper, Kgf, Seal};
use crate::piston::GRAVITY;

/// Planning settings (the cell's `[grasp]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlanOptions {
    /// Pixel size of the through-the-gripper images, metres (default 0.002).
    pub pixel: Real,
}

impl Default for PlanOptions {
    fn default() -> Self {
        Self { pixel: 0.002 }
    }
}

impl PlanOptions {
    /// Checks the options.
    ///
    /// # Errors
    /// [`GraspError::InvalidParameter`] naming the bad one.
    pub fn validate(&self) -> Result<()> {
        if !(self.pixel.is_finite() && (1e-4..=0.02).contains(&self.pixel)) {
            return Err(GraspError::InvalidParameter {
                name: "pixel",
                value: self.pixel,
                reason: "must be in [0.1 mm, 2 cm]",
            });
        }
        Ok(())
    }
}

/// The scan, for grasp planning: every point the sensor returned (bin included), camera
/// frame, bucketed for the region around a grasp, and the depth image when organised.
#[derive(Debug, Clone)]
pub struct GraspScene {
    points: Vec<Point3>,
    cell: Real,
    buckets: std::collections::HashMap<(i32, i32, i32), Vec<u32>>,
    depth: Option<(DepthImage, CameraIntrinsics)>,
    known: Option<Known>,
    load: Option<(Load, Option<Vector3>)>,
}

/// What a part weighs and where, for a suction cup's hold ([`suction_load`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Load {
    /// Mass, kg.
    pub mass: Real,
    /// Centre of mass in the part's frame, metres.
    pub com: Point3,
}

/// How many times the part's static load a suction cup's holding force must be for a grasp
/// to count as feasible (the lift's acceleration, a lip on a slightly rough face).
pub const HOLD_SAFETY: Real = 1.5;

/// The force a cup whose lip is centred at `t_cam_tcp` (radius `radius`) must hold for a
/// part of `load` at `t_cam_part`, safety not included: its weight, plus the weight's moment
/// about the lip's centre over the lip's radius (a lip peels at its edge first). `down` is
/// gravity's direction in the camera frame (a calibrated bin's floor gives it); without it
/// the worst direction is taken (the moment arm is the whole distance to the centre of mass).
/// `slack` lengthens the arm (the planner adds its margin: the located pose's error moves the
/// centre of mass under the lip by that much).
pub fn suction_load(
    load: &Load,
    t_cam_part: &Pose,
    t_cam_tcp: &Pose,
    radius: Real,
    down: Option<&Vector3>,
    slack: Real,
) -> Real {
    let lever = t_cam_part * load.com - Point3::from(t_cam_tcp.translation.vector);
    let arm = match down {
        Some(d) => lever.cross(&d.normalize()).norm(),
        None => lever.norm(),
    };
    load.mass * GRAVITY * (1.0 + (arm + slack) / radius.max(1e-6))
}

/// Space the scene knows along each camera ray besides what the sensor returned: where the
/// ray enters and last leaves the nearest located part, as depths (`INFINITY` where no part
/// lies on the ray).
#[derive(Debug, Clone)]
pub struct Known {
    width: u32,
    spans: Vec<(f32, f32)>,
    /// Which known part each pixel's span belongs to (in the order they were added), or
    /// `u32::MAX`.
    owner: Vec<u32>,
    /// Parts added so far.
    parts: u32,
}

impl Known {
    /// The span of the pixel's ray inside the nearest known part, depths in metres.
    #[inline]
    pub fn at(&self, u: u32, v: u32) -> Option<(Real, Real)> {
        let (a, b) = *self.spans.get((v * self.width + u) as usize)?;
        a.is_finite().then_some((a as Real, b as Real))
    }

    /// The known part nearest the camera along the pixel's ray (its index among the poses
    /// given to [`GraspScene::add_known`], in order over calls).
    #[inline]
    pub fn owner(&self, u: u32, v: u32) -> Option<usize> {
        let o = *self.owner.get((v * self.width + u) as usize)?;
        (o != u32::MAX).then_some(o as usize)
    }
}

/// How far in front of a known part's surface a return still counts as that surface (pose
/// and sensor error), metres.
pub const KNOWN_TOLERANCE: Real = 0.002;

/// Surface samples of a known part per pixel area of the default through-the-gripper image
/// (a random sampling at this density leaves about one pixel in twenty without a sample,
/// where the scan's own depth stays).
const KNOWN_DENSITY: Real = 3.0;

impl GraspScene {
    /// The scene of a point set (camera frame) and, when the scan is organised, its depth
    /// image and camera for the final check along the camera's rays.
    pub fn new(points: Vec<Point3>, depth: Option<(DepthImage, CameraIntrinsics)>) -> Self {
        let cell = 0.05;
        let mut buckets: std::collections::HashMap<(i32, i32, i32), Vec<u32>> = std::collections::HashMap::new();
        for (i, p) in points.iter().enumerate() {
            if p.coords.iter().all(|v| v.is_finite()) {
                buckets.entry(key(p, cell)).or_default().push(i as u32);
            }
        }
        Self { points, cell, buckets, depth, known: None, load: None }
    }

    /// Adds the parts the scene knows — `mesh` (a closed surface, part frame) at each of
    /// `poses` (camera frame), the located parts — so that space a part's own model fills is
    /// not taken for unseen space. Their surfaces join the scan's points (the
    /// through-the-gripper images see the steep faces that the sensor lost), and along the
    /// camera's rays ([`volumes_camera`]) the span inside a part is known to be occupied, and
    /// space in front of it known to be free where the sensor returned nothing or returned the
    /// part's surface. Space behind a part stays unseen. Returns the surface samples added.
    ///
    /// # Errors
    /// A mesh without area.
    pub fn add_known(&mut self, mesh: &Mesh, poses: &[Pose]) -> Result<usize> {
        let px = PlanOptions::default().pixel;
        let n = ((mesh.area() / (px * px) * KNOWN_DENSITY).ceil() as usize).clamp(500, 200_000);
        let samples = mesh.sample_surface(n, 7).map_err(|e| GraspError::invalid("known part's mesh", e.to_string()))?;
        let mut added = 0;
        for pose in poses {
            for q in samples.points() {
                let p = pose * q;
                if p.coords.iter().all(|v| v.is_finite()) {
                    let i = self.points.len() as u32;
                    self.buckets.entry(key(&p, self.cell)).or_default().push(i);
                    self.points.push(p);
                    added += 1;
                }
            }
        }
        if let Some((depth, camera)) = &self.depth {
            let (w, h) = (depth.width(), depth.height());
            let known = self.known.get_or_insert_with(|| Known {
                width: w,
                spans: vec![(f32::INFINITY, f32::INFINITY); (w * h) as usize],
                owner: vec![u32::MAX; (w * h) as usize],
                parts: 0,
            });
            let rendered: Vec<Vec<(u32, f32, f32)>> =
                poses.par_iter().map(|pose| render_span(mesh, pose, camera, w, h)).collect();
            for (i, list) in rendered.into_iter().enumerate() {
                for (k, a, b) in list {
                    let s = &mut known.spans[k as usize];
                    if a < s.0 {
                        *s = (a, b);
                        known.owner[k as usize] = known.parts + i as u32;
                    }
                }
            }
            known.parts += poses.len() as u32;
        }
        Ok(added)
    }

    /// What the located parts weigh and, when known, gravity's direction in the camera frame:
    /// a suction cup's grasp is then feasible only where its holding force is at least
    /// [`HOLD_SAFETY`] times the part's [`suction_load`], the arm lengthened by the gripper's
    /// margin.
    pub fn set_load(&mut self, load: Load, down: Option<Vector3>) {
        self.load = Some((load, down.filter(|d| d.norm() > 1e-9)));
    }

    /// The known-space image, after [`GraspScene::add_known`] on an organised scan.
    pub fn known(&self) -> Option<&Known> {
        self.known.as_ref()
    }

    /// Fills the depth image's pixels without a return where a camera ray meets one of the
    /// given boxes (half extents, pose in the camera frame) — the calibrated bin's walls and
    /// floor, whose steep inner faces a sensor often fails to return — with the box's depth.
    /// Returns how many pixels it filled.
    pub fn fill_with_boxes(&mut self, boxes: &[(Vector3, Pose)]) -> usize {
        let Some((depth, camera)) = &mut self.depth else { return 0 };
        let parts: Vec<(crate::gripper::GripperPart, Pose)> = boxes
            .iter()
            .map(|(h, p)| {
                let part = crate::gripper::GripperPart {
                    name: String::new(),
                    shape: crate::gripper::Shape::Cuboid { half: *h },
                    pose: *p,
                    finger: crate::gripper::Finger::None,
                };
                (part, p.inverse())
            })
            .collect();
        let mut filled = 0;
        for v in 0..depth.height() {
            for u in 0..depth.width() {
                if depth.get(u, v).is_some() {
                    continue;
                }
                let d = Vector3::new((u as Real - camera.cx) / camera.fx, (v as Real - camera.cy) / camera.fy, 1.0);
                let z = parts
                    .iter()
                    .filter_map(|(part, inv)| part.ray_interval(inv, &Point3::origin(), &d))
                    .map(|(z0, _)| z0)
                    .filter(|&z0| z0 > 0.0)
                    .fold(Real::INFINITY, Real::min);
                if z.is_finite() && depth.set(u, v, z).is_ok() {
                    filled += 1;
                }
            }
        }
        filled
    }

    fn near(&self, c: &Point3, r: Real, mut f: impl FnMut(&Point3)) {
        let (lo, hi) = (key(&(c - Vector3::repeat(r)), self.cell), key(&(c + Vector3::repeat(r)), self.cell));
        for i in lo.0..=hi.0 {
            for j in lo.1..=hi.1 {
                for k in lo.2..=hi.2 {
                    if let Some(list) = self.buckets.get(&(i, j, k)) {
                        for &n in list {
                            f(&self.points[n as usize]);
                        }
                    }
                }
            }
        }
    }
}

/// The pixels (index, entry depth, exit depth) whose rays meet the mesh at `pose`: its
/// triangles rasterised at the pixel centres (where the camera's rays pass), the depth
/// interpolated perspective-correctly, the nearest and the farthest kept per pixel.
fn render_span(mesh: &Mesh, pose: &Pose, camera: &CameraIntrinsics, w: u32, h: u32) -> Vec<(u32, f32, f32)> {
    let verts: Vec<Point3> = mesh.vertices().iter().map(|p| pose * p).collect();
    if verts.iter().any(|c| c.z <= 1e-3) {
        return Vec::new();
    }
    let screen: Vec<(Real, Real, Real)> = verts
        .iter()
        .map(|c| (camera.fx * c.x / c.z + camera.cx, camera.fy * c.y / c.z + camera.cy, 1.0 / c.z))
        .collect();
    let (mut u0, mut v0, mut u1, mut v1) = (Real::INFINITY, Real::INFINITY, Real::NEG_INFINITY, Real::NEG_INFINITY);
    for &(u, v, _) in &screen {
        (u0, v0, u1, v1) = (u0.min(u), v0.min(v), u1.max(u), v1.max(v));
    }
    let bu0 = u0.ceil().max(0.0) as i64;
    let bv0 = v0.ceil().max(0.0) as i64;
    let bu1 = (u1.floor() as i64).min(w as i64 - 1);
    let bv1 = (v1.floor() as i64).min(h as i64 - 1);
    if bu1 < bu0 || bv1 < bv0 {
        return Vec::new();
    }
    let bw = (bu1 - bu0 + 1) as usize;
    let mut span = vec![(f32::INFINITY, f32::NEG_INFINITY); bw * (bv1 - bv0 + 1) as usize];
    for f in mesh.faces() {
        let [a, b, c] = f.map(|k| screen[k as usize]);
        let area = (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0);
        if area.abs() < 1e-12 {
            continue;
        }
        let tu0 = a.0.min(b.0).min(c.0).ceil().max(bu0 as Real) as i64;
        let tv0 = a.1.min(b.1).min(c.1).ceil().max(bv0 as Real) as i64;
        let tu1 = (a.0.max(b.0).max(c.0).floor() as i64).min(bu1);
        let tv1 = (a.1.max(b.1).max(c.1).floor() as i64).min(bv1);
        for v in tv0..=tv1 {
            for u in tu0..=tu1 {
                let (x, y) = (u as Real, v as Real);
                let wa = ((b.0 - x) * (c.1 - y) - (b.1 - y) * (c.0 - x)) / area;
                let wb = ((c.0 - x) * (a.1 - y) - (c.1 - y) * (a.0 - x)) / area;
                let wc = 1.0 - wa - wb;
                if wa < 0.0 || wb < 0.0 || wc < 0.0 {
                    continue;
                }
                let z = (1.0 / (wa * a.2 + wb * b.2 + wc * c.2)) as f32;
                let s = &mut span[(v - bv0) as usize * bw + (u - bu0) as usize];
                *s = (s.0.min(z), s.1.max(z));
            }
        }
    }
    let mut out = Vec::new();
    for (k, &(a, b)) in span.iter().enumerate() {
        if a.is_finite() {
            let (u, v) = (bu0 as u32 + (k % bw) as u32, bv0 as u32 + (k / bw) as u32);
            out.push((v * w + u, a, b));
        }
    }
    out
}

fn key(p: &Point3, cell: Real) -> (i32, i32, i32) {
    ((p.x / cell).floor() as i32, (p.y / cell).floor() as i32, (p.z / cell).floor() as i32)
}

/// An orthographic depth image along z of a frame: pixel `(i, j)` is centred at
/// `x = x0 + i·px`, `y = y0 + j·px`; the nearest z per pixel, `INFINITY` where empty.
#[derive(Debug, Clone)]
pub struct OrthoImage {
    width: usize,
    height: usize,
    px: Real,
    x0: Real,
    y0: Real,
    z: Vec<Real>,
    tiles: Vec<Real>,
}

/// Tile edge of [`OrthoImage`]'s min map, pixels.
const TILE: usize = 8;

impl OrthoImage {
    /// The scan around the frame `t_cam_k` (within `half` of its origin across z, any depth),
    /// seen along its z.
    pub fn of_scan(scene: &GraspScene, t_cam_k: &Pose, half: Real, px: Real) -> OrthoImage {
        let n = ((2.0 * half / px).ceil() as usize).max(1);
        let mut img = OrthoImage {
            width: n,
            height: n,
            px,
            x0: -half + px / 2.0,
            y0: -half + px / 2.0,
            z: vec![Real::INFINITY; n * n],
            tiles: Vec::new(),
        };
        let t_k_cam = t_cam_k.inverse();
        let centre = Point3::from(t_cam_k.translation.vector);
        // Points within the prism's circumsphere (its depth is bounded by the gripper's reach).
        scene.near(&centre, half * 1.8, |p| {
            let q = t_k_cam * p;
            let (i, j) = (((q.x - img.x0) / px + 0.5).floor(), ((q.y - img.y0) / px + 0.5).floor());
            if i >= 0.0 && j >= 0.0 && (i as usize) < img.width && (j as usize) < img.height {
                let c = &mut img.z[j as usize * img.width + i as usize];
                if q.z < *c {
                    *c = q.z;
                }
            }
        });
        img.build_tiles();
        img
    }

    /// The depth at a pixel.
    #[inline]
    pub fn at(&self, i: usize, j: usize) -> Real {
        self.z[j * self.width + i]
    }

    /// The nearest depth over a pixel rectangle (inclusive), by 8 x 8 tiles.
    fn min_over(&self, i0: usize, j0: usize, i1: usize, j1: usize) -> Real {
        let tw = self.width.div_ceil(TILE);
        let mut m = Real::INFINITY;
        for tj in j0 / TILE..=j1 / TILE {
            for ti in i0 / TILE..=i1 / TILE {
                m = m.min(self.tiles[tj * tw + ti]);
            }
        }
        m
    }

    fn build_tiles(&mut self) {
        let (tw, th) = (self.width.div_ceil(TILE), self.height.div_ceil(TILE));
        self.tiles = vec![Real::INFINITY; tw * th];
        for j in 0..self.height {
            for i in 0..self.width {
                let t = &mut self.tiles[(j / TILE) * tw + i / TILE];
                *t = t.min(self.z[j * self.width + i]);
            }
        }
    }
}

/// Collision and threat volumes of a pose, m³, and the smallest gap between the gripper and
/// the surface in front of it, metres.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Volumes {
    /// Gripper volume behind the scan surface where its front is before it.
    pub collision: Real,
    /// Gripper volume wholly behind the scan surface (unseen space).
    pub threat: Real,
}

impl Volumes {
    /// `collision + k · threat`.
    pub fn penalty(&self, k: Real) -> Real {
        self.collision + k * self.threat
    }
}

/// The volumes of the gripper at `t_k_tcp` (in the image's frame) with the fingers at
/// `opening`, against the orthographic scan image.
pub fn volumes_ortho(gripper: &Gripper, opening: Real, t_k_tcp: &Pose, img: &OrthoImage) -> Volumes {
    let mut v = Volumes::default();
    let area = img.px * img.px;
    for part in &gripper.parts {
        let pose = t_k_tcp * part.pose_at(opening);
        let inv = pose.inverse();
        let corners = part.hull_corners(&pose);
        let (mut lo, mut hi) = (corners[0], corners[0]);
        for c in &corners {
            lo = lo.inf(c);
            hi = hi.sup(c);
        }
        let i0 = (((lo.x - img.x0) / img.px).floor().max(0.0)) as usize;
        let j0 = (((lo.y - img.y0) / img.px).floor().max(0.0)) as usize;
        let i1 = ((((hi.x - img.x0) / img.px).ceil()).max(0.0) as usize).min(img.width.saturating_sub(1));
        let j1 = ((((hi.y - img.y0) / img.px).ceil()).max(0.0) as usize).min(img.height.saturating_sub(1));
        if i0 > i1 || j0 > j1 {
            continue;
        }
        // Wholly in front of every surface under its footprint: nothing to count.
        if img.min_over(i0, j0, i1, j1) >= hi.z {
            continue;
        }
        let z_start = lo.z - 1.0;
        // The ray's origin and direction in the part's frame, stepped per pixel.
        let ld = inv.rotation * Vector3::z();
        let (ex, ey) = (inv.rotation * Vector3::x() * img.px, inv.rotation * Vector3::y() * img.px);
        let row0 = inv * Point3::new(img.x0 + i0 as Real * img.px, img.y0 + j0 as Real * img.px, z_start);
        for j in j0..=j1 {
            let mut o = row0 + ey * (j - j0) as Real;
            let row = &img.z[j * img.width..];
            for s in &row[i0..=i1] {
                let here = o;
                o += ex;
                let s = *s;
                if !s.is_finite() || s >= hi.z {
                    continue;
                }
                let Some((t0, t1)) = part.local_interval(&here, &ld) else { continue };
                let (upper, lower) = (z_start + t0, z_start + t1);
                if s <= upper {
                    v.threat += (lower - upper) * area;
                } else if s < lower {
                    v.collision += (lower - s) * area;
                }
            }
        }
    }
    v
}

/// The volumes of the gripper at `t_cam_tcp` against the depth image, along the camera's
/// rays (pinhole; each pixel's footprint at the depth of the gripper). A pixel without a
/// return takes the nearest depth within two pixels, or counts as threat when there is none:
/// a surface too steep or too shiny for the sensor may be there. Where `known` puts a located
/// part on the ray and the sensor returned its surface, something behind it, or nothing, the
/// part's span is occupied (collision), space before it free and space behind it unseen
/// (threat); see [`pixel_volumes`].
pub fn volumes_camera(
    gripper: &Gripper,
    opening: Real,
    t_cam_tcp: &Pose,
    depth: &DepthImage,
    camera: &CameraIntrinsics,
    known: Option<&Known>,
) -> Volumes {
    let mut v = Volumes::default();
    for part in &gripper.parts {
        let pose = t_cam_tcp * part.pose_at(opening);
        let inv = pose.inverse();
        let corners = part.hull_corners(&pose);
        if corners.iter().any(|c| c.z <= 1e-3) {
            // Reaches the camera: every ray through it is blocked; count it all as collision.
            v.collision += part.volume();
            continue;
        }
        let px: Vec<(Real, Real)> =
            corners.iter().map(|c| (camera.fx * c.x / c.z + camera.cx, camera.fy * c.y / c.z + camera.cy)).collect();
        let u0 = px.iter().map(|p| p.0).fold(Real::INFINITY, Real::min).floor().max(0.0) as u32;
        let v0 = px.iter().map(|p| p.1).fold(Real::INFINITY, Real::min).floor().max(0.0) as u32;
        let u1 = (px.iter().map(|p| p.0).fold(Real::NEG_INFINITY, Real::max).ceil().max(0.0) as u32)
            .min(depth.width().saturating_sub(1));
        let v1 = (px.iter().map(|p| p.1).fold(Real::NEG_INFINITY, Real::max).ceil().max(0.0) as u32)
            .min(depth.height().saturating_sub(1));
        for pv in v0..=v1 {
            for pu in u0..=u1 {
                let d = Vector3::new((pu as Real - camera.cx) / camera.fx, (pv as Real - camera.cy) / camera.fy, 1.0);
                // Parametrised by depth z (the ray's z component is 1).
                let Some((z0, z1)) = part.ray_interval(&inv, &Point3::origin(), &d) else { continue };
                let zmid = 0.5 * (z0 + z1);
                let area = (zmid / camera.fx) * (zmid / camera.fy);
                let span = known.and_then(|k| k.at(pu, pv));
                // No return: a surface too steep or too shiny for the sensor may be there. An
                // isolated hole takes the nearest depth around it (a sensor's edge artefact,
                // judged conservatively) unless a known part explains it.
                let zm =
                    depth.get(pu, pv).or_else(|| if span.is_some() { None } else { nearest_around(depth, pu, pv, 2) });
                let (c, t) = pixel_volumes(z0, z1, zm, span);
                v.collision += c * area;
                v.threat += t * area;
            }
        }
    }
    v
}

/// The collision and threat lengths of a gripper's span `[z0, z1]` (depths along a camera
/// ray) given the sensor's return `zm` (`None`: nothing) and the span `known` of a located
/// part on the ray.
///
/// Without a known part, or with a return more than [`KNOWN_TOLERANCE`] in front of it
/// (something else lies before the part): space before the return is free, the gripper's
/// span behind it is collision when the gripper's front is before it (it would push through
/// the surface) and threat when wholly behind it; no return at all is threat. When the known
/// part is the first thing on the ray: its span is collision, space before it free, and space
/// behind it threat — up to a return seen behind the part (the sensor saw past it: the pose
/// is a little off), where the rule without a part takes over.
pub fn pixel_volumes(z0: Real, z1: Real, zm: Option<Real>, known: Option<(Real, Real)>) -> (Real, Real) {
    let behind_surface = |z0: Real, z1: Real, s: Real| {
        if s <= z0 {
            (0.0, z1 - z0)
        } else if s < z1 {
            (z1 - s, 0.0)
        } else {
            (0.0, 0.0)
        }
    };
    match (zm, known) {
        (zm, Some((k0, k1))) if zm.is_none_or(|s| s >= k0 - KNOWN_TOLERANCE) => {
            let overlap = (z1.min(k1) - z0.max(k0)).max(0.0);
            // Behind the part: [max(z0, k1), z1].
            let (b0, b1) = (z0.max(k1), z1);
            let (c, t) = if b1 <= b0 {
                (0.0, 0.0)
            } else {
                match zm {
                    Some(s) if s > k1 + KNOWN_TOLERANCE => behind_surface(b0, b1, s),
                    _ => (0.0, b1 - b0),
                }
            };
            (overlap + c, t)
        }
        (Some(s), _) => behind_surface(z0, z1, s),
        (None, _) => (0.0, z1 - z0),
    }
}

/// The nearest (smallest) valid depth within `r` pixels of a pixel.
fn nearest_around(depth: &DepthImage, u: u32, v: u32, r: u32) -> Option<Real> {
    let mut best: Option<Real> = None;
    for y in v.saturating_sub(r)..=(v + r).min(depth.height().saturating_sub(1)) {
        for x in u.saturating_sub(r)..=(u + r).min(depth.width().saturating_sub(1)) {
            if let Some(z) = depth.get(x, y) {
                best = Some(best.map_or(z, |b: Real| b.min(z)));
            }
        }
    }
    best
}

/// How a suction cup's lip meets the scan: of its samples (the lip's points on the
/// orthographic image, every pixel of its disc on the depth image), the share with a surface
/// under it, and of those the share whose surface lies on the face (see [`SealCheck::holds`]
/// and the bounds of `SealCheck::of`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SealCheck {
    /// Share of the lip's points with a return under them.
    pub seen: Real,
    /// Share of those on the face: within the flatness beyond the lip's plane, half of it
    /// before, on the picked part.
    pub on_plane: Real,
}

impl SealCheck {
    /// Least share of the lip seen for a seal to count.
    pub const MIN_SEEN: Real = 0.6;
    /// Least share of the seen lip on its plane (a few stray returns at the rim pass; a
    /// neighbour's tooth under 8 % of the lip did at 0.9).
    pub const MIN_ON_PLANE: Real = 0.95;

    /// Whether the lip seals: enough of it seen, and nearly all of that on its plane.
    pub fn holds(&self) -> bool {
        self.seen >= Self::MIN_SEEN && self.on_plane >= Self::MIN_ON_PLANE
    }

    /// From each lip point's surface distance beyond the lip's plane (along the approach;
    /// `None` unseen, infinite off the part): a point is on the face when its surface lies at
    /// most the flatness beyond the plane (a curved face sagging away, what the bellows reach)
    /// and at most half the flatness before it (something rising towards the lip: a
    /// neighbour's edge that the cup would land on, which the volumes miss when it lies within
    /// [`KNOWN_TOLERANCE`] of the picked part's known surface).
    fn of(deviations: impl Iterator<Item = Option<Real>>, flatness: Real) -> SealCheck {
        let (mut n, mut seen, mut on) = (0usize, 0usize, 0usize);
        for d in deviations {
            n += 1;
            if let Some(d) = d {
                seen += 1;
                on += usize::from((-0.5 * flatness..=flatness).contains(&d));
            }
        }
        SealCheck { seen: seen as Real / n.max(1) as Real, on_plane: on as Real / seen.max(1) as Real }
    }
}

/// The lip's sample points in the TCP frame: the centre and rings at a third, two thirds and
/// all of its radius (1 + 8 + 12 + 16 points).
pub fn lip_points(seal: &Seal) -> Vec<Point3> {
    let mut out = vec![Point3::origin()];
    for (ring, n) in [(1.0 / 3.0, 8), (2.0 / 3.0, 12), (1.0, 16)] {
        let r = seal.radius * ring;
        out.extend((0..n).map(|k| {
            let a = std::f64::consts::TAU * k as Real / n as Real;
            Point3::new(r * a.cos(), r * a.sin(), 0.0)
        }));
    }
    out
}

/// Where a cup's lip meets solids along its approach: each lip point's first hit
/// ([`LipContact::firsts`]: the solid's index and the surface's distance beyond the lip's
/// plane) and the candidate solid most of them meet first (`part`). What the simulator's
/// suction pick and `grasp_eval`'s exact check judge a seal by on the true parts.
#[derive(Debug, Clone, PartialEq)]
pub struct LipContact {
    /// Per lip point (as [`lip_points`]), the first solid hit and its distance beyond the lip.
    pub firsts: Vec<Option<(usize, Real)>>,
    /// Of solids `0..candidates`, the one most lip points meet first (none when no point does).
    pub part: Option<usize>,
}

impl LipContact {
    /// Least share of the lip's points on the part for a seal.
    pub const MIN_SHARE: Real = 0.9;

    /// The lip of a cup at `t_tcp` cast along its approach from 2 cm behind the lip (up to
    /// 2 cm beyond it) with `cast(origin, direction, reach)`, which gives the first solid hit
    /// and the distance to it; the part is chosen among the solids `0..candidates`.
    pub fn cast(
        seal: &Seal,
        t_tcp: &Pose,
        candidates: usize,
        cast: impl Fn(&Point3, &Vector3, Real) -> Option<(usize, Real)>,
    ) -> LipContact {
        let back = 0.02;
        let approach = t_tcp.rotation * Vector3::z();
        let firsts: Vec<Option<(usize, Real)>> = lip_points(seal)
            .iter()
            .map(|q| cast(&(t_tcp * q - approach * back), &approach, 2.0 * back).map(|(k, t)| (k, t - back)))
            .collect();
        let mut counts = vec![0usize; candidates];
        for (k, _) in firsts.iter().flatten() {
            if let Some(c) = counts.get_mut(*k) {
                *c += 1;
            }
        }
        let part = (0..candidates).max_by_key(|&k| counts[k]).filter(|&k| counts[k] > 0);
        LipContact { firsts, part }
    }

    /// The distances beyond the lip of the points that meet the part within the flatness.
    pub fn on_part(&self, flatness: Real) -> Vec<Real> {
        let Some(part) = self.part else { return Vec::new() };
        self.firsts.iter().flatten().filter(|(k, d)| *k == part && d.abs() <= flatness).map(|(_, d)| *d).collect()
    }

    /// Whether the lip seals on the part: [`Self::MIN_SHARE`] of its points within the flatness.
    pub fn seals(&self, flatness: Real) -> bool {
        self.on_part(flatness).len() as Real >= Self::MIN_SHARE * self.firsts.len() as Real
    }
}

/// The seal of a cup at `t_k_tcp` (in the image's frame) on the orthographic scan image: each
/// lip point's surface is the nearest depth at its pixel.
pub fn seal_ortho(seal: &Seal, t_k_tcp: &Pose, img: &OrthoImage) -> SealCheck {
    let c = Point3::from(t_k_tcp.translation.vector);
    let n = t_k_tcp.rotation * Vector3::z();
    SealCheck::of(
        lip_points(seal).iter().map(|p| {
            let q = t_k_tcp * p;
            let (i, j) = (((q.x - img.x0) / img.px + 0.5).floor(), ((q.y - img.y0) / img.px + 0.5).floor());
            if i < 0.0 || j < 0.0 || i as usize >= img.width || j as usize >= img.height {
                return None;
            }
            let z = img.at(i as usize, j as usize);
            z.is_finite().then(|| n.dot(&(Point3::new(q.x, q.y, z) - c)))
        }),
        seal.flatness,
    )
}

/// The seal of a cup at `t_cam_tcp` on the depth image, over every pixel whose ray meets the
/// lip's disc: its surface is the sensor's return there (a pixel without one is unseen).
/// With the located parts known and the index of the one picked, a pixel where another
/// located part, or none, is the nearest along the ray is off the part (the lip would
/// straddle the gap between two parts lying level).
pub fn seal_camera(
    seal: &Seal,
    t_cam_tcp: &Pose,
    depth: &DepthImage,
    camera: &CameraIntrinsics,
    on: Option<(&Known, usize)>,
) -> SealCheck {
    let c = Point3::from(t_cam_tcp.translation.vector);
    let n = t_cam_tcp.rotation * Vector3::z();
    let rim: Vec<Point3> = (0..16)
        .map(|k| {
            let a = std::f64::consts::TAU * k as Real / 16.0;
            t_cam_tcp * Point3::new(seal.radius * a.cos(), seal.radius * a.sin(), 0.0)
        })
        .collect();
    if rim.iter().any(|q| q.z <= 1e-3) {
        return SealCheck::default();
    }
    let (mut u0, mut v0, mut u1, mut v1) = (Real::INFINITY, Real::INFINITY, Real::NEG_INFINITY, Real::NEG_INFINITY);
    for q in &rim {
        let (u, v) = (camera.fx * q.x / q.z + camera.cx, camera.fy * q.y / q.z + camera.cy);
        (u0, v0, u1, v1) = (u0.min(u), v0.min(v), u1.max(u), v1.max(v));
    }
    let (w, h) = (depth.width() as Real, depth.height() as Real);
    let (u0, v0) = (u0.floor().max(0.0) as u32, v0.floor().max(0.0) as u32);
    let (u1, v1) = (u1.ceil().min(w - 1.0).max(0.0) as u32, v1.ceil().min(h - 1.0).max(0.0) as u32);
    let mut out = Vec::new();
    for pv in v0..=v1 {
        for pu in u0..=u1 {
            let d = Vector3::new((pu as Real - camera.cx) / camera.fx, (pv as Real - camera.cy) / camera.fy, 1.0);
            let nd = n.dot(&d);
            if nd.abs() < 1e-9 {
                continue;
            }
            // Where the pixel's ray meets the lip's plane; inside the lip or not.
            let t = n.dot(&c.coords) / nd;
            if (Point3::from(d * t) - c).norm() > seal.radius {
                continue;
            }
            out.push(depth.get(pu, pv).map(|z| match on {
                Some((known, part)) if known.owner(pu, pv) != Some(part) => Real::INFINITY,
                _ => (z - t) * nd,
            }));
        }
    }
    SealCheck::of(out.into_iter(), seal.flatness)
}

/// A planned grasp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grasp {
    /// Index of the located part.
    pub part: usize,
    /// Index of the KGF.
    pub kgf: usize,
    /// `T_cam_tcp`.
    pub pose: Pose,
    /// Finger opening, metres.
    pub opening: Real,
    /// The DOF values chosen.
    pub dof_values: [Real; 2],
    /// The penalty of the chosen pose (re-checked along the camera's rays when the scan is
    /// organised), m³.
    pub penalty: Real,
    /// Its collision and threat volumes.
    pub volumes: Volumes,
    /// DOF steps from the chosen value to the nearest infeasible one (the DOF's whole range
    /// when none is; 0 when the grasp is infeasible).
    pub clearance: usize,
    /// A suction cup's seal at the chosen pose (checked along the camera's rays when the scan
    /// is organised); `None` for other grippers.
    pub seal: Option<SealCheck>,
    /// The force a suction cup must hold at the chosen pose, newtons: [`HOLD_SAFETY`] ×
    /// [`suction_load`] with the arm lengthened by the gripper's margin (`None` for other
    /// grippers, or when the scene has no [`Load`]).
    pub load: Option<Real>,
    /// Whether the penalty is within the gripper's tolerance (and a suction cup seals and
    /// holds the part's load).
    pub feasible: bool,
    /// The KGF's priority.
    pub priority: i32,
}

/// The values of up to two DOFs and their motions.
fn dof_grid(dofs: &[Dof]) -> Vec<([usize; 2], [Real; 2], Pose)> {
    let n0 = dofs.first().map_or(1, |d| d.steps());
    let n1 = dofs.get(1).map_or(1, |d| d.steps());
    let mut out = Vec::with_capacity(n0 * n1);
    for a in 0..n0 {
        for b in 0..n1 {
            let va = dofs.first().map_or(0.0, |d| d.value(a));
            let vb = dofs.get(1).map_or(0.0, |d| d.value(b));
            let m0 = dofs.first().map_or(Pose::identity(), |d| d.motion(va));
            let m1 = dofs.get(1).map_or(Pose::identity(), |d| d.motion(vb));
            out.push(([a, b], [va, vb], m0 * m1));
        }
    }
    out
}

/// How far the gripper reaches from its TCP, metres (bounding the scan image).
fn reach(gripper: &Gripper, opening: Real) -> Real {
    gripper
        .parts
        .iter()
        .flat_map(|p| p.hull_corners(&p.pose_at(opening)))
        .map(|c| c.coords.xy().norm())
        .fold(0.0, Real::max)
}

/// Plans one KGF of one located part (`t_cam_part`). A suction cup's owner test takes
/// `ids.0` as the part's index among the poses given to [`GraspScene::add_known`] (the cell
/// and `binpick grasp` give it the located parts, in the order planned).
pub fn plan_kgf(
    scene: &GraspScene,
    gripper: &Gripper,
    t_cam_part: &Pose,
    kgf: &Kgf,
    ids: (usize, usize),
    o: &PlanOptions,
) -> Grasp {
    // A suction cup is planned standing back from its grasp pose (see [`Gripper::standoff`]),
    // and must seal there.
    let standoff = gripper.standoff();
    // The lip is checked grown by the margin too: the face must reach past it by the
    // localisation's error.
    let seal = gripper.seal.map(|s| Seal { radius: s.radius + gripper.margin, ..s });
    // The lip as it is, and the margin, for the hold.
    let (lip, margin) = (gripper.seal.map(|s| s.radius), gripper.margin);
    let grown = gripper.grown();
    let gripper = &grown;
    let t_cam_k = t_cam_part * kgf.base;
    let grid = dof_grid(&kgf.dofs);
    // The image must hold the gripper at every DOF value.
    let translation: Real = kgf
        .dofs
        .iter()
        .filter(|d| d.kind == crate::gripper::DofKind::Translation)
        .map(|d| d.min.abs().max(d.max.abs()))
        .sum();
    let half = reach(gripper, kgf.opening) + translation + 2.0 * o.pixel;
    let img = OrthoImage::of_scan(scene, &t_cam_k, half, o.pixel);
    let k = gripper.threat_weight;
    let penalties: Vec<Real> =
        grid.iter().map(|(_, _, m)| volumes_ortho(gripper, kgf.opening, &(m * standoff), &img).penalty(k)).collect();
    // The load the cup must hold at a DOF value (with the part's weight known), the arm
    // lengthened by the margin (the pose's error).
    let load_at = |m: &Pose| -> Option<Real> {
        let (radius, (l, down)) = (lip?, scene.load.as_ref()?);
        Some(HOLD_SAFETY * suction_load(l, t_cam_part, &(t_cam_k * m), radius, down.as_ref(), margin))
    };
    let holds = |m: &Pose| load_at(m).is_none_or(|f| f <= gripper.force);
    let seals_and_holds = |m: &Pose| holds(m) && seal.is_none_or(|s| seal_ortho(&s, m, &img).holds());
    let feasible: Vec<bool> =
        penalties.iter().zip(&grid).map(|(&p, (_, _, m))| p <= gripper.tolerance && seals_and_holds(m)).collect();
    let n0 = kgf.dofs.first().map_or(1, |d| d.steps());
    let n1 = kgf.dofs.get(1).map_or(1, |d| d.steps());
    let cyclic = |d: Option<&Dof>, n: usize| {
        d.is_some_and(|d| {
            d.kind == crate::gripper::DofKind::Rotation
                && (n as Real * d.step - std::f64::consts::TAU).abs() < d.step * 0.5
        })
    };
    let (c0, c1) = (cyclic(kgf.dofs.first(), n0), cyclic(kgf.dofs.get(1), n1));
    // Distance (Chebyshev, in steps) to the nearest infeasible value: brute force over the
    // infeasible ones (at most a few thousand values in all).
    let bad: Vec<[usize; 2]> = grid.iter().zip(&feasible).filter(|(_, &f)| !f).map(|(g, _)| g.0).collect();
    let step_dist = |a: usize, b: usize, n: usize, cyc: bool| {
        let d = a.abs_diff(b);
        if cyc {
            d.min(n - d)
        } else {
            d
        }
    };
    let room = |g: [usize; 2]| -> usize {
        bad.iter().map(|b| step_dist(g[0], b[0], n0, c0).max(step_dist(g[1], b[1], n1, c1))).min().unwrap_or(n0.max(n1))
    };
    let nominal = |v: [Real; 2]| v[0].abs() + v[1].abs();
    let rooms: Vec<usize> = (0..grid.len()).map(|i| if feasible[i] { room(grid[i].0) } else { 0 }).collect();
    let mut order: Vec<usize> = (0..grid.len()).collect();
    order.sort_by(|&a, &b| {
        feasible[b]
            .cmp(&feasible[a])
            .then(rooms[b].cmp(&rooms[a]))
            .then(penalties[a].total_cmp(&penalties[b]))
            .then(nominal(grid[a].1).total_cmp(&nominal(grid[b].1)))
    });
    // Re-check along the camera's rays when the scan has a depth image: the through-the-gripper
    // image takes everything behind the seen surface along the approach for unseen, which a
    // tilted approach gets wrong both ways. Values are re-checked best first and the first that
    // passes is taken (the re-check decides); after a value fails, its neighbours (an eighth of
    // each DOF's range, at least two steps) are passed over, so that the re-checks visit
    // different regions of the DOF space rather than one region that the image got wrong (next
    // to a bin wall, whose steep faces the sensor loses, the image sees nothing in the way).
    let check = |i: usize| match &scene.depth {
        Some((d, cam)) => (
            volumes_camera(gripper, kgf.opening, &(t_cam_k * grid[i].2 * standoff), d, cam, scene.known.as_ref()),
            seal.map(|s| seal_camera(&s, &(t_cam_k * grid[i].2), d, cam, scene.known.as_ref().map(|k| (k, ids.0)))),
        ),
        None => (
            volumes_ortho(gripper, kgf.opening, &(grid[i].2 * standoff), &img),
            seal.map(|s| seal_ortho(&s, &grid[i].2, &img)),
        ),
    };
    let passes = |i: usize, v: &(Volumes, Option<SealCheck>)| {
        v.0.penalty(k) <= gripper.tolerance && v.1.is_none_or(|s| s.holds()) && holds(&grid[i].2)
    };
    let tries = if scene.depth.is_some() { RECHECKS } else { 1 };
    let (s0, s1) = ((n0 / 8).max(2), (n1 / 8).max(2));
    let near =
        |a: [usize; 2], b: [usize; 2]| step_dist(a[0], b[0], n0, c0) <= s0 && step_dist(a[1], b[1], n1, c1) <= s1;
    let mut chosen = None;
    let mut failed: Vec<[usize; 2]> = Vec::new();
    for &i in &order {
        if failed.len() >= tries {
            break;
        }
        if failed.iter().any(|f| near(*f, grid[i].0)) {
            continue;
        }
        let v = check(i);
        if passes(i, &v) {
            chosen = Some((i, v));
            break;
        }
        failed.push(grid[i].0);
    }
    let (i, (volumes, seal), ok) = match chosen {
        Some((i, v)) => (i, v, true),
        None => {
            let i = order[0];
            (i, check(i), false)
        }
    };
    Grasp {
        part: ids.0,
        kgf: ids.1,
        pose: t_cam_k * grid[i].2,
        opening: kgf.opening,
        dof_values: grid[i].1,
        penalty: volumes.penalty(k),
        volumes,
        clearance: if ok { rooms[i] } else { 0 },
        seal,
        load: load_at(&grid[i].2),
        feasible: ok,
        priority: kgf.priority,
    }
}

/// DOF values re-checked along the camera's rays per KGF, best first.
const RECHECKS: usize = 24;

/// Plans every KGF of every located part in parallel; grasps best first (feasible, then
/// least penalty, then most clearance, then priority).
///
/// # Errors
/// A bad pixel size.
pub fn plan_grasps(
    scene: &GraspScene,
    gripper: &Gripper,
    parts: &[Pose],
    kgfs: &[Kgf],
    o: &PlanOptions,
) -> Result<Vec<Grasp>> {
    o.validate()?;
    let jobs: Vec<(usize, usize)> = (0..parts.len()).flat_map(|p| (0..kgfs.len()).map(move |k| (p, k))).collect();
    let mut out: Vec<Grasp> =
        jobs.par_iter().map(|&(p, k)| plan_kgf(scene, gripper, &parts[p], &kgfs[k], (p, k), o)).collect();
    out.sort_by(|a, b| {
        b.feasible
            .cmp(&a.feasible)
            .then(a.penalty.total_cmp(&b.penalty))
            .then(b.clearance.cmp(&a.clearance))
            .then(a.priority.cmp(&b.priority))
            .then(a.part.cmp(&b.part))
            .then(a.kgf.cmp(&b.kgf))
    });
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_parts_turn_unseen_space_into_free_or_occupied() {
        // No part: behind the return is threat, through it collision, no return threat.
        let (c, t) = pixel_volumes(0.5, 0.6, Some(0.4), None);
        assert!(c == 0.0 && (t - 0.1).abs() < 1e-12);
        let (c, t) = pixel_volumes(0.5, 0.6, Some(0.55), None);
        assert!((c - 0.05).abs() < 1e-12 && t == 0.0);
        assert_eq!(pixel_volumes(0.5, 0.6, None, None), (0.0, 0.6 - 0.5));
        // A part spans [0.45, 0.52]; the sensor lost its steep face (no return): a finger
        // wholly before it is free, one reaching into it collides by the overlap, and the rest
        // behind the part is threat.
        assert_eq!(pixel_volumes(0.40, 0.44, None, Some((0.45, 0.52))), (0.0, 0.0));
        let (c, t) = pixel_volumes(0.40, 0.50, None, Some((0.45, 0.52)));
        assert!((c - 0.05).abs() < 1e-12 && t == 0.0, "{c} {t}");
        let (c, t) = pixel_volumes(0.50, 0.60, None, Some((0.45, 0.52)));
        assert!((c - 0.02).abs() < 1e-12 && (t - 0.08).abs() < 1e-12, "{c} {t}");
        // The sensor returned the part's surface (within the tolerance): the same.
        assert_eq!(pixel_volumes(0.40, 0.44, Some(0.4495), Some((0.45, 0.52))), (0.0, 0.0));
        // Something seen well before the part: the rule without it.
        assert_eq!(pixel_volumes(0.40, 0.44, Some(0.30), Some((0.45, 0.52))), (0.0, 0.44 - 0.40));
        // The sensor saw past the part (at 0.58): free up to there, collision beyond.
        let (c, t) = pixel_volumes(0.53, 0.60, Some(0.58), Some((0.45, 0.52)));
        assert!((c - 0.02).abs() < 1e-12 && t == 0.0, "{c} {t}");
    }

    #[test]
    fn a_known_box_is_rendered_along_the_camera_rays() {
        let camera = CameraIntrinsics::new(500.0, 500.0, 32.0, 24.0, 64, 48).unwrap();
        let depth = DepthImage::new(64, 48, vec![0.0; 64 * 48]).unwrap();
        let mut scene = GraspScene::new(Vec::new(), Some((depth, camera)));
        let cube = Mesh::cuboid(Vector3::repeat(0.01));
        let at =
            Pose::from_parts(binpick_core::Translation3::new(0.0, 0.0, 0.5), binpick_core::UnitQuaternion::identity());
        let added = scene.add_known(&cube, &[at]).unwrap();
        assert!(added >= 500);
        let known = scene.known().unwrap();
        let (a, b) = known.at(32, 24).unwrap();
        assert!((a - 0.49).abs() < 1e-6 && (b - 0.51).abs() < 1e-6, "{a} {b}");
        // 10 mm at 0.49 m is about 10 px from the centre: the corners of the image see nothing.
        assert!(known.at(0, 0).is_none() && known.at(32 + 12, 24).is_none());
        assert!(known.at(32 + 9, 24).is_some());
    }
}
