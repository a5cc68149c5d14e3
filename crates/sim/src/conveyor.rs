//! Conveyor scenes: pistons on a belt seen from above by a gray camera, with the exact image
//! ellipse of every visible circular edge (the piston paper's section 2 input).
//!
//! Frames: the world frame lies in the belt (z up); the camera looks straight down from
//! `camera_height`. A piston **facing up** stands on its crown with the cavity open towards the
//! camera; its visible circular edges are the outer rim (radius `radius`) and the cavity rim
//! (`cavity_radius`), both in the plane of the open end. A piston **facing forwards** lies on
//! its skirt with the pin-hole axis vertical; its visible circular edges are the pin hole and,
//! seen obliquely, the rims of whichever end turns towards the camera. The ground truth lists
//! every circular edge of every piston (open end, crown, shoulder, pin hole) with its occluded
//! fraction, so that edges on faces turned away come out hidden rather than missing.
//!
//! Rendering: the piston meshes are rasterised ([`crate::render`]); the pin hole, which the
//! mesh does not cut, is added per pixel — a pixel whose first surface point on a lying piston
//! lies within the bore radius of the bore's axis shows the inside of the bore. The hole's edge
//! is the intersection of the bore with the curved skirt, a saddle curve; its ground-truth
//! ellipse is the image of the bore's circle in the plane tangent to the skirt's top, which
//! the curve leaves by at most `pin_hole_radius² / (2 radius)` (1.4 mm for the default piston)
//! in depth and by nothing in the belt plane.
//!
//! The image: Lambertian shading under a light beside the camera (the inside of a cavity and
//! of a bore, shaded by their walls, get a dim ambient level), a belt with a random
//! texture, a brightness gradient (lighting variation), Gaussian blur, Gaussian noise, and
//! optionally a JPEG round trip. Each ellipse's occluded fraction is the share of 720 points of
//! its circle that are hidden (another surface nearer than it at that pixel) or off the image.

use binpick_core::ellipse::circle_image;
use binpick_core::{CameraIntrinsics, Point2, Point3, Pose, Real, Rotation3, Translation3, UnitQuaternion, Vector3};
use image::GrayImage;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;

use crate::error::{Result, SimError};
use crate::render::{camera_side_light, render, RenderBuffers, RenderItem, RenderOptions, NO_INSTANCE};
use crate::scene::camera_above;
use crate::shapes::{piston, plane, PistonParams};

/// The instance id of the belt.
pub const BELT_INSTANCE: u32 = u32::MAX - 3;

/// The instance id of the first occluding bar (the k-th has `OCCLUDER_INSTANCE - k`).
pub const OCCLUDER_INSTANCE: u32 = u32::MAX - 16;

/// Everything that defines a conveyor scene.
#[derive(Debug, Clone, PartialEq)]
pub struct ConveyorOptions {
    /// The piston.
    pub piston: PistonParams,
    /// Number of pistons.
    pub pistons: usize,
    /// How many of them face forwards (lie on their side).
    pub facing_forward: usize,
    /// Seed of placement, lighting and noise.
    pub seed: u64,
    /// The camera.
    pub camera: CameraIntrinsics,
    /// Camera height above the belt, metres.
    pub camera_height: Real,
    /// Standard deviation of the image noise, grey levels.
    pub noise_sigma: Real,
    /// Standard deviation of the Gaussian blur, pixels (0: none).
    pub blur_sigma: Real,
    /// JPEG quality of a lossy round trip (None: no JPEG artefacts).
    pub jpeg_quality: Option<u8>,
    /// Flat bars (a guide rail, a gripper finger, a cable) laid across pistons above the belt,
    /// hiding parts of their rims (default 0).
    pub occluders: usize,
    /// Where the bars' centre lines cross, in piston radii from the piston's centre (drawn
    /// uniformly from this range, either side; default 0.5–1.3: a bar hides a cap of the rim
    /// and leaves most of it whole; 0–0.3 cuts rims into two halves).
    pub occluder_offset: [Real; 2],
}

