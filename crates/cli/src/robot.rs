//! `binpick robot fk` and `binpick robot ik`.

use std::fmt::Write as _;
use std::path::Path;

use binpick_control::{urdf::chain_from_urdf, Chain, ControlError, IkOptions};
use binpick_core::{pose_from_rows, pose_to_rows, Pose, Real};

use crate::cli::{RobotArg, RobotFkArgs, RobotIkArgs};
use crate::{bad_input, emit};

fn chain(r: &RobotArg) -> anyhow::Result<Chain> {
    load_chain(&r.robot, r.tip.as_deref())
}

/// The robot `puma560` or the chain of a URDF file (to `tip`, or its default tip).
pub(crate) fn load_chain(robot: &str, tip: Option<&str>) -> anyhow::Result<Chain> {
    if robot.eq_ignore_ascii_case("puma560") {
        return Ok(Chain::puma560());
    }
    let path = Path::new(robot);
    let text = std::fs::read_to_string(path)
        .map_err(|e| bad_input(anyhow::anyhow!("{}: {e} (give `puma560` or a URDF file)", path.display())))?;
    chain_from_urdf(&text, tip).map_err(|e| bad_input(anyhow::anyhow!("{}: {e}", path.display())))
}

/// Joint values as the kinematics takes them: radians, or every value scaled from degrees
/// (`--degrees`).
pub(crate) fn in_radians(q: &[Real], degrees: bool) -> Vec<Real> {
    let scale = if degrees { std::f64::consts::PI / 180.0 } else { 1.0 };
    q.iter().map(|v| v * scale).collect()
}

fn user(e: ControlError) -> anyhow::Error {
    match e {
        ControlError::Unreachable { .. } => anyhow::Error::new(e),
        other => bad_input(other),
    }
}

fn rows_text(p: &Pose) -> String {
    pose_to_rows(p)
        .iter()
        .map(|r| format!("  [{:12.9}, {:12.9}, {:12.9}, {:12.9}]", r[0], r[1], r[2], r[3]))
        .collect::<Vec<_>>()
        .join("\n")
}

/// `binpick robot fk`.
pub fn run_fk(a: &RobotFkArgs) -> anyhow::Result<()> {
    let c = chain(&a.robot)?;
    let q = in_radians(&a.q.0, a.robot.degrees);
    let t = c.fk(&q).map_err(user)?;
    let mut text = String::new();
    if a.robot.json {
        let _ = writeln!(text, "{}", serde_json::to_string_pretty(&serde_json::json!({ "pose": pose_to_rows(&t) }))?);
    } else {
        let _ = writeln!(text, "{}: base -> flange at q = {q:?} (radians)\n{}", c.name, rows_text(&t));
        if !c.within_limits(&q) {
            let _ = writeln!(text, "note: q is outside the joint limits");
        }
    }
    emit(&text)
}

/// `binpick robot ik`.
pub fn run_ik(a: &RobotIkArgs) -> anyhow::Result<()> {
    let c = chain(&a.robot)?;
    let goal = if Path::new(&a.pose).is_file() {
        let v: serde_json::Value = binpick_io::json::read_json(Path::new(&a.pose)).map_err(bad_input)?;
        let rows: [[Real; 4]; 4] = serde_json::from_value(v["pose"].clone())
            .map_err(|e| bad_input(anyhow::anyhow!("{}: `pose` must be 4 rows of 4 numbers ({e})", a.pose)))?;
        pose_from_rows(&rows).map_err(|e| bad_input(anyhow::anyhow!("{}: {e}", a.pose)))?
    } else {
        let v = crate::cli::numbers(&a.pose).map_err(|e| bad_input(anyhow::anyhow!("--pose: {e}")))?;
        if v.len() != 16 {
            return Err(bad_input(anyhow::anyhow!(
                "--pose: expected 16 numbers (4x4 row-major) or a JSON file, got {}",
                v.len()
            )));
        }
        let rows: [[Real; 4]; 4] = std::array::from_fn(|r| std::array::from_fn(|k| v[r * 4 + k]));
        pose_from_rows(&rows).map_err(|e| bad_input(anyhow::anyhow!("--pose: {e}")))?
    };
    let seed = a.seed_q.as_ref().map(|s| in_radians(&s.0, a.robot.degrees));
    let s = c.ik(&goal, seed.as_deref(), &IkOptions::default()).map_err(user)?;
    let scale = if a.robot.degrees { 180.0 / std::f64::consts::PI } else { 1.0 };
    let q: Vec<Real> = s.q.iter().map(|v| v * scale).collect();
    let mut text = String::new();
    if a.robot.json {
        let j = serde_json::json!({
            "q": q,
            "iterations": s.iterations,
            "attempts": s.attempts,
            "position_error": s.position_error,
            "orientation_error": s.orientation_error,
        });
        let _ = writeln!(text, "{}", serde_json::to_string_pretty(&j)?);
    } else {
        let _ = writeln!(
            text,
            "{}: q = {q:.9?} ({}), {:.1e} m and {:.1e} rad off, {} iterations, {} start(s)",
            c.name,
            if a.robot.degrees { "degrees" } else { "radians" },
            s.position_error,
            s.orientation_error,
            s.iterations,
            s.attempts
        );
    }
    emit(&text)
}
