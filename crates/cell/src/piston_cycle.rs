//! The piston cell's cycle, written once: rounds of perceive, grasp the pistons standing, push
//! the lying ones up and grasp each where it now stands, look again, on the hybrid automaton
//! [`binpick_control::automaton::piston_cycle_task`].
//!
//! [`drive_piston_cycle`] keeps the rounds' books (which round, whether it did anything, which
//! pushes waited, when a round pushes regardless) and asks a [`PistonStation`] to do each step.
//! Two stations implement it: [`BeltStation`], the perception and the simulated belt in the same
//! process (`binpick sim piston-cycle`), and the robot that talks to the cell's server over TCP
//! (`crate::robot::run_piston_cycles`, used by `binpick demo` and `robot-sim`).

use std::time::Instant;

use binpick_control::automaton::{piston_cycle_task, PistonCycleSignals, Switch, PISTON_CYCLE_LAWS};
use binpick_control::Automaton;
use binpick_core::{Point3, Real, Vector3};
use binpick_grasp::piston::{push_blocked, BeltPiston, PistonAction, PushOptions, StretchPlan};
use binpick_sim::push::tilt_from_upright;
use binpick_vision::EllipseDetector;
use image::RgbImage;
use serde::Serialize;

use crate::error::{CellError, Result};
use crate::piston::{draw_plans, nearest, perceive_pistons, BeltWorld, PistonPerception, PUSH_MARGIN};

/// A piston that a perception handed out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Handed {
    /// The station's name for it (an object id, an index into the perception).
    pub object: i32,
    /// The image says its push would touch a neighbour.
    pub blocked: bool,
}

/// What a perception planned.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Perceived {
    /// Pistons with a plan.
    pub planned: usize,
    /// Those handed out, in the order to try them.
    pub handed: Vec<Handed>,
}

/// The steps of a piston cycle, as one cell does them. `round` is 1 for the first image.
#[allow(async_fn_in_trait)]
pub trait PistonStation {
    /// Looks at the belt and plans.
    ///
    /// # Errors
    /// Whatever stops the cycle (a lost connection, an image the detector refuses).
    async fn perceive(&mut self, round: usize) -> Result<Perceived>;

    /// The stretch grasp of a piston standing: whether it was held, or `None` when it lies
    /// (its push comes first).
    ///
    /// # Errors
    /// Whatever stops the cycle.
    async fn grasp_standing(&mut self, round: usize, piston: Handed) -> Result<Option<bool>>;

    /// Whether the push of a lying piston would still touch a neighbour (default: as the
    /// image said).
    fn push_blocked(&self, piston: Handed) -> bool {
        piston.blocked
    }

    /// Pushes a lying piston up and grasps it where it should now stand: whether it was held.
    ///
    /// # Errors
    /// Whatever stops the cycle.
    async fn push_then_grasp(&mut self, round: usize, piston: Handed) -> Result<bool>;

    /// After a round's grasps and pushes: the belt as the round left it, for the next look.
    ///
    /// # Errors
    /// Whatever stops the cycle.
    async fn look_again(&mut self) -> Result<()>;

    /// Pistons still on the belt.
    ///
    /// # Errors
    /// Whatever stops the cycle.
    fn remaining(&self) -> Result<usize>;
}

/// How a piston cycle ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CycleEnding {
    /// The belt is empty, or nothing left has a plan.
    Done,
    /// The last round ended with pistons left.
    GaveUp,
}

/// What [`drive_piston_cycle`] did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CycleRun {
    /// Rounds of perceive, grasp, push and look again.
    pub rounds: usize,
    /// Pushes put off to a later round because a neighbour was in the way.
    pub deferred: usize,
    /// How it ended.
    pub ending: CycleEnding,
    /// The automaton's switches.
    pub trace: Vec<Switch>,
}

fn control(e: binpick_control::ControlError) -> CellError {
    CellError::Control { context: "the piston cycle".into(), source: e }
}

