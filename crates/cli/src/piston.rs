//! `binpick piston plan` and `binpick sim piston-cycle`: pistons on a belt, from the image to
//! the pick.
//!
//! A cycle on a simulated belt: the conveyor image → ellipses → pistons (facing, axis, which
//! end is the crown) → their places on the belt → a plan for each (stretch grasp, or a push
//! that stands it up) → the grasps of pistons facing up, and the pushes, run in rapier
//! (`binpick_sim::push`), each followed by its grasp where the piston should now stand → a
//! new image of the belt as the round left it → the next round for whatever is left (a
//! piston that landed off the planned place, one the first image missed), at most four
//! rounds. The stages and rounds run on the hybrid automaton
//! `binpick_control::automaton::piston_cycle_task`; each scene's report lists its switches. A grasp succeeds when the pins, closed, go into
//! the true cavity of a piston standing on its crown with their clearance, and the plan's
//! spreading force holds the weight by friction with the gripper's margin (a kinematic check:
//! the spreading and lifting are not simulated in rapier).

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use anyhow::Context;
use binpick_control::automaton::{piston_cycle_task, Automaton};
use binpick_core::{CameraIntrinsics, Matrix3, Point3, Pose, Real, Translation3, UnitQuaternion, Vector3};
use binpick_grasp::piston::{push_blocked, BeltPiston, PistonAction, PistonSpec, PushOptions, StretchPlan};

/// Rounds of perceive, grasp, push and look again, at most.
const MAX_ROUNDS: usize = 4;

/// Free space a push needs around its path and landing place, metres.
const PUSH_MARGIN: Real = 0.01;
use binpick_sim::conveyor::{make_conveyor_scene, render_conveyor, ConveyorOptions};
use binpick_sim::push::{tilt_from_upright, Belt, Pins, PistonBody, PushCommand};
use binpick_vision::pistons::{
    classify_pistons, on_belt, Facing, PistonDetection, PistonModel, PistonOnBelt, PistonOptions,
};
use binpick_vision::{DetectOptions, EllipseDetector};
use image::{GrayImage, Rgb, RgbImage};
use serde::Serialize;

use crate::cli::{PistonPlanArgs, SimPistonCycleArgs};
use crate::{bad_input, emit};
use binpick_io::draw::{draw_number, put};

/// Reads `piston.toml` (or binpick's defaults) and checks it.
fn read_spec(path: Option<&Path>) -> anyhow::Result<PistonSpec> {
    let spec: PistonSpec = match path {
        Some(p) => binpick_io::config::read_toml(p).map_err(bad_input)?,
        None => PistonSpec::default(),
    };
    spec.validate().map_err(|e| match path {
        Some(p) => bad_input(anyhow::anyhow!("{}: {e}", p.display())),
        None => bad_input(e),
    })?;
    Ok(spec)
}

/// The camera looking straight down from `distance` above the belt, image x along the belt's
/// x and image y against its y.
fn camera_above(distance: Real) -> Pose {
    let r = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
    Pose::from_parts(Translation3::new(0.0, 0.0, distance), UnitQuaternion::from_matrix(&r))
}

/// One perceived piston and what to do with it.
#[derive(Debug, Clone, Serialize)]
struct PlannedPiston {
    facing: &'static str,
    /// Image centre (the rim's or the pin hole's), pixels.
    pixel: [Real; 2],
    /// Footprint centre on the belt, metres.
    position: [Real; 2],
    /// Lying: axis direction on the belt (open end to crown), radians; `null` if unknown.
    crown_angle: Option<Real>,
    /// The plan, or why there is none.
    #[serde(flatten)]
    action: Option<PistonAction>,
    #[serde(skip_serializing_if = "Option::is_none")]
    no_plan: Option<String>,
    /// The push would run into another piston (it waits until that one is gone).
    blocked: bool,
    #[serde(skip)]
    belt: Option<BeltPiston>,
}

