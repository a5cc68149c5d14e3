//! binpick's simulated robot: it runs pick cycles through the cell's server against a
//! simulated bin ([`BinWorld`]), as a robot controller would against a real one.
//!
//! The cycle is the hybrid automaton [`binpick_control::automaton::bin_pick_task`]: perceive
//! (`capture`), take the next object, ask for its grasp, execute the pick in the simulator
//! (the gripper at `T_world_base · T_base_tcp`, see [`BinWorld::execute_pick`]), verify that a
//! part is in the gripper, report, and look again; after a failed pick it retries from a new
//! scan until `max_failures` picks in a row have failed. Picked parts leave the bin and the
//! rest settle again.
//!
//! When the server reads scans from a folder, the robot puts a fresh look of its bin there
//! before each capture (`look_NNNN.png`, written under a temporary name and renamed).

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Instant;

use binpick_control::automaton::{bin_pick_task, Switch};
use binpick_control::Automaton;
use binpick_core::{pose_from_rows, Pose, Real};
use binpick_grasp::Gripper;
use binpick_sim::bin_world::{BinWorld, PickFailure};
use serde::Serialize;

use crate::client::{Client, ClientError};
use crate::error::{CellError, Result};
use crate::protocol::{Reply, Request, Status};

/// Options of [`run_pick_cycles`].
#[derive(Debug, Clone, PartialEq)]
pub struct RobotOptions {
    /// Failed picks in a row before giving up.
    pub max_failures: usize,
    /// Pick attempts at most.
    pub max_attempts: usize,
    /// Where to put the bin's looks for a server that reads a folder (none: the server sees
    /// the simulated bin itself).
    pub scans: Option<PathBuf>,
    /// The depth unit of the looks written there, metres.
    pub depth_unit_m: Real,
}

impl Default for RobotOptions {
    fn default() -> Self {
        Self { max_failures: 3, max_attempts: 500, scans: None, depth_unit_m: 1e-4 }
    }
}

/// Round trips of one cycle's requests, milliseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct RoundTrips {
    /// `capture` (includes the cell's perception and planning).
    pub capture_ms: Real,
    /// `next_object`.
    pub next_object_ms: Real,
    /// `grasp`.
    pub grasp_ms: Real,
    /// `report`.
    pub report_ms: Real,
}

/// One pick attempt.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Attempt {
    /// The capture it was planned on.
    pub capture: i32,
    /// Parts the cell located in it.
    pub found: i32,
    /// Of which with a feasible grasp.
    pub pickable: i32,
    /// The object's id.
    pub object: i32,
    /// Its localisation score.
    pub score: Real,
    /// `T_base_tcp` of the grasp, 4x4 row-major.
    pub grasp: [[Real; 4]; 4],
    /// Whether a part came out.
    pub success: bool,
    /// The simulator's instance id of the part that came out.
    pub picked_instance: Option<u32>,
    /// Why not.
    pub failure: Option<PickFailure>,
    /// The stage it failed in: `approach`, `closing`, `lift` or `hold`.
    pub failed_at: Option<binpick_sim::pick::PickStage>,
    /// Where the part sat in the hand against where the plan put it: centre distance, mm,
    /// and orientation, degrees (a picked part only).
    pub grasp_error: Option<(Real, Real)>,
    /// How far the part slid in the hand while held, mm.
    pub slip_mm: Real,
    /// Wall time of the simulated pick (approach check, closing, lift, hold in rapier, the
    /// rest of the bin settling again), seconds.
    pub pick_wall_s: Real,
    /// Parts left in the bin after it.
    pub remaining: usize,
    /// `T_base_part` as the cell located it, 4x4 row-major.
    pub located: [[Real; 4]; 4],
    /// Round trips.
    pub round_trips: RoundTrips,
    /// Simulated settling time of the bin after the pick, seconds.
    pub settle_time_s: Real,
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Ending {
    /// The cell found nothing more to pick.
    Done,
    /// Too many failed picks in a row.
    GaveUp,
    /// The attempt limit.
    AttemptLimit,
}

/// What a run of pick cycles did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobotReport {
    /// The attempts.
    pub attempts: Vec<Attempt>,
    /// Parts in the bin at the start.
    pub parts_at_start: usize,
    /// Parts left at the end.
    pub parts_left: usize,
    /// Their true poses, `T_world_part`, 4x4 row-major (to see why they stayed).
    pub left_poses: Vec<[[Real; 4]; 4]>,
    /// How it ended.
    pub ending: Ending,
    /// The automaton's switches.
    pub trace: Vec<Switch>,
    /// Wall time, seconds.
    pub wall_s: Real,
}

