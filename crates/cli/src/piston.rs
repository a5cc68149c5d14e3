//! `binpick piston plan` and `binpick sim piston-cycle`: pistons on a belt, from the image to
//! the pick.
//!
//! A cycle on a simulated belt: the conveyor image → ellipses → pistons (facing, axis, which
//! end is the crown) → their places on the belt → a plan for each (stretch grasp, or a push
//! that stands it up) → the grasps of pistons facing up, and the pushes, run in rapier
//! (`binpick_sim::push`), each followed by its grasp where the piston should now stand → a
//! new image of the belt as the round left it → the next round for whatever is left (a
//! piston that landed off the planned place, one the first image missed), at most four
//! rounds. The cycle is the cell's own (`binpick_cell::piston_cycle::drive_piston_cycle`, the
//! driver the robot over TCP uses too) on the hybrid automaton
//! `binpick_control::automaton::piston_cycle_task`; each scene's report lists its switches.
//! A grasp succeeds when the pins, closed, go into
//! the true cavity of a piston standing on its crown with their clearance, and the plan's
//! spreading force holds the weight by friction with the gripper's margin (a kinematic check:
//! the spreading and lifting are not simulated in rapier).

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context;
use binpick_cell::piston::{belt_camera_above, draw_plans, perceive_pistons, BeltWorld, MAX_ROUNDS};
use binpick_cell::piston_cycle::{drive_piston_cycle, BeltStation, GraspRecord, PushRecord};
use binpick_core::{Point3, Real};
use binpick_grasp::piston::{PistonAction, PistonSpec, PushOptions};
use binpick_sim::pick::PickStage;
use binpick_sim::push::tilt_from_upright;
use binpick_vision::{DetectOptions, EllipseDetector};
use serde::Serialize;

use crate::cli::{PistonPlanArgs, SimPistonCycleArgs};
use crate::{bad_input, emit};