/// Pistons in an image and their plans; the time spent detecting and planning, seconds.
struct Perceived {
    pistons: Vec<PlannedPiston>,
    ellipses: Vec<binpick_core::Ellipse>,
    detect_s: Real,
    plan_s: Real,
}

fn perceive(
    image: &GrayImage,
    detector: &mut EllipseDetector,
    camera: &CameraIntrinsics,
    t_belt_cam: &Pose,
    spec: &PistonSpec,
) -> anyhow::Result<Perceived> {
    let t0 = Instant::now();
    let found = detector.detect(image).map_err(|e| bad_input(anyhow::Error::new(e)))?;
    let model = PistonModel {
        focal_px: (camera.fx + camera.fy) / 2.0,
        belt_distance: t_belt_cam.translation.z,
        radius: spec.radius,
        cavity_radius: spec.cavity_radius,
        pin_hole_radius: spec.pin_hole_radius,
        height: spec.height,
        pin_hole_height: spec.pin_hole_height,
    };
    model.validate().map_err(|e| bad_input(anyhow::anyhow!("the camera over the belt: {e}")))?;
    let detections: Vec<PistonDetection> =
        classify_pistons(image, &found.ellipses, &PistonOptions { model: Some(model), ..Default::default() });
    let detect_s = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let o = PushOptions::default();
    let mut pistons = Vec::with_capacity(detections.len());
    for d in &detections {
        let Some(b) = on_belt(d, camera, t_belt_cam, spec.radius, spec.height, spec.pin_hole_height) else { continue };
        let (action, no_plan) = plan_one(spec, &b, &o);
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
    Ok(Perceived { pistons, ellipses: detections.iter().map(|d| d.ellipse).collect(), detect_s, plan_s })
}

fn plan_one(spec: &PistonSpec, b: &PistonOnBelt, o: &PushOptions) -> (Option<PistonAction>, Option<String>) {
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
fn draw(image: &GrayImage, p: &Perceived, camera: &CameraIntrinsics, t_belt_cam: &Pose) -> RgbImage {
    let mut rgb: RgbImage = image::DynamicImage::ImageLuma8(image.clone()).into_rgb8();
    let t_cam_belt = t_belt_cam.inverse();
    let to_px = |q: [Real; 3]| camera.project(&(t_cam_belt * Point3::new(q[0], q[1], q[2])));
    for e in &p.ellipses {
        let n = (e.perimeter() * 2.0).ceil().max(32.0) as usize;
        for k in 0..n {
            let q = e.point_at(std::f64::consts::TAU * k as Real / n as Real);
            put(&mut rgb, q.x, q.y, Rgb([60, 140, 255]));
        }
    }
    for (i, piston) in p.pistons.iter().enumerate() {
        let (colour, grasp) = match &piston.action {
            Some(PistonAction::StretchGrasp { grasp }) => (Rgb([40, 220, 40]), Some(grasp)),
            Some(PistonAction::PushThenStretchGrasp { push, grasp }) => {
                let c = Rgb([255, 170, 0]);
                if let (Some(a), Some(b)) = (to_px(push.contact), to_px(push.waypoints[2].position)) {
                    let steps = (a - b).norm().ceil().max(1.0) as usize;
                    for k in 0..=steps {
                        let q = a + (b - a) * (k as Real / steps as Real);
                        put(&mut rgb, q.x, q.y, c);
                        put(&mut rgb, q.x + 0.5, q.y + 0.5, c);
                    }
                }
                (c, Some(grasp))
            }
            None => (Rgb([255, 40, 40]), None),
        };
        if let Some(px) = grasp.and_then(|g| to_px(g.waypoints[1].position)) {
            for d in -5..=5 {
                put(&mut rgb, px.x + d as Real, px.y, colour);
                put(&mut rgb, px.x, px.y + d as Real, colour);
            }
        }
        draw_number(&mut rgb, piston.pixel[0] + 6.0, piston.pixel[1] + 6.0, i, colour);
    }
    rgb
}

/// `binpick piston plan`.
pub fn run_plan(a: &PistonPlanArgs) -> anyhow::Result<()> {
    let image = binpick_io::image::read_gray8(&a.image).map_err(bad_input)?;
    let camera = binpick_io::json::read_camera(&a.camera).map_err(bad_input)?.intrinsics;
    let spec = read_spec(a.piston.as_deref())?;
    if !(a.belt_distance.is_finite() && a.belt_distance > 2.0 * spec.radius.max(spec.height / 2.0)) {
        return Err(bad_input(anyhow::anyhow!(
            "--belt-distance {}: must be finite and farther than the pistons are tall",
            a.belt_distance
        )));
    }
    let t_belt_cam = camera_above(a.belt_distance);
    let mut detector = EllipseDetector::new(DetectOptions::default()).map_err(bad_input)?;
    let p = perceive(&image, &mut detector, &camera, &t_belt_cam, &spec)?;
    if let Some(out) = &a.overlay {
        binpick_io::image::write_rgb8(out, &draw(&image, &p, &camera, &t_belt_cam))
            .with_context(|| format!("writing the overlay {}", out.display()))?;
    }
    let mut text = String::new();
    if a.json {
        let j = serde_json::json!({
            "pistons": p.pistons,
            "detect_ms": p.detect_s * 1e3,
            "plan_ms": p.plan_s * 1e3,
        });
        let _ = writeln!(text, "{}", serde_json::to_string_pretty(&j)?);
    } else {
        let _ = writeln!(
            text,
            "{}: {} pistons; detection {:.1} ms, planning {:.2} ms",
            a.image.display(),
            p.pistons.len(),
            p.detect_s * 1e3,
            p.plan_s * 1e3
        );
        for (i, q) in p.pistons.iter().enumerate() {
            let what = match &q.action {
                Some(PistonAction::StretchGrasp { grasp }) => {
                    format!("stretch grasp: pins in at ({:.1}, {:.1}) mm, spread {:.1} mm with {:.1} N", grasp.waypoints[1].position[0] * 1e3, grasp.waypoints[1].position[1] * 1e3, grasp.spread * 1e3, grasp.force)
                }
                Some(PistonAction::PushThenStretchGrasp { push, grasp }) => format!(
                    "push {:.2} N (window {:.2}-{:.2} N) towards {:.0}° over {:.0} mm, then stretch grasp at ({:.1}, {:.1}) mm",
                    push.force,
                    push.window.lower,
                    push.window.upper,
                    push.direction[1].atan2(push.direction[0]).to_degrees(),
                    push.stroke * 1e3,
                    grasp.waypoints[1].position[0] * 1e3,
                    grasp.waypoints[1].position[1] * 1e3
                ),
                None => format!("no plan: {}", q.no_plan.as_deref().unwrap_or("")),
            };
            let what = if q.blocked { format!("{what} (blocked by a neighbour: after it is gone)") } else { what };
            let _ = writeln!(
                text,
                "{i:3}  {:8} at ({:7.1}, {:7.1}) mm  {what}",
                q.facing,
                q.position[0] * 1e3,
                q.position[1] * 1e3
            );
        }
    }
    emit(&text)
}

/// The piston (index into the belt) a stretch grasp picks, if any (module docs).
fn grasp_hits(spec: &PistonSpec, g: &StretchPlan, poses: &[Option<Pose>]) -> Option<usize> {
    let at = g.waypoints[1].position;
    let pins = spec.gripper.spread_min / 2.0 + spec.gripper.pin_diameter / 2.0;
    poses.iter().enumerate().find_map(|(i, p)| {
        let p = p.as_ref()?;
        if tilt_from_upright(p) > 5f64.to_radians() {
            return None;
        }
        // The open end's centre, on top.
        let top = p * Point3::origin();
        let off = (top.x - at[0]).hypot(top.y - at[1]);
        (off + pins <= spec.cavity_radius - 0.0005 && g.force <= spec.gripper.max_force).then_some(i)
    })
}

#[derive(Debug, Clone, Serialize)]
struct PushRecord {
    round: usize,
    force: Real,
    window: [Real; 2],
    travel: Real,
    stalled: bool,
    /// The pushed piston's angle from standing after the push, radians.
    tilt: Option<Real>,
    upright: bool,
}

#[derive(Debug, Clone, Serialize)]
struct SceneReport {
    seed: u64,
    pistons: usize,
    facing_forward: usize,
    picked: usize,
    rounds: usize,
    pushes: Vec<PushRecord>,
    /// Detection and planning per image, milliseconds.
    detect_ms: Vec<Real>,
    plan_ms: Vec<Real>,
    /// Pushes put off to a later round because a neighbour was in the way.
    deferred: usize,
    /// The cycle automaton's mode switches.
    modes: Vec<String>,
    /// Pistons left on the belt and why.
    left: Vec<String>,
}

/// `binpick sim piston-cycle`.
pub fn run_cycle(a: &SimPistonCycleArgs) -> anyhow::Result<()> {
    if !(1..=12).contains(&a.pistons) {
        return Err(bad_input(anyhow::anyhow!("--pistons {}: must be 1 to 12", a.pistons)));
    }
    if a.facing_forward > a.pistons {
        return Err(bad_input(anyhow::anyhow!(
            "--facing-forward {}: more than --pistons {}",
            a.facing_forward,
            a.pistons
        )));
    }
    if !(1..=10_000).contains(&a.scenes) {
        return Err(bad_input(anyhow::anyhow!("--scenes {}: must be 1 to 10000", a.scenes)));
    }
    let spec = read_spec(a.piston.as_deref())?;
    if let Some(dir) = &a.report {
        binpick_io::write::create_dir_all(dir).map_err(anyhow::Error::new)?;
    }
    let body = PistonBody::from_spec(&spec);
    let pins = Pins::closed(&spec);
    let mut detector = EllipseDetector::new(DetectOptions::default()).map_err(bad_input)?;
    let bar = crate::sim::progress(a.scenes as usize, "sim piston-cycle");
    let mut reports = Vec::new();
    for k in 0..a.scenes {
        let seed = a.seed.wrapping_add(k);
        let mut o = ConveyorOptions::new(a.pistons, a.facing_forward, seed);
        o.piston = body.shape;
        let scene = make_conveyor_scene(&o).map_err(bad_input)?;
        let t_belt_cam = binpick_core::pose_from_rows(&scene.truth.t_world_cam).map_err(anyhow::Error::new)?;
        let truth = scene
            .truth
            .pistons
            .iter()
            .map(|t| binpick_core::pose_from_rows(&t.pose).map(|p| t_belt_cam * p))
            .collect::<Result<Vec<Pose>, _>>()
            .map_err(anyhow::Error::new)?;
        let mut belt = Belt::new(&body, &truth).map_err(anyhow::Error::new)?;
        let mut report = SceneReport {
            seed,
            pistons: a.pistons,
            facing_forward: a.facing_forward,
            picked: 0,
            rounds: 0,
            pushes: Vec::new(),
            detect_ms: Vec::new(),
            plan_ms: Vec::new(),
            deferred: 0,
            modes: Vec::new(),
            left: Vec::new(),
        };
        let mut image = scene.image.clone();
        let mut first_overlay = None;
        // The cycle runs on the hybrid automaton (binpick_control::automaton::piston_cycle_task).
        let mut cycle = Automaton::new(&piston_cycle_task()).map_err(anyhow::Error::new)?;
        let clock = Instant::now();
        let mut perceived: Option<Perceived> = None;
        // What the cell believes is on the belt (by index into the last image's pistons).
        let mut present: Vec<Option<BeltPiston>> = Vec::new();
        let (mut round, mut progress, mut deferred, mut forced) = (0usize, 0usize, 0usize, false);
        loop {
            match cycle.law() {
                "perceive_and_plan" => {
                    let p = perceive(&image, &mut detector, &scene.camera, &t_belt_cam, &spec)?;
                    report.detect_ms.push(p.detect_s * 1e3);
                    report.plan_ms.push(p.plan_s * 1e3);
                    if round == 0 && a.report.is_some() {
                        first_overlay = Some(draw(&image, &p, &scene.camera, &t_belt_cam));
                    }
                    present = p.pistons.iter().map(|q| q.belt).collect();
                    (progress, deferred) = (0, 0);
                    perceived = Some(p);
                }
                "stretch_grasp_standing" => {
                    let pistons = perceived.as_ref().map_or(&[][..], |p| &p.pistons[..]);
                    for (i, q) in pistons.iter().enumerate() {
                        if let Some(PistonAction::StretchGrasp { grasp }) = &q.action {
                            if let Some(j) = grasp_hits(&spec, grasp, &belt.poses()) {
                                belt.remove(j);
                                report.picked += 1;
                                progress += 1;
                                present[i] = None;
                            }
                        }
                    }
                }
                "push_then_grasp" => {
                    // The pushes whose way is clear of what is left; a blocked one waits for a
                    // later round unless this round is forced.
                    let pistons = perceived.as_ref().map_or(&[][..], |p| &p.pistons[..]);
                    for (i, q) in pistons.iter().enumerate() {
                        let Some(PistonAction::PushThenStretchGrasp { push, grasp }) = &q.action else { continue };
                        let others: Vec<BeltPiston> =
                            present.iter().enumerate().filter(|(j, _)| *j != i).filter_map(|(_, b)| *b).collect();
                        if !forced && push_blocked(&spec, push, &others, PUSH_MARGIN) {
                            report.deferred += 1;
                            deferred += 1;
                            continue;
                        }
                        let s = push.waypoints[1].position;
                        let cmd = PushCommand {
                            start: Point3::new(s[0], s[1], s[2]),
                            direction: Vector3::from(push.direction),
                            force: push.force,
                            stroke: push.stroke,
                        };
                        let before = belt.poses();
                        let r = belt.push(&pins, &cmd, 1.0).map_err(anyhow::Error::new)?;
                        let after = belt.poses();
                        // The pushed piston: the one whose footprint was nearest the plan's.
                        let pushed = nearest(&before, q.position, spec.height);
                        let tilt = pushed.and_then(|j| after[j]).map(|p| tilt_from_upright(&p));
                        report.pushes.push(PushRecord {
                            round: round + 1,
                            force: push.force,
                            window: [push.window.lower, push.window.upper],
                            travel: r.travel,
                            stalled: r.stalled,
                            tilt,
                            upright: tilt.is_some_and(|t| t < 5f64.to_radians()),
                        });
                        progress += 1;
                        // The pins stand where the piston's axis should now be: the grasp.
                        present[i] =
                            Some(BeltPiston { position: push.standing_position, facing_up: true, axis_angle: None });
                        if let Some(j) = grasp_hits(&spec, grasp, &after) {
                            belt.remove(j);
                            report.picked += 1;
                            present[i] = None;
                        }
                    }
                }
                "render_and_count" => {
                    let remaining: Vec<Pose> = belt.poses().into_iter().flatten().collect();
                    if !remaining.is_empty() {
                        image = render_conveyor(&o, &remaining).map_err(anyhow::Error::new)?.image;
                    }
                }
                _ => break,
            }
            let planned = perceived.as_ref().map_or(0, |p| p.pistons.iter().filter(|q| q.action.is_some()).count());
            let signals: std::collections::BTreeMap<String, Real> = [
                ("planned", planned as Real),
                ("remaining", belt.poses().iter().flatten().count() as Real),
                ("stage_done", 1.0),
                ("rounds_done", (round + 1) as Real),
                ("max_rounds", MAX_ROUNDS as Real),
                ("progress", progress as Real),
                ("deferred", deferred as Real),
                ("forced", if forced { 1.0 } else { 0.0 }),
            ]
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect();
            if let Some(switch) = cycle.step(clock.elapsed().as_secs_f64(), &signals).map_err(anyhow::Error::new)? {
                if switch.to == "perceive" {
                    round += 1;
                    // A round that only put off blocked pushes, and the last, push regardless.
                    forced = progress == 0 || round + 1 >= MAX_ROUNDS;
                }
            }
        }
        report.rounds = round + 1;
        report.modes = cycle.trace().iter().map(|s| format!("{:.3}s {} -> {}", s.time, s.from, s.to)).collect();
        for p in belt.poses().into_iter().flatten() {
            let t = tilt_from_upright(&p).to_degrees();
            let c = p * Point3::new(0.0, 0.0, spec.height / 2.0);
            report.left.push(format!("at ({:.0}, {:.0}) mm, {t:.0}° from standing", c.x * 1e3, c.y * 1e3));
        }
        // The first image with its plans, for the first scene and every scene that left a
        // piston behind (a noisy 1024x768 image is 2 MB as PNG: not one per scene).
        if let (Some(dir), Some(img)) = (&a.report, first_overlay) {
            if k == 0 || !report.left.is_empty() {
                let path = dir.join(format!("scene-{seed:04}.png"));
                binpick_io::image::write_rgb8(&path, &img).with_context(|| format!("writing {}", path.display()))?;
            }
        }
        reports.push(report);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let total: usize = reports.iter().map(|r| r.pistons).sum();
    let picked: usize = reports.iter().map(|r| r.picked).sum();
    let pushes: Vec<&PushRecord> = reports.iter().flat_map(|r| &r.pushes).collect();
    let upright = pushes.iter().filter(|p| p.upright).count();
    let mut plan_ms: Vec<Real> = reports.iter().flat_map(|r| r.plan_ms.iter().copied()).collect();
    let mut detect_ms: Vec<Real> = reports.iter().flat_map(|r| r.detect_ms.iter().copied()).collect();
    plan_ms.sort_by(Real::total_cmp);
    detect_ms.sort_by(Real::total_cmp);
    let median = |v: &[Real]| v.get(v.len() / 2).copied().unwrap_or(0.0);
    let mut summary = String::new();
    for r in &reports {
        let _ = writeln!(
            summary,
            "scene {:4}: {}/{} picked in {} rounds, {} pushes ({} upright){}",
            r.seed,
            r.picked,
            r.pistons,
            r.rounds,
            r.pushes.len(),
            r.pushes.iter().filter(|p| p.upright).count(),
            if r.left.is_empty() { String::new() } else { format!("; left: {}", r.left.join(", ")) }
        );
    }
    let _ = writeln!(
        summary,
        "{picked}/{total} pistons picked ({:.1} %) over {} scenes; {upright}/{} pushes stood the piston up; per image: detection {:.1} ms, planning {:.3} ms (medians; worst planning {:.3} ms)",
        100.0 * picked as Real / total.max(1) as Real,
        reports.len(),
        pushes.len(),
        median(&detect_ms),
        median(&plan_ms),
        plan_ms.last().copied().unwrap_or(0.0)
    );
    let json = serde_json::json!({
        "scenes": reports,
        "pistons": total,
        "picked": picked,
        "pushes": pushes.len(),
        "pushes_upright": upright,
        "detect_ms_median": median(&detect_ms),
        "plan_ms_median": median(&plan_ms),
    });
    if let Some(dir) = &a.report {
        binpick_io::json::write_json(&dir.join("report.json"), &json).map_err(anyhow::Error::new)?;
        binpick_io::write::write_bytes(&dir.join("summary.txt"), summary.as_bytes()).map_err(anyhow::Error::new)?;
    }
    let text = if a.json { format!("{}\n", serde_json::to_string_pretty(&json)?) } else { summary };
    emit(&text)
}

/// The piston whose footprint centre lies nearest `position`, within half a height.
fn nearest(poses: &[Option<Pose>], position: [Real; 2], height: Real) -> Option<usize> {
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
