//! The piston cell: belt images → pistons (facing, axis, crown end) → places on the belt →
//! plans (a stretch grasp, or a push that stands the piston up, then its grasp), shared by
//! `binpick sim piston-cycle` (the simulator in the same process) and the cell's server (the
//! simulated belt as a source, the robot over TCP).

use std::time::Instant;

use binpick_core::{CameraIntrinsics, Point3, Pose, Real};
use binpick_grasp::piston::{push_blocked, BeltPiston, PistonAction, PistonSpec, PushOptions};
use binpick_io::draw;
use binpick_vision::pistons::{
    classify_pistons, on_belt, Facing, PistonDetection, PistonModel, PistonOnBelt, PistonOptions,
};
use binpick_vision::EllipseDetector;
use image::{GrayImage, Rgb, RgbImage};
use serde::Serialize;

use crate::error::{CellError, Result};

/// Rounds of perceive, grasp, push and look again, at most.
pub const MAX_ROUNDS: usize = 4;

/// Free space a push needs around its path and landing place, metres.
pub const PUSH_MARGIN: Real = 0.01;
/// One perceived piston and what to do with it.
#[derive(Debug, Clone, Serialize)]
pub struct PlannedPiston {
    /// `up` or `forward`.
    pub facing: &'static str,
    /// Image centre (the rim's or the pin hole's), pixels.
    pub pixel: [Real; 2],
    /// Footprint centre on the belt, metres.
    pub position: [Real; 2],
    /// Lying: axis direction on the belt (open end to crown), radians; `null` if unknown.
    pub crown_angle: Option<Real>,
    /// The plan, or why there is none.
    #[serde(flatten)]
    pub action: Option<PistonAction>,
    /// Why there is no plan, when there is none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub no_plan: Option<String>,
    /// The push would run into another piston (it waits until that one is gone).
    pub blocked: bool,
    /// The piston as the planner sees it (none when lying without a known crown end).
    #[serde(skip)]
    pub belt: Option<BeltPiston>,
}

/// Pistons in an image and their plans; the time spent detecting and planning, seconds.
#[derive(Debug, Clone)]
pub struct PistonPerception {
    /// The pistons found, with their plans.
    pub pistons: Vec<PlannedPiston>,
    /// The ellipses they were found by.
    pub ellipses: Vec<binpick_core::Ellipse>,
    /// Detection time, seconds.
    pub detect_s: Real,
    /// Planning time, seconds.
    pub plan_s: Real,
}

/// Finds the pistons in a belt image (camera at `t_belt_cam`), places them on the belt and
/// plans each: a stretch grasp, or a push then a stretch grasp (flagged `blocked` when the push
/// would run into a neighbour the image shows).
///
/// # Errors
/// [`CellError::Pipeline`] when the detector refuses the image or the camera cannot see the belt.
pub fn perceive_pistons(
    image: &GrayImage,
    detector: &mut EllipseDetector,
    camera: &CameraIntrinsics,
    t_belt_cam: &Pose,
    spec: &PistonSpec,
    push: &PushOptions,
) -> Result<PistonPerception> {
    let t0 = Instant::now();
    let found = detector.detect(image).map_err(|e| CellError::Pipeline(format!("the belt image: {e}")))?;
    let model = PistonModel {
        focal_px: (camera.fx + camera.fy) / 2.0,
        belt_distance: t_belt_cam.translation.z,
        piston: spec.shape,
    };
    model.validate().map_err(|e| CellError::Pipeline(format!("the camera over the belt: {e}")))?;
    let detections: Vec<PistonDetection> =
        classify_pistons(image, &found.ellipses, &PistonOptions { model: Some(model), ..Default::default() });
    let detect_s = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let o = push;
    let mut pistons = Vec::with_capacity(detections.len());
    for d in &detections {
        let Some(b) = on_belt(d, camera, t_belt_cam, &spec.shape) else { continue };
        let (action, no_plan) = plan_one(spec, &b, o);
        let belt = (b.facing == Facing::Up || b.crown_angle.is_some()).then_some(BeltPiston {
            position: b.position,
            facing_up: b.facing == Facing::Up,
            axis_angle: b.crown_angle,
        });
        pistons.push(PlannedPiston {
            facing: d.facing.as_str(),
            pixel: [d.center.x, d.center.y],
            position: b.position,
            crown_angle: b.crown_angle,
            action,
            no_plan,
            blocked: false,
            belt,
        });
    }
    // Pushes that would run into a neighbour (as the image shows the belt).
    for i in 0..pistons.len() {
        if let Some(PistonAction::PushThenStretchGrasp { push, .. }) = &pistons[i].action {
            let others: Vec<BeltPiston> =
                pistons.iter().enumerate().filter(|(j, _)| *j != i).filter_map(|(_, q)| q.belt).collect();
            pistons[i].blocked = push_blocked(spec, push, &others, PUSH_MARGIN);
        }
    }
    let plan_s = t1.elapsed().as_secs_f64();
    Ok(PistonPerception { pistons, ellipses: detections.iter().map(|d| d.ellipse).collect(), detect_s, plan_s })
}