/// Runs a piston cycle on `station`, at most `max_rounds` rounds. A push that would touch a
/// neighbour waits for a later round, unless the round before did nothing else or this is the
/// last round.
///
/// # Errors
/// The station's errors; [`CellError::Control`] if the automaton fails.
pub async fn drive_piston_cycle<S: PistonStation>(station: &mut S, max_rounds: usize) -> Result<CycleRun> {
    let start = Instant::now();
    let mut automaton = Automaton::with_laws(&piston_cycle_task(), &PISTON_CYCLE_LAWS).map_err(control)?;
    let (mut round, mut planned, mut progress, mut deferred, mut forced) = (0usize, 0usize, 0usize, 0usize, false);
    let (mut handed, mut lying, mut deferred_total) = (Vec::new(), Vec::new(), 0usize);
    let ending = loop {
        match automaton.law() {
            "perceive_and_plan" => {
                round += 1;
                // A round after one that did nothing but put off blocked pushes, and the last
                // round, push regardless.
                forced = round > 1 && (progress == 0 || round >= max_rounds);
                (progress, deferred) = (0, 0);
                let p = station.perceive(round).await?;
                planned = p.planned;
                handed = p.handed;
                lying.clear();
            }
            "stretch_grasp_standing" => {
                for &h in &handed {
                    match station.grasp_standing(round, h).await? {
                        None => lying.push(h),
                        Some(held) => progress += usize::from(held),
                    }
                }
            }
            "push_then_grasp" => {
                for &h in &lying {
                    if !forced && station.push_blocked(h) {
                        deferred += 1;
                        continue;
                    }
                    station.push_then_grasp(round, h).await?;
                    progress += 1;
                }
                deferred_total += deferred;
            }
            "render_and_count" => station.look_again().await?,
            _ => break if automaton.mode() == "done" { CycleEnding::Done } else { CycleEnding::GaveUp },
        }
        let remaining = station.remaining()?;
        let signals =
            PistonCycleSignals { planned, remaining, rounds_done: round, max_rounds, progress, deferred, forced }
                .to_map();
        automaton.step(start.elapsed().as_secs_f64(), &signals).map_err(control)?;
    };
    Ok(CycleRun { rounds: round, deferred: deferred_total, ending, trace: automaton.trace().to_vec() })
}

/// One push of a [`BeltStation`].
#[derive(Debug, Clone, Serialize)]
pub struct PushRecord {
    /// The round it was in.
    pub round: usize,
    /// The planned force, newtons.
    pub force: Real,
    /// The force window it was chosen in, newtons.
    pub window: [Real; 2],
    /// How far the pins travelled, metres.
    pub travel: Real,
    /// The pins stopped before the stroke's end.
    pub stalled: bool,
    /// The pushed piston's angle from standing after the push, radians.
    pub tilt: Option<Real>,
    /// Within 5° of standing.
    pub upright: bool,
}

/// One stretch grasp of a [`BeltStation`], played in rapier.
#[derive(Debug, Clone, Serialize)]
pub struct GraspRecord {
    /// The round it was in.
    pub round: usize,
    /// A piston stayed on the pins through the lift and the hold.
    pub held: bool,
    /// Where it failed (approach, closing: the pins spread on nothing, lift, hold).
    pub failed_at: Option<binpick_sim::pick::PickStage>,
    /// The distance between the pins' centres when they stopped spreading, metres.
    pub spread: Real,
    /// How far the piston moved on the pins during the hold, metres.
    pub slip: Real,
    /// Simulated time of the grasp and the belt's settling after it, seconds.
    pub simulated_s: Real,
    /// Wall-clock time the simulation took, milliseconds.
    pub wall_ms: Real,
}

/// The piston cell in one process: the perception on a [`BeltWorld`]'s images, the pushes and
/// the stretch grasps in its rapier belt.
pub struct BeltStation<'a> {
    world: BeltWorld,
    detector: &'a mut EllipseDetector,
    push: PushOptions,
    keep_overlay: bool,
    perceived: Option<PistonPerception>,
    /// What the cell believes is on the belt (by index into the last perception's pistons).
    present: Vec<Option<BeltPiston>>,
    /// Pistons picked.
    pub picked: usize,
    /// The pushes.
    pub pushes: Vec<PushRecord>,
    /// The stretch grasps.
    pub grasps: Vec<GraspRecord>,
    /// Detection per image, milliseconds.
    pub detect_ms: Vec<Real>,
    /// Planning per image, milliseconds.
    pub plan_ms: Vec<Real>,
    /// The first image with its plans drawn (when asked for).
    pub first_overlay: Option<RgbImage>,
}

impl<'a> BeltStation<'a> {
    /// A station on `world` with `detector`, choosing pushes with `push`; `keep_overlay` keeps
    /// the first image's plans drawn.
    pub fn new(world: BeltWorld, detector: &'a mut EllipseDetector, push: PushOptions, keep_overlay: bool) -> Self {
        Self {
            world,
            detector,
            push,
            keep_overlay,
            perceived: None,
            present: Vec::new(),
            picked: 0,
            pushes: Vec::new(),
            grasps: Vec::new(),
            detect_ms: Vec::new(),
            plan_ms: Vec::new(),
            first_overlay: None,
        }
    }

    /// The simulated belt.
    pub fn world(&self) -> &BeltWorld {
        &self.world
    }

    fn action(&self, piston: Handed) -> Option<&PistonAction> {
        let p = self.perceived.as_ref()?;
        p.pistons.get(usize::try_from(piston.object).ok()?)?.action.as_ref()
    }