impl RobotReport {
    /// Successful picks.
    pub fn picked(&self) -> usize {
        self.attempts.iter().filter(|a| a.success).count()
    }
}

fn ms(t: Instant) -> Real {
    t.elapsed().as_secs_f64() * 1e3
}

fn lost(e: ClientError) -> CellError {
    CellError::Pipeline(format!("the cell: {e}"))
}

/// Puts a fresh look of the bin into `dir` for a server that reads a folder
/// (`look_NNNN.png`, written under a temporary name and renamed).
fn drop_look(world: &mut BinWorld, dir: &std::path::Path, look: usize, depth_unit_m: Real) -> Result<()> {
    let scene = world.capture().map_err(|e| CellError::Sim { context: "the simulated bin".into(), source: e })?;
    let path = dir.join(format!("look_{look:04}.png"));
    binpick_io::depth::write_depth(&path, &scene.frame.depth, depth_unit_m)
        .map_err(|e| CellError::Pipeline(e.to_string()))
}

/// `capture`: (capture id, parts found, pickable) and the round trip; nothing to see (an
/// empty folder, an unreadable scan) is nothing to pick.
async fn capture(client: &mut Client) -> Result<((i32, i32, i32), RoundTrips)> {
    let t = Instant::now();
    let reply = client.call(Request::Capture).await;
    let rt = RoundTrips { capture_ms: ms(t), ..Default::default() };
    match reply {
        Ok(Reply::Captured { found, pickable, capture }) => Ok(((capture, found, pickable), rt)),
        Err(ClientError::Refused { status: Status::NoObject, .. }) => Ok(((0, 0, 0), rt)),
        Ok(other) => Err(CellError::Pipeline(format!("capture answered {other:?}"))),
        Err(e) => Err(lost(e)),
    }
}

/// `next_object`: the attempt at the object handed out, or none when the cell has none.
async fn next_object(client: &mut Client, captured: (i32, i32, i32), rt: &mut RoundTrips) -> Result<Option<Attempt>> {
    let t = Instant::now();
    let reply = client.call(Request::NextObject).await;
    rt.next_object_ms = ms(t);
    match reply {
        Ok(Reply::Object { object, score, pose, .. }) => Ok(Some(Attempt {
            capture: captured.0,
            found: captured.1,
            pickable: captured.2,
            object,
            score,
            grasp: [[0.0; 4]; 4],
            success: false,
            picked_instance: None,
            failure: None,
            failed_at: None,
            grasp_error: None,
            slip_mm: 0.0,
            pick_wall_s: 0.0,
            located: pose,
            remaining: 0,
            round_trips: *rt,
            settle_time_s: 0.0,
        })),
        Err(ClientError::Refused { status: Status::NoObject, .. }) => Ok(None),
        Ok(other) => Err(CellError::Pipeline(format!("next_object answered {other:?}"))),
        Err(e) => Err(lost(e)),
    }
}

/// Executes the pick of `a` in the simulated bin (the gripper at `T_world_base · T_base_tcp`,
/// its opening within the gripper's range) and records its outcome.
fn execute(
    w: &mut BinWorld,
    gripper: &Gripper,
    t_world_base: &Pose,
    a: &mut Attempt,
    t_base_tcp: &Pose,
    opening: Real,
) -> Result<()> {
    let opening = opening.clamp(gripper.opening[0], gripper.opening[1]);
    let planned = pose_from_rows(&a.located).ok().map(|p| t_world_base * p);
    let t = Instant::now();
    let outcome = w
        .execute_pick_planned(gripper, &(t_world_base * t_base_tcp), opening, planned.as_ref())
        .map_err(|e| CellError::Sim { context: "the simulated pick".into(), source: e })?;
    a.success = outcome.picked.is_some();
    a.picked_instance = outcome.picked;
    a.failed_at = outcome.failure.as_ref().map(PickFailure::stage);
    a.failure = outcome.failure;
    a.grasp_error = outcome.grasp_error.map(|(d, r)| (d * 1e3, r.to_degrees()));
    a.slip_mm = outcome.slip * 1e3;
    a.pick_wall_s = t.elapsed().as_secs_f64();
    a.settle_time_s = outcome.settle_time_s;
    a.remaining = w.remaining();
    Ok(())
}