/// The plan of one piston on the belt, or why there is none.
pub fn plan_one(spec: &PistonSpec, b: &PistonOnBelt, o: &PushOptions) -> (Option<PistonAction>, Option<String>) {
    if b.facing == Facing::Forward && b.crown_angle.is_none() {
        return (None, Some("lying, but the image does not tell which end is the crown".into()));
    }
    let bp = BeltPiston { position: b.position, facing_up: b.facing == Facing::Up, axis_angle: b.crown_angle };
    match spec.plan(&bp, o) {
        Ok(a) => (Some(a), None),
        Err(e) => (None, Some(e.to_string())),
    }
}

/// Draws each piston's ellipse and its plan: a push as a line from the first contact along
/// the push, a grasp as a cross where the pins go in.
pub fn draw_plans(image: &GrayImage, p: &PistonPerception, camera: &CameraIntrinsics, t_belt_cam: &Pose) -> RgbImage {
    let mut rgb: RgbImage = image::DynamicImage::ImageLuma8(image.clone()).into_rgb8();
    let t_cam_belt = t_belt_cam.inverse();
    let to_px = |q: [Real; 3]| camera.project(&(t_cam_belt * Point3::new(q[0], q[1], q[2])));
    for e in &p.ellipses {
        draw::ellipse(&mut rgb, e, Rgb([60, 140, 255]), false);
    }
    for (i, piston) in p.pistons.iter().enumerate() {
        let (colour, grasp) = match &piston.action {
            Some(PistonAction::StretchGrasp { grasp }) => (Rgb([40, 220, 40]), Some(grasp)),
            Some(PistonAction::PushThenStretchGrasp { push, grasp }) => {
                let c = Rgb([255, 170, 0]);
                if let (Some(a), Some(b)) = (to_px(push.contact), to_px(push.waypoints[2].position)) {
                    for d in [0.0, 0.5] {
                        draw::line(&mut rgb, (a.x + d, a.y + d), (b.x + d, b.y + d), c);
                    }
                }
                (c, Some(grasp))
            }
            None => (Rgb([255, 40, 40]), None),
        };
        if let Some(px) = grasp.and_then(|g| to_px(g.waypoints[1].position)) {
            draw::cross(&mut rgb, px.x, px.y, 5, colour);
        }
        draw::draw_number(&mut rgb, piston.pixel[0] + 6.0, piston.pixel[1] + 6.0, i, colour);
    }
    rgb
}

/// The tool's pose at `at` (belt frame) pointing straight down, its x along the horizontal
/// `x`: a push's pins or a stretch grasp's, whose pins spread along x.
pub fn tool_pose(at: [Real; 3], x: binpick_core::Vector3) -> Pose {
    use binpick_core::{Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
    let x = Vector3::new(x.x, x.y, 0.0).try_normalize(1e-12).unwrap_or_else(Vector3::x);
    let z = Vector3::new(0.0, 0.0, -1.0);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, z.cross(&x), z]));
    Pose::from_parts(Translation3::new(at[0], at[1], at[2]), UnitQuaternion::from_rotation_matrix(&r))
}

/// The tool's pose where a stretch plan's pins go into the cavity.
pub fn stretch_tool(grasp: &binpick_grasp::piston::StretchPlan) -> Pose {
    let w = &grasp.waypoints[1];
    tool_pose(w.position, binpick_core::Vector3::new(w.yaw.cos(), w.yaw.sin(), 0.0))
}