impl ConveyorOptions {
    /// A 1024x768 camera 0.8 m above the belt, noise σ 8, blur σ 1, no JPEG.
    pub fn new(pistons: usize, facing_forward: usize, seed: u64) -> Self {
        Self {
            piston: PistonParams::default(),
            pistons,
            facing_forward,
            seed,
            camera: CameraIntrinsics {
                fx: 1200.0,
                fy: 1200.0,
                cx: 511.5,
                cy: 383.5,
                width: 1024,
                height: 768,
                distortion: None,
            },
            camera_height: 0.8,
            noise_sigma: 8.0,
            blur_sigma: 1.0,
            jpeg_quality: None,
            occluders: 0,
            occluder_offset: [0.5, 1.3],
        }
    }
}

/// One visible circular edge.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EllipseTruth {
    /// Which edge: `outer_rim` and `cavity_rim` (the open end), `crown_rim` (the closed end),
    /// `shoulder` (the skirt's edge at the crown band's step, 1.5 mm outside the crown rim for
    /// the default piston: a seam that scorers treat as "don't care") or `pin_hole` (lying
    /// pistons only).
    pub kind: &'static str,
    /// Centre x, pixels.
    pub cx: Real,
    /// Centre y, pixels.
    pub cy: Real,
    /// Semi-major axis, pixels.
    pub a: Real,
    /// Semi-minor axis, pixels.
    pub b: Real,
    /// Angle of the major axis, radians, in (−π/2, π/2].
    pub angle: Real,
    /// Fraction of the edge hidden by other surfaces or outside the image.
    pub occluded_fraction: Real,
    /// Fraction of the edge, in view or not, across which the noise-free image changes by less
    /// than 12 grey levels (two surfaces shaded alike, such as a lying piston's crown turned
    /// from the light against the dark belt): an edge no image shows, hidden or not.
    pub faint_fraction: Real,
}

/// Ground truth of one piston.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PistonTruth {
    /// Instance id.
    pub id: u32,
    /// `up` or `forward`.
    pub facing: &'static str,
    /// `T_cam_part`, 4x4 row-major.
    pub pose: [[Real; 4]; 4],
    /// Centre of the piston on the belt (world x, y), metres.
    pub belt_position: [Real; 2],
    /// For a piston facing forwards, the direction of its axis (open end to crown) on the
    /// belt, radians from world +x.
    pub axis_angle: Option<Real>,
    /// Its visible circular edges.
    pub ellipses: Vec<EllipseTruth>,
}

/// Ground truth of a conveyor scene (`truth.json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConveyorTruth {
    /// Seed.
    pub seed: u64,
    /// `T_world_cam`, 4x4 row-major (world = belt frame).
    pub t_world_cam: [[Real; 4]; 4],
    /// The piston's parameters.
    pub piston: PistonParams,
    /// The pistons.
    pub pistons: Vec<PistonTruth>,
}

/// A generated conveyor scene.
#[derive(Debug, Clone)]
pub struct ConveyorScene {
    /// The camera.
    pub camera: CameraIntrinsics,
    /// The camera image.
    pub image: GrayImage,
    /// Ground truth.
    pub truth: ConveyorTruth,
}

/// Places pistons without overlap: (pose in the world, facing forwards?).
fn place(o: &ConveyorOptions, rng: &mut rand_chacha::ChaCha8Rng) -> Result<Vec<(Pose, bool)>> {
    let p = &o.piston;
    // Half the belt area the camera sees, with a margin of a piston radius.
    let half_w = o.camera_height * (o.camera.width as Real / 2.0) / o.camera.fx - p.shape.radius * 1.5;
    let half_h = o.camera_height * (o.camera.height as Real / 2.0) / o.camera.fy - p.shape.radius * 1.5;
    let mut placed: Vec<(Pose, bool, Point2, Real)> = Vec::new();
    for k in 0..o.pistons {
        let forward = k < o.facing_forward;
        // Bounding circle on the belt, about the footprint's centre.
        let reach =
            if forward { (p.shape.radius.powi(2) + (p.shape.height / 2.0).powi(2)).sqrt() } else { p.shape.radius };
        let mut ok = None;
        for _ in 0..2000 {
            let c = Point2::new(rng.random_range(-half_w..half_w), rng.random_range(-half_h..half_h));
            if placed.iter().all(|(_, _, q, r)| (q - c).norm() >= r + reach + 0.002) {
                ok = Some(c);
                break;
            }
        }
        let c = ok.ok_or_else(|| {
            SimError::param("pistons", o.pistons as Real, "do not fit on the visible belt without overlapping")
        })?;
        let yaw: Real = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        let pose = if forward {
            // Part x (pin-hole axis) up, part z (the axis) along the yaw on the belt.
            let axis = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
            let x = Vector3::z();
            let y = axis.cross(&x);
            let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_basis_unchecked(&[x, y, axis]));
            // The open end's centre sits half a height back from the footprint's centre.
            let origin = Vector3::new(c.x, c.y, p.shape.radius) - axis * (p.shape.height / 2.0);
            Pose::from_parts(Translation3::from(origin), rot)
        } else {
            let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
                * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
            Pose::from_parts(Translation3::new(c.x, c.y, p.shape.height), rot)
        };
        placed.push((pose, forward, c, reach));
    }
    Ok(placed.into_iter().map(|(pose, f, _, _)| (pose, f)).collect())
}