/// Runs pick cycles through `client` against `world` until the cell finds nothing to pick,
/// the robot gives up, or the attempt limit; `t_world_base` is where the robot stands.
///
/// # Errors
/// [`CellError::Pipeline`] when the connection fails or the cell refuses a step of a cycle
/// (other than "no object", which ends the run); the simulator's errors.
pub async fn run_pick_cycles(
    client: &mut Client,
    world: &Mutex<BinWorld>,
    gripper: &Gripper,
    t_world_base: &Pose,
    options: &RobotOptions,
) -> Result<RobotReport> {
    let start = Instant::now();
    let lock = || world.lock().map_err(|_| CellError::Pipeline("the simulated bin was poisoned".into()));
    let parts_at_start = lock()?.remaining();
    let mut automaton = Automaton::new(&bin_pick_task())
        .map_err(|e| CellError::Control { context: "the pick cycle".into(), source: e })?;
    let mut signals: BTreeMap<String, f64> = BTreeMap::new();
    signals.insert("max_failures".into(), options.max_failures as f64);
    signals.insert("failures".into(), 0.0);
    let mut attempts: Vec<Attempt> = Vec::new();
    let mut current: Option<Attempt> = None;
    let mut captured = (0, 0, 0);
    let mut rt = RoundTrips::default();
    let mut grasp: Option<(Pose, Real)> = None;
    let mut failures = 0usize;
    let mut looks = 0usize;
    let ending = loop {
        if automaton.mode() == "perceive" && attempts.len() >= options.max_attempts {
            break Ending::AttemptLimit;
        }
        signals.insert("stage_done".into(), 1.0);
        match automaton.mode() {
            "perceive" => {
                if let Some(dir) = &options.scans {
                    looks += 1;
                    drop_look(&mut *lock()?, dir, looks, options.depth_unit_m)?;
                }
                (captured, rt) = capture(client).await?;
            }
            "next_object" => {
                current = next_object(client, captured, &mut rt).await?;
                signals.insert("objects".into(), if current.is_some() { 1.0 } else { 0.0 });
            }
            "grasp" => {
                let a = current.as_mut().ok_or_else(|| CellError::Pipeline("grasp without an object".into()))?;
                let t = Instant::now();
                let reply = client.call(Request::Grasp { object: a.object }).await.map_err(lost)?;
                a.round_trips.grasp_ms = ms(t);
                let Reply::Grasp { pose, opening, .. } = reply else {
                    return Err(CellError::Pipeline(format!("grasp answered {reply:?}")));
                };
                a.grasp = pose;
                let t_base_tcp = pose_from_rows(&pose).map_err(|e| CellError::Pipeline(format!("grasp pose: {e}")))?;
                grasp = Some((t_base_tcp, opening));
            }
            "execute" => {
                let a = current.as_mut().ok_or_else(|| CellError::Pipeline("execute without an object".into()))?;
                let (t_base_tcp, opening) =
                    grasp.take().ok_or_else(|| CellError::Pipeline("execute without a grasp".into()))?;
                execute(&mut *lock()?, gripper, t_world_base, a, &t_base_tcp, opening)?;
            }
            "verify" => {
                let mut a = current.take().ok_or_else(|| CellError::Pipeline("verify without an object".into()))?;
                let t = Instant::now();
                client.call(Request::Report { object: a.object, success: a.success }).await.map_err(lost)?;
                a.round_trips.report_ms = ms(t);
                failures = if a.success { 0 } else { failures + 1 };
                signals.insert("picked".into(), a.success as u8 as f64);
                signals.insert("failures".into(), failures as f64);
                attempts.push(a);
            }
            "retry" => {}
            "done" => break Ending::Done,
            "give_up" => break Ending::GaveUp,
            other => return Err(CellError::Pipeline(format!("the pick cycle has no stage `{other}`"))),
        }
        let now = start.elapsed().as_secs_f64();
        automaton
            .step(now, &signals)
            .map_err(|e| CellError::Control { context: "the pick cycle".into(), source: e })?;
    };
    let (parts_left, left_poses) = {
        let w = lock()?;
        (w.remaining(), w.poses().iter().map(binpick_core::pose_to_rows).collect())
    };
    Ok(RobotReport {
        attempts,
        parts_at_start,
        parts_left,
        left_poses,
        ending,
        trace: automaton.trace().to_vec(),
        wall_s: start.elapsed().as_secs_f64(),
    })
}