/// Reads `piston.toml` (or binpick's defaults) and checks it.
pub(crate) fn read_spec(path: Option<&Path>) -> anyhow::Result<PistonSpec> {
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

/// `binpick piston plan`.
pub fn run_plan(a: &PistonPlanArgs) -> anyhow::Result<()> {
    let image = binpick_io::image::read_gray8(&a.image).map_err(bad_input)?;
    let camera = binpick_io::json::read_camera(&a.camera).map_err(bad_input)?.intrinsics;
    let spec = read_spec(a.belt.piston.as_deref())?;
    if !(a.belt.belt_distance.is_finite()
        && a.belt.belt_distance > 2.0 * spec.shape.radius.max(spec.shape.height / 2.0))
    {
        return Err(bad_input(anyhow::anyhow!(
            "--belt-distance {}: must be finite and farther than the pistons are tall",
            a.belt.belt_distance
        )));
    }
    let t_belt_cam = belt_camera_above(a.belt.belt_distance);
    let mut detector = EllipseDetector::new(DetectOptions::default()).map_err(bad_input)?;
    let p = perceive_pistons(&image, &mut detector, &camera, &t_belt_cam, &spec, &PushOptions::default())
        .map_err(bad_input)?;
    if let Some(out) = &a.overlay {
        binpick_io::image::write_rgb8(out, &draw_plans(&image, &p, &camera, &t_belt_cam))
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

#[derive(Debug, Clone, Serialize)]
struct SceneReport {
    seed: u64,
    pistons: usize,
    facing_forward: usize,
    picked: usize,
    rounds: usize,
    pushes: Vec<PushRecord>,
    /// The stretch grasps, played in rapier.
    grasps: Vec<GraspRecord>,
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

/// Checks `sim piston-cycle`'s numbers.
fn check_cycle_args(a: &SimPistonCycleArgs) -> anyhow::Result<()> {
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
    Ok(())
}

/// One scene of `sim piston-cycle`: a simulated belt, the cycle
/// ([`binpick_cell::piston_cycle::drive_piston_cycle`]) on it in this process, its report and
/// the first image's plans.
fn run_scene(
    a: &SimPistonCycleArgs,
    spec: &PistonSpec,
    seed: u64,
    detector: &mut EllipseDetector,
    runtime: &tokio::runtime::Runtime,
) -> anyhow::Result<(SceneReport, Option<image::RgbImage>)> {
    let world = BeltWorld::new(spec, a.pistons, a.facing_forward, seed).map_err(bad_input)?;
    let mut station = BeltStation::new(world, detector, PushOptions::default(), a.report.is_some());
    let run = runtime.block_on(drive_piston_cycle(&mut station, MAX_ROUNDS)).map_err(anyhow::Error::new)?;
    let left = station
        .world()
        .poses()
        .into_iter()
        .flatten()
        .map(|p| {
            let t = tilt_from_upright(&p).to_degrees();
            let c = p * Point3::new(0.0, 0.0, spec.shape.height / 2.0);
            format!("at ({:.0}, {:.0}) mm, {t:.0}° from standing", c.x * 1e3, c.y * 1e3)
        })
        .collect();
    let report = SceneReport {
        seed,
        pistons: a.pistons,
        facing_forward: a.facing_forward,
        picked: station.picked,
        rounds: run.rounds,
        pushes: std::mem::take(&mut station.pushes),
        grasps: std::mem::take(&mut station.grasps),
        detect_ms: std::mem::take(&mut station.detect_ms),
        plan_ms: std::mem::take(&mut station.plan_ms),
        deferred: run.deferred,
        modes: run.trace.iter().map(|s| format!("{:.3}s {} -> {}", s.time, s.from, s.to)).collect(),
        left,
    };
    Ok((report, station.first_overlay.take()))
}

/// `binpick sim piston-cycle`.
pub fn run_cycle(a: &SimPistonCycleArgs) -> anyhow::Result<()> {
    check_cycle_args(a)?;
    let spec = read_spec(a.piston.as_deref())?;
    if let Some(dir) = &a.report {
        binpick_io::write::create_dir_all(dir).map_err(anyhow::Error::new)?;
    }
    let mut detector = EllipseDetector::new(DetectOptions::default()).map_err(bad_input)?;
    let runtime = tokio::runtime::Builder::new_current_thread().build().context("starting the cycle's runtime")?;
    let bar = crate::sim::progress(a.scenes as usize, "sim piston-cycle");
    let mut reports = Vec::new();
    for k in 0..a.scenes {
        let seed = a.seed.wrapping_add(k);
        let (report, first_overlay) = run_scene(a, &spec, seed, &mut detector, &runtime)?;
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
    let (summary, json) = cycle_summary(&reports);
    if let Some(dir) = &a.report {
        binpick_io::json::write_json(&dir.join("report.json"), &json).map_err(anyhow::Error::new)?;
        binpick_io::write::write_bytes(&dir.join("summary.txt"), summary.as_bytes()).map_err(anyhow::Error::new)?;
    }
    let text = if a.json { format!("{}\n", serde_json::to_string_pretty(&json)?) } else { summary };
    emit(&text)
}

/// The cycle's text summary (a line per scene, then the totals) and its JSON report.
fn cycle_summary(reports: &[SceneReport]) -> (String, serde_json::Value) {
    let total: usize = reports.iter().map(|r| r.pistons).sum();
    let picked: usize = reports.iter().map(|r| r.picked).sum();
    let pushes: Vec<&PushRecord> = reports.iter().flat_map(|r| &r.pushes).collect();
    let upright = pushes.iter().filter(|p| p.upright).count();
    let grasps: Vec<&GraspRecord> = reports.iter().flat_map(|r| &r.grasps).collect();
    let held = grasps.iter().filter(|g| g.held).count();
    let failed = |stage: PickStage| grasps.iter().filter(|g| g.failed_at == Some(stage)).count();
    let failures = serde_json::json!({
        "approach": failed(PickStage::Approach),
        "closing": failed(PickStage::Closing),
        "lift": failed(PickStage::Lift),
        "hold": failed(PickStage::Hold),
    });
    let mut slips: Vec<Real> = grasps.iter().filter(|g| g.held).map(|g| g.slip).collect();
    slips.sort_by(Real::total_cmp);
    let mut grasp_ms: Vec<Real> = grasps.iter().map(|g| g.wall_ms).collect();
    grasp_ms.sort_by(Real::total_cmp);
    let mut grasp_s: Vec<Real> = grasps.iter().map(|g| g.simulated_s).collect();
    grasp_s.sort_by(Real::total_cmp);
    let mut plan_ms: Vec<Real> = reports.iter().flat_map(|r| r.plan_ms.iter().copied()).collect();
    let mut detect_ms: Vec<Real> = reports.iter().flat_map(|r| r.detect_ms.iter().copied()).collect();
    plan_ms.sort_by(Real::total_cmp);
    detect_ms.sort_by(Real::total_cmp);
    let median = |v: &[Real]| v.get(v.len() / 2).copied().unwrap_or(0.0);
    let mut summary = String::new();
    for r in reports {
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
    let _ = writeln!(
        summary,
        "stretch grasps (rapier): {held}/{} held; failed at approach {}, spreading {}, lift {}, hold {}; slip while held median {:.2} mm, max {:.2} mm; {:.1} s simulated in {:.0} ms wall per grasp (medians; max {:.0} ms)",
        grasps.len(),
        failures["approach"],
        failures["closing"],
        failures["lift"],
        failures["hold"],
        median(&slips) * 1e3,
        slips.last().copied().unwrap_or(0.0) * 1e3,
        median(&grasp_s),
        median(&grasp_ms),
        grasp_ms.last().copied().unwrap_or(0.0)
    );
    let json = serde_json::json!({
        "scenes": reports,
        "pistons": total,
        "picked": picked,
        "pushes": pushes.len(),
        "pushes_upright": upright,
        "grasps": grasps.len(),
        "grasps_held": held,
        "grasp_failures": failures,
        "grasp_wall_ms_median": median(&grasp_ms),
        "detect_ms_median": median(&detect_ms),
        "plan_ms_median": median(&plan_ms),
    });
    (summary, json)
}