    /// Plays `grasp` on the belt and records it; whether a piston was held.
    fn grasp(&mut self, round: usize, grasp: &StretchPlan) -> Result<bool> {
        let t = Instant::now();
        let r = self.world.stretch_grasp(&crate::piston::stretch_tool(grasp), grasp.force)?;
        let wall_ms = t.elapsed().as_secs_f64() * 1e3;
        let held = r.held.is_some();
        self.picked += usize::from(held);
        self.grasps.push(GraspRecord {
            round,
            held,
            failed_at: r.failed_at,
            spread: r.spread_at,
            slip: r.slip,
            simulated_s: r.time,
            wall_ms,
        });
        Ok(held)
    }

    fn others(&self, i: usize) -> Vec<BeltPiston> {
        self.present.iter().enumerate().filter(|(j, _)| *j != i).filter_map(|(_, b)| *b).collect()
    }
}

impl PistonStation for BeltStation<'_> {
    async fn perceive(&mut self, round: usize) -> Result<Perceived> {
        let image = self.world.capture()?;
        let (camera, t_belt_cam) = (self.world.camera(), self.world.t_belt_cam());
        let p = perceive_pistons(&image, self.detector, &camera, &t_belt_cam, self.world.spec(), &self.push)?;
        self.detect_ms.push(p.detect_s * 1e3);
        self.plan_ms.push(p.plan_s * 1e3);
        if round == 1 && self.keep_overlay {
            self.first_overlay = Some(draw_plans(&image, &p, &camera, &t_belt_cam));
        }
        self.present = p.pistons.iter().map(|q| q.belt).collect();
        let handed = (0..p.pistons.len())
            .filter(|&i| p.pistons[i].action.is_some())
            .filter_map(|i| Some(Handed { object: i32::try_from(i).ok()?, blocked: p.pistons[i].blocked }))
            .collect::<Vec<_>>();
        self.perceived = Some(p);
        Ok(Perceived { planned: handed.len(), handed })
    }

    async fn grasp_standing(&mut self, round: usize, piston: Handed) -> Result<Option<bool>> {
        let grasp = match self.action(piston) {
            Some(PistonAction::StretchGrasp { grasp }) => grasp.clone(),
            _ => return Ok(None),
        };
        let held = self.grasp(round, &grasp)?;
        if held {
            if let Some(p) = usize::try_from(piston.object).ok().and_then(|i| self.present.get_mut(i)) {
                *p = None;
            }
        }
        Ok(Some(held))
    }

    /// Blocked by a neighbour still on the belt as the cell believes it (a standing neighbour
    /// picked this round no longer blocks).
    fn push_blocked(&self, piston: Handed) -> bool {
        let (Some(PistonAction::PushThenStretchGrasp { push, .. }), Ok(i)) =
            (self.action(piston), usize::try_from(piston.object))
        else {
            return false;
        };
        push_blocked(self.world.spec(), push, &self.others(i), PUSH_MARGIN)
    }

    async fn push_then_grasp(&mut self, round: usize, piston: Handed) -> Result<bool> {
        let (Some(PistonAction::PushThenStretchGrasp { push, grasp }), Ok(i)) =
            (self.action(piston).cloned(), usize::try_from(piston.object))
        else {
            return Err(CellError::Pipeline(format!("piston {}: no push planned", piston.object)));
        };
        let position = self.perceived.as_ref().map_or([0.0; 2], |p| p.pistons[i].position);
        let s = push.waypoints[1].position;
        let before = self.world.poses();
        let r =
            self.world.push(Point3::new(s[0], s[1], s[2]), Vector3::from(push.direction), push.force, push.stroke)?;
        let after = self.world.poses();
        // The pushed piston: the one whose footprint was nearest the plan's.
        let pushed = nearest(&before, position, self.world.spec().shape.height);
        let tilt = pushed.and_then(|j| after[j]).map(|p| tilt_from_upright(&p));
        self.pushes.push(PushRecord {
            round,
            force: push.force,
            window: [push.window.lower, push.window.upper],
            travel: r.travel,
            stalled: r.stalled,
            tilt,
            upright: tilt.is_some_and(|t| t < 5f64.to_radians()),
        });
        // The pins stand where the piston's axis should now be: the grasp.
        self.present[i] = Some(BeltPiston { position: push.standing_position, facing_up: true, axis_angle: None });
        let held = self.grasp(round, &grasp)?;
        if held {
            self.present[i] = None;
        }
        Ok(held)
    }

    async fn look_again(&mut self) -> Result<()> {
        // The belt's next capture renders it as it is now.
        Ok(())
    }

    fn remaining(&self) -> Result<usize> {
        Ok(self.world.remaining())
    }
}