/// Bars across random pistons, above the tallest of them (world frame): each 20 cm long,
/// 1–2.5 cm wide and 6 mm thick, its centre line [`ConveyorOptions::occluder_offset`] piston
/// radii from the piston's centre.
/// They come from their own random stream, so that adding bars leaves the pistons, lighting and
/// noise of a seed as they were.
fn occluder_bars(o: &ConveyorOptions, placed: &[(Pose, bool)]) -> Result<Vec<(binpick_core::Mesh, Pose)>> {
    if o.occluders > 64 {
        return Err(SimError::param("occluders", o.occluders as Real, "must be at most 64"));
    }
    let [lo, hi] = o.occluder_offset;
    if !(lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo <= hi && hi <= 3.0) {
        return Err(SimError::param("occluder_offset", hi, "must be a range within [0, 3] radii"));
    }
    let p = &o.piston;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(o.seed ^ 0x6f63_636c_7564_6572);
    let top = p.shape.height.max(2.0 * p.shape.radius) + 0.01;
    let mut out = Vec::with_capacity(o.occluders);
    for k in 0..o.occluders {
        let (pose, forward) = &placed[rng.random_range(0..placed.len())];
        let centre =
            if *forward { pose * Point3::new(0.0, 0.0, p.shape.height / 2.0) } else { pose * Point3::origin() };
        let dir: Real = rng.random_range(0.0..std::f64::consts::PI);
        let [lo, hi] = o.occluder_offset;
        let offset = if lo < hi { rng.random_range(lo..hi) } else { lo };
        let offset = offset * p.shape.radius * if rng.random::<bool>() { 1.0 } else { -1.0 };
        let width = rng.random_range(0.01..0.025);
        let along = Vector3::new(dir.cos(), dir.sin(), 0.0);
        let across = Vector3::new(-dir.sin(), dir.cos(), 0.0);
        let c = Vector3::new(centre.x, centre.y, 0.0) + across * offset + along * rng.random_range(-0.03..0.03);
        let mesh = binpick_core::Mesh::cuboid(Vector3::new(0.1, width / 2.0, 0.003));
        let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), dir);
        // Stacked bars do not share a plane.
        let z = top + 0.003 + 0.007 * k as Real;
        out.push((mesh, Pose::from_parts(Translation3::new(c.x, c.y, z), rot)));
    }
    Ok(out)
}

/// The checks every conveyor render needs.
fn check(o: &ConveyorOptions) -> Result<()> {
    o.piston.validate()?;
    o.camera.validate()?;
    for (name, v) in [("noise_sigma", o.noise_sigma), ("blur_sigma", o.blur_sigma)] {
        if !(v.is_finite() && (0.0..=50.0).contains(&v)) {
            return Err(SimError::param(name, v, "must be in [0, 50]"));
        }
    }
    if !(o.camera_height > o.piston.shape.height * 2.0 && o.camera_height.is_finite()) {
        return Err(SimError::param("camera_height", o.camera_height, "must be well above the pistons"));
    }
    Ok(())
}

/// Makes a conveyor scene.
///
/// # Errors
/// [`SimError::InvalidParameter`] for zero pistons, more facing forwards than pistons, bad
/// image parameters, or pistons that do not fit in view.
pub fn make_conveyor_scene(o: &ConveyorOptions) -> Result<ConveyorScene> {
    if o.pistons == 0 {
        return Err(SimError::param("pistons", 0.0, "must be >= 1"));
    }
    if o.facing_forward > o.pistons {
        return Err(SimError::param("facing_forward", o.facing_forward as Real, "cannot exceed the number of pistons"));
    }
    check(o)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(o.seed);
    let placed = place(o, &mut rng)?;
    render_placed(o, &placed, rng)
}