/// The piston whose footprint centre lies nearest `position`, within half a height.
pub fn nearest(poses: &[Option<Pose>], position: [Real; 2], height: Real) -> Option<usize> {
    poses
        .iter()
        .enumerate()
        .filter_map(|(i, p)| {
            let c = p.as_ref()? * Point3::new(0.0, 0.0, height / 2.0);
            Some((i, (c.x - position[0]).hypot(c.y - position[1])))
        })
        .filter(|(_, d)| *d < height / 2.0)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

/// `T_belt_cam` of a camera looking straight down from `distance` above the belt, image x
/// along the belt's x and image y against its y.
pub fn belt_camera_above(distance: Real) -> Pose {
    let r = binpick_core::Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
    Pose::from_parts(binpick_core::Translation3::new(0.0, 0.0, distance), binpick_core::UnitQuaternion::from_matrix(&r))
}

/// A simulated belt of pistons that a robot pushes and picks (rapier, `binpick_sim::push`):
/// the piston cell's world, as [`binpick_sim::bin_world::BinWorld`] is the bin cell's.
#[derive(Debug)]
pub struct BeltWorld {
    options: binpick_sim::conveyor::ConveyorOptions,
    camera: CameraIntrinsics,
    t_belt_cam: Pose,
    belt: binpick_sim::push::Belt,
    pins: binpick_sim::push::Pins,
    spec: PistonSpec,
    first: Option<GrayImage>,
    looks: u64,
}

impl BeltWorld {
    /// `pistons` pistons of `spec` laid on a belt, `facing_forward` of them on their side.
    ///
    /// # Errors
    /// [`CellError::Source`] when the simulator refuses the numbers.
    pub fn new(spec: &PistonSpec, pistons: usize, facing_forward: usize, seed: u64) -> Result<BeltWorld> {
        let fail = |e: &dyn std::fmt::Display| CellError::source_msg(format!("the simulated belt: {e}"));
        let body = binpick_sim::push::PistonBody::from_spec(spec);
        let mut o = binpick_sim::conveyor::ConveyorOptions::new(pistons, facing_forward, seed);
        o.piston = body.shape;
        let scene = binpick_sim::conveyor::make_conveyor_scene(&o).map_err(|e| fail(&e))?;
        let t_belt_cam = binpick_core::pose_from_rows(&scene.truth.t_world_cam).map_err(|e| fail(&e))?;
        let truth = scene
            .truth
            .pistons
            .iter()
            .map(|t| binpick_core::pose_from_rows(&t.pose).map(|p| t_belt_cam * p))
            .collect::<std::result::Result<Vec<Pose>, _>>()
            .map_err(|e| fail(&e))?;
        let belt = binpick_sim::push::Belt::new(&body, &truth).map_err(|e| fail(&e))?;
        Ok(BeltWorld {
            camera: scene.camera,
            options: o,
            t_belt_cam,
            belt,
            pins: binpick_sim::push::Pins::closed(spec),
            spec: *spec,
            first: Some(scene.image),
            looks: 0,
        })
    }

    /// The camera.
    pub fn camera(&self) -> CameraIntrinsics {
        self.camera
    }

    /// `T_belt_cam` (the belt frame is the world of the simulated piston cell).
    pub fn t_belt_cam(&self) -> Pose {
        self.t_belt_cam
    }

    /// The piston.
    pub fn spec(&self) -> &PistonSpec {
        &self.spec
    }

    /// Pistons still on the belt.
    pub fn remaining(&self) -> usize {
        self.belt.poses().iter().flatten().count()
    }

    /// `T_belt_piston` of every piston (none where one was picked).
    pub fn poses(&self) -> Vec<Option<Pose>> {
        self.belt.poses()
    }

    /// One look of the camera at the belt as it is.
    ///
    /// # Errors
    /// [`CellError::Source`] when the belt is empty (nothing to see) or the renderer fails.
    pub fn capture(&mut self) -> Result<GrayImage> {
        self.looks += 1;
        if let Some(first) = self.first.take() {
            return Ok(first);
        }
        let remaining: Vec<Pose> = self.belt.poses().into_iter().flatten().collect();
        if remaining.is_empty() {
            return Err(CellError::source_msg("the simulated belt is empty"));
        }
        let mut o = self.options.clone();
        o.seed ^= self.looks.wrapping_mul(0x9e37_79b9_7f4a_7c15);
        binpick_sim::conveyor::render_conveyor(&o, &remaining)
            .map(|s| s.image)
            .map_err(|e| CellError::source_msg(format!("the simulated belt: {e}")))
    }

    /// Pushes with the pins from `start` along the horizontal `direction` (belt frame) with
    /// `force` newtons over `stroke` metres, and lets the belt settle for a second.
    ///
    /// # Errors
    /// [`CellError::Pipeline`] for a push the simulator refuses (no direction, absurd force).
    pub fn push(
        &mut self,
        start: Point3,
        direction: binpick_core::Vector3,
        force: Real,
        stroke: Real,
    ) -> Result<binpick_sim::push::PushResult> {
        let cmd = binpick_sim::push::PushCommand { start, direction, force, stroke };
        self.belt.push(&self.pins, &cmd, 1.0).map_err(|e| CellError::Pipeline(format!("the simulated push: {e}")))
    }

    /// A stretch grasp played in rapier ([`binpick_sim::push::Belt::stretch_grasp`]): the pins,
    /// closed, go down to `t_belt_tool` (the tips' midpoint; z down, the pins spreading along
    /// x), spread with `force` newtons each, lift and hold; the piston held leaves the belt.
    /// A force above the gripper's is not given: the pins spread with at most its own.
    ///
    /// # Errors
    /// [`CellError::Pipeline`] for a grasp the simulator refuses (non-finite pose, absurd force).
    pub fn stretch_grasp(&mut self, t_belt_tool: &Pose, force: Real) -> Result<binpick_sim::push::StretchGrasp> {
        let o = binpick_sim::push::StretchPhysics::default();
        let force = force.min(self.spec.gripper.max_force);
        self.belt
            .stretch_grasp(&self.spec.gripper, t_belt_tool, force, &o)
            .map_err(|e| CellError::Pipeline(format!("the simulated stretch grasp: {e}")))
    }
}

/// The objects a belt capture hands out, in the robot's base frame (`t_base_belt`): pistons
/// facing up first, then the lying ones whose push is clear, then those whose push the image
/// says would touch a neighbour. A lying piston carries its push; its grasp is where it will
/// stand. Pistons without a plan are not handed out.
pub fn piston_records(pistons: &[PlannedPiston], t_base_belt: &Pose) -> Vec<crate::state::ObjectRecord> {
    use binpick_core::{pose_to_rows, Vector3};
    let tool = |at: [Real; 3], x: Vector3| t_base_belt * tool_pose(at, x);
    let mut ranked: Vec<(u8, crate::state::ObjectRecord)> = Vec::new();
    for p in pistons {
        let Some(action) = &p.action else { continue };
        let yaw = p.crown_angle.unwrap_or(0.0);
        let pose = tool([p.position[0], p.position[1], 0.0], Vector3::new(yaw.cos(), yaw.sin(), 0.0));
        let (grasp, push, rank) = match action {
            PistonAction::StretchGrasp { grasp } => (grasp, None, 0),
            PistonAction::PushThenStretchGrasp { push, grasp } => {
                let d = Vector3::from(push.direction);
                let rec = crate::state::PushRecord {
                    pose: pose_to_rows(&tool(push.waypoints[1].position, d)),
                    force: push.force,
                    stroke: push.stroke,
                };
                (grasp, Some(rec), if p.blocked { 2 } else { 1 })
            }
        };
        let (above, at) = (grasp.waypoints[0].position, grasp.waypoints[1].position);
        ranked.push((
            rank,
            crate::state::ObjectRecord {
                id: 0,
                capture: 0,
                pose: pose_to_rows(&pose),
                score: 1.0,
                grasp: Some(pose_to_rows(&(t_base_belt * stretch_tool(grasp)))),
                opening: grasp.spread,
                force: grasp.force,
                approach: Some((above[2] - at[2]).abs()),
                push,
                pushed: false,
                kind: i32::from(rank) + 1,
            },
        ));
    }
    ranked.sort_by_key(|(r, _)| *r);
    ranked.into_iter().map(|(_, o)| o).collect()
}