/// One piston handled by [`run_piston_cycles`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PistonAttempt {
    /// The round (1 = the first image).
    pub round: usize,
    /// The object's id.
    pub object: i32,
    /// It lay and was pushed first.
    pub pushed: bool,
    /// How far the pins travelled in the push, metres.
    pub push_travel: Option<Real>,
    /// Whether a piston came out with the stretch grasp.
    pub success: bool,
    /// Pistons left on the belt after it.
    pub remaining: usize,
    /// Round trips, milliseconds: `push` (as `next_object_ms`, 0 when it stood), `grasp` (for
    /// a lying piston, the one after its push), `report`.
    pub round_trips: RoundTrips,
}

/// What a run of piston cycles did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PistonRobotReport {
    /// Every piston handled.
    pub attempts: Vec<PistonAttempt>,
    /// Pistons on the belt at the start.
    pub pistons_at_start: usize,
    /// Left at the end.
    pub pistons_left: usize,
    /// Rounds of perceive, grasp, push and look again.
    pub rounds: usize,
    /// Capture round trips (detection and planning included), milliseconds.
    pub capture_ms: Vec<Real>,
    /// How it ended.
    pub ending: Ending,
    /// The automaton's switches.
    pub trace: Vec<Switch>,
    /// Wall time, seconds.
    pub wall_s: Real,
}

impl PistonRobotReport {
    /// Pistons picked.
    pub fn picked(&self) -> usize {
        self.attempts.iter().filter(|a| a.success).count()
    }
}

/// The robot's side of the piston cell: every step a request to the cell's server, the
/// pushes and grasps executed on the simulated belt.
struct TcpStation<'a> {
    client: &'a mut Client,
    world: &'a Mutex<crate::piston::BeltWorld>,
    t_world_base: &'a Pose,
    attempts: Vec<PistonAttempt>,
    capture_ms: Vec<Real>,
}

impl TcpStation<'_> {
    fn belt(&self) -> Result<std::sync::MutexGuard<'_, crate::piston::BeltWorld>> {
        self.world.lock().map_err(|_| CellError::Pipeline("the simulated belt was poisoned".into()))
    }

    /// Executes the stretch grasp of `object` (after its push, if it lay) and reports it;
    /// `None` when the cell says it needs a push first.
    async fn grasp_and_report(&mut self, object: i32, rt: &mut RoundTrips) -> Result<Option<bool>> {
        let t = Instant::now();
        let reply = self.client.call(Request::Grasp { object }).await;
        rt.grasp_ms += ms(t);
        let (pose, force) = match reply {
            Ok(Reply::Grasp { pose, force, .. }) => (pose, force),
            Err(ClientError::Refused { status: Status::NeedsPush, .. }) => return Ok(None),
            Ok(other) => return Err(CellError::Pipeline(format!("grasp answered {other:?}"))),
            Err(e) => return Err(lost(e)),
        };
        let tool = self.t_world_base * pose_from_rows(&pose).map_err(|e| CellError::Pipeline(e.to_string()))?;
        let success = self.belt()?.stretch_grasp(&tool, force)?.held.is_some();
        let t = Instant::now();
        self.client.call(Request::Report { object, success }).await.map_err(lost)?;
        rt.report_ms = ms(t);
        Ok(Some(success))
    }

    fn attempt(
        &mut self,
        round: usize,
        object: i32,
        push_travel: Option<Real>,
        success: bool,
        rt: RoundTrips,
    ) -> Result<()> {
        let remaining = self.belt()?.remaining();
        self.attempts.push(PistonAttempt {
            round,
            object,
            pushed: push_travel.is_some(),
            push_travel,
            success,
            remaining,
            round_trips: rt,
        });
        Ok(())
    }
}