/// Renders the belt with pistons at `poses` (`T_world_piston`, e.g. after some were pushed
/// or picked): the camera, lighting and noise of `o` (its seed; `o.pistons` and
/// `o.facing_forward` are not used). A piston whose axis is nearer horizontal than vertical
/// shows its pin hole.
///
/// # Errors
/// As [`make_conveyor_scene`]; no pistons.
pub fn render_conveyor(o: &ConveyorOptions, poses: &[Pose]) -> Result<ConveyorScene> {
    if poses.is_empty() {
        return Err(SimError::param("pistons", 0.0, "must be >= 1"));
    }
    let placed: Vec<(Pose, bool)> =
        poses.iter().map(|p| (*p, (p.rotation * Vector3::z()).z.abs() < 0.5f64.sqrt())).collect();
    check(o)?;
    render_placed(o, &placed, rand_chacha::ChaCha8Rng::seed_from_u64(o.seed ^ 0x7265_6e64_6572))
}

fn render_placed(
    o: &ConveyorOptions,
    placed: &[(Pose, bool)],
    mut rng: rand_chacha::ChaCha8Rng,
) -> Result<ConveyorScene> {
    let p = &o.piston;
    let t_world_cam = camera_above(o.camera_height);
    let t_cam_world = t_world_cam.inverse();
    let mesh = piston(p)?;
    let belt = plane(5.0);
    let mut items: Vec<RenderItem> = placed
        .iter()
        .enumerate()
        .map(|(i, (pose, _))| RenderItem { mesh: &mesh, pose: t_cam_world * pose, id: i as u32 })
        .collect();
    items.push(RenderItem { mesh: &belt, pose: t_cam_world, id: BELT_INSTANCE });
    let bars = occluder_bars(o, placed)?;
    for (k, (mesh, pose)) in bars.iter().enumerate() {
        items.push(RenderItem { mesh, pose: t_cam_world * pose, id: OCCLUDER_INSTANCE - k as u32 });
    }
    let buf = render(&o.camera, &items, &RenderOptions::default());
    let clean = shade(o, placed, &t_cam_world, &buf, bars.len(), &mut rng);
    let mut img = clean.clone();
    if o.blur_sigma > 0.0 {
        img = image::imageops::blur(&img, o.blur_sigma as f32);
    }
    if o.noise_sigma > 0.0 {
        for px in img.as_mut().iter_mut() {
            let g: Real = StandardNormal.sample(&mut rng);
            *px = (*px as Real + g * o.noise_sigma).round().clamp(0.0, 255.0) as u8;
        }
    }
    if let Some(q) = o.jpeg_quality {
        img = jpeg_round_trip(&img, q)?;
    }
    let pistons = placed
        .iter()
        .enumerate()
        .map(|(i, (pose, forward))| piston_truth(o, i, pose, *forward, &(t_cam_world * pose), &buf, &clean))
        .collect();
    let truth =
        ConveyorTruth { seed: o.seed, t_world_cam: binpick_core::pose_to_rows(&t_world_cam), piston: *p, pistons };
    Ok(ConveyorScene { camera: o.camera, image: img, truth })
}