impl crate::piston_cycle::PistonStation for TcpStation<'_> {
    async fn perceive(&mut self, _round: usize) -> Result<crate::piston_cycle::Perceived> {
        let t = Instant::now();
        let reply = self.client.call(Request::Capture).await;
        self.capture_ms.push(ms(t));
        let planned = match reply {
            Ok(Reply::Captured { pickable, .. }) => pickable as usize,
            Err(ClientError::Refused { status: Status::NoObject, .. }) => 0,
            Ok(other) => return Err(CellError::Pipeline(format!("capture answered {other:?}"))),
            Err(e) => return Err(lost(e)),
        };
        let mut handed = Vec::new();
        loop {
            match self.client.call(Request::NextObject).await {
                // Kind 3: a push the image says would touch a neighbour (the piston is handed
                // out again under a new id if it waits).
                Ok(Reply::Object { object, kind, .. }) => {
                    handed.push(crate::piston_cycle::Handed { object, blocked: kind == 3 });
                }
                Err(ClientError::Refused { status: Status::NoObject, .. }) => break,
                Ok(other) => return Err(CellError::Pipeline(format!("next_object answered {other:?}"))),
                Err(e) => return Err(lost(e)),
            }
        }
        Ok(crate::piston_cycle::Perceived { planned, handed })
    }

    async fn grasp_standing(&mut self, round: usize, piston: crate::piston_cycle::Handed) -> Result<Option<bool>> {
        let mut rt = RoundTrips::default();
        let held = self.grasp_and_report(piston.object, &mut rt).await?;
        if let Some(success) = held {
            self.attempt(round, piston.object, None, success, rt)?;
        }
        Ok(held)
    }

    async fn push_then_grasp(&mut self, round: usize, piston: crate::piston_cycle::Handed) -> Result<bool> {
        let object = piston.object;
        let mut rt = RoundTrips::default();
        let t = Instant::now();
        let reply = self.client.call(Request::Push { object }).await.map_err(lost)?;
        rt.next_object_ms = ms(t);
        let Reply::Push { pose, force, stroke, .. } = reply else {
            return Err(CellError::Pipeline(format!("push answered {reply:?}")));
        };
        let p = self.t_world_base * pose_from_rows(&pose).map_err(|e| CellError::Pipeline(e.to_string()))?;
        let start = binpick_core::Point3::from(p.translation.vector);
        let r = self.belt()?.push(start, p.rotation * binpick_core::Vector3::x(), force, stroke)?;
        let success = self
            .grasp_and_report(object, &mut rt)
            .await?
            .ok_or_else(|| CellError::Pipeline(format!("object {object}: no grasp after its push")))?;
        self.attempt(round, object, Some(r.travel), success, rt)?;
        Ok(success)
    }

    async fn look_again(&mut self) -> Result<()> {
        // The cell's next capture sees the belt as it is.
        Ok(())
    }

    fn remaining(&self) -> Result<usize> {
        Ok(self.belt()?.remaining())
    }
}

/// Runs the piston cell's cycle ([`crate::piston_cycle::drive_piston_cycle`]) through `client`
/// against a simulated belt: perceive (capture; every planned piston handed out), grasp the
/// pistons standing (a lying one is refused with `needs_push`), push the lying ones and grasp
/// each where it now stands, look again; at most `max_rounds` rounds. A push that would touch a
/// neighbour (`kind` 3) waits for a later round, unless the round before did nothing else or
/// this is the last. Every pick is reported; an object whose push waited is left unreported
/// (the next capture hands the piston out again).
///
/// # Errors
/// [`CellError::Pipeline`] when the connection fails or the cell refuses a step it should not.
pub async fn run_piston_cycles(
    client: &mut Client,
    world: &Mutex<crate::piston::BeltWorld>,
    t_world_base: &Pose,
    max_rounds: usize,
) -> Result<PistonRobotReport> {
    let start = Instant::now();
    let mut station = TcpStation { client, world, t_world_base, attempts: Vec::new(), capture_ms: Vec::new() };
    let pistons_at_start = station.belt()?.remaining();
    let run = crate::piston_cycle::drive_piston_cycle(&mut station, max_rounds).await?;
    let pistons_left = station.belt()?.remaining();
    Ok(PistonRobotReport {
        attempts: station.attempts,
        pistons_at_start,
        pistons_left,
        rounds: run.rounds,
        capture_ms: station.capture_ms,
        ending: match run.ending {
            crate::piston_cycle::CycleEnding::Done => Ending::Done,
            crate::piston_cycle::CycleEnding::GaveUp => Ending::GaveUp,
        },
        trace: run.trace,
        wall_s: start.elapsed().as_secs_f64(),
    })
}