/// The noise-free shading of a rendered belt: a woven belt, dull grey bars, Lambertian
/// pistons lit from the camera's side, their pin holes dark and the insides of standing
/// pistons' cavities shaded by their walls; a random gain and gradient across the image.
fn shade(
    o: &ConveyorOptions,
    placed: &[(Pose, bool)],
    t_cam_world: &Pose,
    buf: &RenderBuffers,
    bars: usize,
    rng: &mut impl rand::Rng,
) -> GrayImage {
    let (p, cam) = (&o.piston, &o.camera);
    let (w, h) = (cam.width as usize, cam.height as usize);
    // Cut the pin holes of lying pistons (pixels whose surface point is inside a bore), and
    // find the inside of standing pistons' cavities.
    let mut in_bore = vec![false; w * h];
    let mut in_cavity = vec![false; w * h];
    let t_part_cam: Vec<Pose> = placed.iter().map(|(pose, _)| (t_cam_world * pose).inverse()).collect();
    for (k, &id) in buf.instance.iter().enumerate() {
        let Some(&(_, forward)) = placed.get(id as usize) else { continue };
        let Some(pc) = buf.point(cam, k) else { continue };
        let q = t_part_cam[id as usize] * pc;
        if forward {
            // The bore runs along part x at height pin_hole_height.
            in_bore[k] = (q.y * q.y + (q.z - p.shape.pin_hole_height).powi(2)).sqrt() < p.shape.pin_hole_radius;
        } else {
            in_cavity[k] = q.z > 2e-4 && q.x.hypot(q.y) < p.shape.cavity_radius + 1e-5;
        }
    }
    let to_light = camera_side_light();
    let gain = 0.85 + 0.3 * rng.random::<Real>();
    let tilt = (rng.random::<Real>() - 0.5) * 0.4;
    let belt_phase: Real = rng.random::<Real>() * 100.0;
    let mut img = GrayImage::new(cam.width, cam.height);
    for (k, px) in img.as_mut().iter_mut().enumerate() {
        let (u, v) = ((k % w) as Real, (k / w) as Real);
        let id = buf.instance[k];
        let base = if id == NO_INSTANCE {
            40.0
        } else if id == BELT_INSTANCE {
            // A woven belt: two crossed sinusoids plus a slow variation.
            55.0 + 6.0 * ((u * 0.9 + belt_phase).sin() * (v * 0.7).cos()) + 5.0 * ((u + v) * 0.013 + belt_phase).sin()
        } else if id <= OCCLUDER_INSTANCE && id > OCCLUDER_INSTANCE - bars as u32 {
            // A dull grey bar.
            130.0 * (0.4 + 0.6 * buf.lambert(k, &to_light))
        } else if in_bore[k] {
            25.0
        } else if in_cavity[k] {
            45.0
        } else {
            200.0 * (0.3 + 0.7 * buf.lambert(k, &to_light))
        };
        let gradient = 1.0 + tilt * (u / w as Real - 0.5) - 0.1 * (v / h as Real - 0.5);
        *px = (base * gain * gradient).round().clamp(0.0, 255.0) as u8;
    }
    img
}

/// Piston `id`'s truth: its pose, and every circular edge it shows with the fractions hidden
/// (by the depth test) and faint (in the noise-free shading `clean`).
fn piston_truth(
    o: &ConveyorOptions,
    id: usize,
    pose: &Pose,
    forward: bool,
    t_cam_part: &Pose,
    buf: &RenderBuffers,
    clean: &GrayImage,
) -> PistonTruth {
    let (p, cam) = (&o.piston, &o.camera);
    // Every circular edge of the piston; those on faces turned away from the camera come out
    // (mostly) occluded by the depth test.
    let mut circles: Vec<(&'static str, Point3, Vector3, Real)> = vec![
        ("outer_rim", Point3::origin(), -Vector3::z(), p.shape.radius),
        ("cavity_rim", Point3::origin(), -Vector3::z(), p.shape.cavity_radius),
        ("crown_rim", Point3::new(0.0, 0.0, p.shape.height), Vector3::z(), p.shape.radius - p.shape.crown_step),
    ];
    if p.shape.crown_step > 0.0 {
        circles.push((
            "shoulder",
            Point3::new(0.0, 0.0, p.shape.height - p.shape.crown_height),
            Vector3::z(),
            p.shape.radius,
        ));
    }
    if forward {
        // The bore's circle in the plane tangent to the skirt's top (part x = radius).
        circles.push((
            "pin_hole",
            Point3::new(p.shape.radius, 0.0, p.shape.pin_hole_height),
            Vector3::x(),
            p.shape.pin_hole_radius,
        ));
    }
    let mut ellipses = Vec::new();
    for (kind, c, n, r) in circles {
        let centre = t_cam_part * c;
        let normal = t_cam_part.rotation * n;
        // A circle seen edge-on images to a segment, not an ellipse: it has no edge to find.
        let Ok(e) = circle_image(cam, &centre, &normal, r) else { continue };
        if !(e.b >= 0.5) {
            continue;
        }
        ellipses.push(EllipseTruth {
            kind,
            cx: e.cx,
            cy: e.cy,
            a: e.a,
            b: e.b,
            angle: e.angle,
            occluded_fraction: occluded_fraction(cam, &buf.depth, t_cam_part, &c, &n, r),
            faint_fraction: faint_fraction(clean, &e),
        });
    }
    let centre_world =
        if forward { pose * Point3::new(0.0, 0.0, p.shape.height / 2.0) } else { pose * Point3::origin() };
    let axis = pose.rotation * Vector3::z();
    PistonTruth {
        id: id as u32,
        facing: if forward { "forward" } else { "up" },
        pose: binpick_core::pose_to_rows(t_cam_part),
        belt_position: [centre_world.x, centre_world.y],
        axis_angle: forward.then(|| axis.y.atan2(axis.x)),
        ellipses,
    }
}

/// Share of 360 points of an image ellipse across which the noise-free image `clean`
/// changes by less than 12 grey levels between 2 px inside and 2 px outside (points off the
/// image count as faint).
fn faint_fraction(clean: &GrayImage, e: &binpick_core::Ellipse) -> Real {
    let (w, h) = (clean.width() as Real, clean.height() as Real);
    let at = |p: Point2| -> Option<Real> {
        let (u, v) = (p.x.round(), p.y.round());
        (u >= 0.0 && v >= 0.0 && u < w && v < h).then(|| clean.get_pixel(u as u32, v as u32)[0] as Real)
    };
    let conic = e.to_conic();
    let samples = 360;
    let mut faint = 0;
    for k in 0..samples {
        let p = e.point_at(std::f64::consts::TAU * k as Real / samples as Real);
        let d = conic.gradient(&p).try_normalize(0.0).unwrap_or(binpick_core::Vector2::x()) * 2.0;
        match (at(p + d), at(p - d)) {
            (Some(a), Some(b)) if (a - b).abs() >= 12.0 => {}
            _ => faint += 1,
        }
    }
    faint as Real / samples as Real
}

/// Share of 720 points of a circle (part frame) that are hidden or outside the image.
fn occluded_fraction(
    cam: &CameraIntrinsics,
    depth: &[Real],
    t_cam_part: &Pose,
    c: &Point3,
    n: &Vector3,
    r: Real,
) -> Real {
    let n = n.normalize();
    let helper = if n.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let e1 = n.cross(&helper).normalize();
    let e2 = n.cross(&e1);
    let samples = 720;
    let mut hidden = 0;
    for k in 0..samples {
        let t = std::f64::consts::TAU * k as Real / samples as Real;
        let q = t_cam_part * (c + r * (t.cos() * e1 + t.sin() * e2));
        let Some(px) = cam.project(&q) else {
            hidden += 1;
            continue;
        };
        let (u, v) = (px.x.round(), px.y.round());
        if u < 0.0 || v < 0.0 || u >= cam.width as Real || v >= cam.height as Real {
            hidden += 1;
            continue;
        }
        // Hidden if a surface lies more than 2 mm in front of the edge at that pixel (the edge's
        // own surfaces meet it there; the pin hole's true edge lies below its circle).
        let z = depth[v as usize * cam.width as usize + u as usize];
        if z < q.z - 0.002 {
            hidden += 1;
        }
    }
    hidden as Real / samples as Real
}

fn jpeg_round_trip(img: &GrayImage, quality: u8) -> Result<GrayImage> {
    if !(1..=100).contains(&quality) {
        return Err(SimError::param("jpeg_quality", quality as Real, "must be in 1..=100"));
    }
    let mut bytes = Vec::new();
    let enc = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, quality);
    img.write_with_encoder(enc).map_err(|e| SimError::Mesh(format!("jpeg encoding failed: {e}")))?;
    let back = image::load_from_memory_with_format(&bytes, image::ImageFormat::Jpeg)
        .map_err(|e| SimError::Mesh(format!("jpeg decoding failed: {e}")))?;
    Ok(back.into_luma8())
}

/// Writes a conveyor scene folder: `image.png`, `camera.json`, `piston.toml`, `truth.json`.
///
/// # Errors
/// [`SimError::Io`] when a file cannot be written.
pub fn write_conveyor_scene(dir: &std::path::Path, scene: &ConveyorScene) -> Result<()> {
    binpick_io::write::create_dir_all(dir)?;
    binpick_io::image::write_gray8(&dir.join("image.png"), &scene.image)?;
    binpick_io::json::write_camera(&dir.join("camera.json"), &scene.camera, None)?;
    binpick_io::config::write_toml(&dir.join("piston.toml"), &scene.truth.piston)?;
    binpick_io::json::write_json(&dir.join("truth.json"), &scene.truth)?;
    Ok(())
}
