//! Hybrid automata: modes with control laws, guarded transitions with resets, and a
//! timestamped trace of the switches — the discrete-event structure that runs the servoing
//! paper's task (approach, pre-grasp, grasp) and binpick's pick cycles.
//!
//! A mode names its control law (the caller maps names to code). Transitions leave a mode
//! when their guard — an expression over named signals, e.g. `area > 12000 && points >= 4`
//! — holds; the first that holds, in the order they are listed, fires, at most one per step.
//! A transition is **task**-specific (a new stage of the task: the object is close, contact
//! is made) or **data**-specific (the vision delivers better or worse data: fall back from
//! 4-point IBVS to centroid-only servoing when points are lost, and back). Its resets assign
//! variables on the switch; variables read like signals in later guards (a signal of the
//! same name wins). The built-in signal `time_in_mode` is the time since the current mode
//! was entered.
//!
//! Automata are built in code ([`AutomatonSpec`]) or read from TOML:
//!
//! ```toml
//! initial = "approach"
//! [[modes]]
//! name = "approach"
//! law = "center_and_advance"
//! [[transitions]]
//! from = "approach"
//! to = "pregrasp"
//! kind = "task"
//! guard = "area > 12000"
//! resets = { attempts = 0 }
//! ```

use std::collections::BTreeMap;

use serde::Deserialize;

use crate::error::{ControlError, GuardError, Result};

/// Task- or data-specific.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum TransitionKind {
    /// A new stage of the task.
    Task,
    /// The data got better or worse.
    Data,
}

/// A mode as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModeSpec {
    /// Its name.
    pub name: String,
    /// The name of its control law.
    pub law: String,
}

/// A transition as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransitionSpec {
    /// Source mode.
    pub from: String,
    /// Target mode.
    pub to: String,
    /// Task or data.
    pub kind: TransitionKind,
    /// The guard expression.
    pub guard: String,
    /// Variables set on the switch.
    #[serde(default)]
    pub resets: BTreeMap<String, f64>,
}

/// An automaton as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AutomatonSpec {
    /// The initial mode.
    pub initial: String,
    /// The modes.
    pub modes: Vec<ModeSpec>,
    /// The transitions, in order of precedence.
    pub transitions: Vec<TransitionSpec>,
}

/// One switch in the trace.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Switch {
    /// When, seconds.
    pub time: f64,
    /// From mode.
    pub from: String,
    /// To mode.
    pub to: String,
    /// Task or data.
    pub kind: TransitionKind,
    /// The guard that held.
    pub guard: String,
}

/// A checked transition: source and target mode indices, kind, parsed guard, its text,
/// resets.
type Compiled = (usize, usize, TransitionKind, Expr, String, BTreeMap<String, f64>);

/// A running automaton.
#[derive(Debug, Clone)]
pub struct Automaton {
    modes: Vec<ModeSpec>,
    transitions: Vec<Compiled>,
    current: usize,
    entered: f64,
    vars: BTreeMap<String, f64>,
    trace: Vec<Switch>,
}

impl Automaton {
    /// Checks the spec (modes exist, names are unique, guards parse) and starts it at time 0.
    ///
    /// # Errors
    /// [`ControlError::NoMode`], [`ControlError::DuplicateMode`] or [`ControlError::Guard`].
    pub fn new(spec: &AutomatonSpec) -> Result<Automaton> {
        let index = |name: &str, what: &str| -> Result<usize> {
            spec.modes
                .iter()
                .position(|m| m.name == name)
                .ok_or_else(|| ControlError::NoMode { at: what.into(), name: name.into() })
        };
        for (i, m) in spec.modes.iter().enumerate() {
            if spec.modes[..i].iter().any(|o| o.name == m.name) {
                return Err(ControlError::DuplicateMode(m.name.clone()));
            }
        }
        let current = index(&spec.initial, "initial")?;
        let mut transitions = Vec::new();
        for (k, t) in spec.transitions.iter().enumerate() {
            let what = format!("transitions[{k}]");
            let (a, b) = (index(&t.from, &what)?, index(&t.to, &what)?);
            let e = Expr::parse(&t.guard).map_err(|error| ControlError::Guard {
                at: what.clone(),
                guard: t.guard.clone(),
                error,
            })?;
            transitions.push((a, b, t.kind, e, t.guard.clone(), t.resets.clone()));
        }
        Ok(Automaton {
            modes: spec.modes.clone(),
            transitions,
            current,
            entered: 0.0,
            vars: BTreeMap::new(),
            trace: Vec::new(),
        })
    }

    /// [`Automaton::new`] for a caller that runs the laws `laws`: a mode whose law is not
    /// among them (a typo in a TOML task) is refused here rather than ending a cycle silently
    /// when it is reached.
    ///
    /// # Errors
    /// As [`Automaton::new`]; [`ControlError::UnknownLaw`] naming the mode and its law.
    pub fn with_laws(spec: &AutomatonSpec, laws: &[&str]) -> Result<Automaton> {
        if let Some(m) = spec.modes.iter().find(|m| !laws.contains(&m.law.as_str())) {
            return Err(ControlError::UnknownLaw {
                mode: m.name.clone(),
                law: m.law.clone(),
                known: laws.iter().map(|l| (*l).to_string()).collect(),
            });
        }
        Automaton::new(spec)
    }

    /// The current mode.
    pub fn mode(&self) -> &str {
        &self.modes[self.current].name
    }

    /// The current mode's control law.
    pub fn law(&self) -> &str {
        &self.modes[self.current].law
    }

    /// The switches so far.
    pub fn trace(&self) -> &[Switch] {
        &self.trace
    }

    /// A variable set by resets.
    pub fn var(&self, name: &str) -> Option<f64> {
        self.vars.get(name).copied()
    }

    /// One step at time `t` with the current signals: fires the first outgoing transition
    /// whose guard holds, if any, and returns the switch.
    ///
    /// # Errors
    /// A guard that reads a signal nobody set.
    pub fn step(&mut self, t: f64, signals: &BTreeMap<String, f64>) -> Result<Option<Switch>> {
        let time_in_mode = t - self.entered;
        let lookup = |name: &str| -> Option<f64> {
            if name == "time_in_mode" {
                return Some(time_in_mode);
            }
            signals.get(name).or_else(|| self.vars.get(name)).copied()
        };
        let mut fired = None;
        for (k, (from, _, _, e, _, _)) in self.transitions.iter().enumerate() {
            if *from == self.current && e.eval(&lookup)? != 0.0 {
                fired = Some(k);
                break;
            }
        }
        let Some(k) = fired else { return Ok(None) };
        let (from, to, kind, _, guard, resets) = &self.transitions[k];
        let s = Switch {
            time: t,
            from: self.modes[*from].name.clone(),
            to: self.modes[*to].name.clone(),
            kind: *kind,
            guard: guard.clone(),
        };
        for (name, v) in resets {
            self.vars.insert(name.clone(), *v);
        }
        self.current = *to;
        self.entered = t;
        self.trace.push(s.clone());
        Ok(Some(s))
    }
}

/// A guard expression: numbers, signal names, `! - ( )`, `* /`, `+ -`, comparisons
/// `< <= > >= == !=`, `&&`, `||` (in that order of precedence); true is 1, false 0.
#[derive(Debug, Clone, PartialEq)]
pub enum Expr {
    /// A number.
    Num(f64),
    /// A signal or variable.
    Var(String),
    /// `!x`.
    Not(Box<Expr>),
    /// `-x`.
    Neg(Box<Expr>),
    /// A binary operation.
    Bin(Box<Expr>, BinOp, Box<Expr>),
}

/// A guard's binary operator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BinOp {
    /// `||`
    Or,
    /// `&&`
    And,
    /// `<`
    Lt,
    /// `<=`
    Le,
    /// `>`
    Gt,
    /// `>=`
    Ge,
    /// `==`
    Eq,
    /// `!=`
    Ne,
    /// `+`
    Add,
    /// `-`
    Sub,
    /// `*`
    Mul,
    /// `/`
    Div,
}

impl BinOp {
    /// The operator as a guard writes it.
    pub fn as_str(self) -> &'static str {
        match self {
            BinOp::Or => "||",
            BinOp::And => "&&",
            BinOp::Lt => "<",
            BinOp::Le => "<=",
            BinOp::Gt => ">",
            BinOp::Ge => ">=",
            BinOp::Eq => "==",
            BinOp::Ne => "!=",
            BinOp::Add => "+",
            BinOp::Sub => "-",
            BinOp::Mul => "*",
            BinOp::Div => "/",
        }
    }
}

impl Expr {
    /// Parses a guard.
    ///
    /// # Errors
    /// A [`GuardError`] saying where the text stops making sense.
    pub fn parse(text: &str) -> std::result::Result<Expr, GuardError> {
        let toks = tokens(text)?;
        let mut p = Parser { t: &toks, at: 0 };
        let e = p.or()?;
        if p.at != toks.len() {
            return Err(GuardError::Token(toks[p.at].clone()));
        }
        Ok(e)
    }

    /// Evaluates with `lookup` for names.
    ///
    /// # Errors
    /// [`ControlError::UnknownSignal`] for a name `lookup` does not know.
    pub fn eval(&self, lookup: &dyn Fn(&str) -> Option<f64>) -> Result<f64> {
        let b = |v: bool| if v { 1.0 } else { 0.0 };
        Ok(match self {
            Expr::Num(v) => *v,
            Expr::Var(n) => lookup(n).ok_or_else(|| ControlError::UnknownSignal(n.clone()))?,
            Expr::Not(e) => b(e.eval(lookup)? == 0.0),
            Expr::Neg(e) => -e.eval(lookup)?,
            Expr::Bin(l, op, r) => {
                let x = l.eval(lookup)?;
                // Short-circuit the logical operators.
                match *op {
                    BinOp::And if x == 0.0 => return Ok(0.0),
                    BinOp::Or if x != 0.0 => return Ok(1.0),
                    _ => {}
                }
                let y = r.eval(lookup)?;
                match *op {
                    BinOp::And | BinOp::Or => b(y != 0.0),
                    BinOp::Lt => b(x < y),
                    BinOp::Le => b(x <= y),
                    BinOp::Gt => b(x > y),
                    BinOp::Ge => b(x >= y),
                    BinOp::Eq => b(x == y),
                    BinOp::Ne => b(x != y),
                    BinOp::Add => x + y,
                    BinOp::Sub => x - y,
                    BinOp::Mul => x * y,
                    BinOp::Div => x / y,
                }
            }
        })
    }
}

fn tokens(s: &str) -> std::result::Result<Vec<String>, GuardError> {
    let c: Vec<char> = s.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < c.len() {
        let ch = c[i];
        if ch.is_whitespace() {
            i += 1;
        } else if ch.is_ascii_digit() || ch == '.' {
            let st = i;
            while i < c.len()
                && (c[i].is_ascii_digit()
                    || c[i] == '.'
                    || c[i] == 'e'
                    || ((c[i] == '-' || c[i] == '+') && c[i - 1] == 'e'))
            {
                i += 1;
            }
            out.push(c[st..i].iter().collect());
        } else if ch.is_alphabetic() || ch == '_' {
            let st = i;
            while i < c.len() && (c[i].is_alphanumeric() || c[i] == '_') {
                i += 1;
            }
            out.push(c[st..i].iter().collect());
        } else {
            let two: String = c[i..(i + 2).min(c.len())].iter().collect();
            if ["<=", ">=", "==", "!=", "&&", "||"].contains(&two.as_str()) {
                out.push(two);
                i += 2;
            } else if "<>!()+-*/".contains(ch) {
                out.push(ch.to_string());
                i += 1;
            } else {
                return Err(GuardError::Character(ch));
            }
        }
    }
    Ok(out)
}

struct Parser<'a> {
    t: &'a [String],
    at: usize,
}

impl Parser<'_> {
    fn peek(&self) -> Option<&str> {
        self.t.get(self.at).map(String::as_str)
    }
    fn binary(
        &mut self,
        ops: &[BinOp],
        next: fn(&mut Self) -> std::result::Result<Expr, GuardError>,
    ) -> std::result::Result<Expr, GuardError> {
        let mut l = next(self)?;
        while let Some(op) = self.peek().and_then(|p| ops.iter().find(|o| o.as_str() == p).copied()) {
            self.at += 1;
            let r = next(self)?;
            l = Expr::Bin(Box::new(l), op, Box::new(r));
        }
        Ok(l)
    }
    fn or(&mut self) -> std::result::Result<Expr, GuardError> {
        self.binary(&[BinOp::Or], Self::and)
    }
    fn and(&mut self) -> std::result::Result<Expr, GuardError> {
        self.binary(&[BinOp::And], Self::cmp)
    }
    fn cmp(&mut self) -> std::result::Result<Expr, GuardError> {
        self.binary(&[BinOp::Lt, BinOp::Le, BinOp::Gt, BinOp::Ge, BinOp::Eq, BinOp::Ne], Self::sum)
    }
    fn sum(&mut self) -> std::result::Result<Expr, GuardError> {
        self.binary(&[BinOp::Add, BinOp::Sub], Self::product)
    }
    fn product(&mut self) -> std::result::Result<Expr, GuardError> {
        self.binary(&[BinOp::Mul, BinOp::Div], Self::unary)
    }
    fn unary(&mut self) -> std::result::Result<Expr, GuardError> {
        match self.peek() {
            Some("!") => {
                self.at += 1;
                Ok(Expr::Not(Box::new(self.unary()?)))
            }
            Some("-") => {
                self.at += 1;
                Ok(Expr::Neg(Box::new(self.unary()?)))
            }
            Some("(") => {
                self.at += 1;
                let e = self.or()?;
                if self.peek() != Some(")") {
                    return Err(GuardError::MissingParen);
                }
                self.at += 1;
                Ok(e)
            }
            Some(tok) => {
                let tok = tok.to_string();
                self.at += 1;
                if let Ok(v) = tok.parse::<f64>() {
                    Ok(Expr::Num(v))
                } else if tok.chars().next().is_some_and(|c| c.is_alphabetic() || c == '_') {
                    Ok(match tok.as_str() {
                        "true" => Expr::Num(1.0),
                        "false" => Expr::Num(0.0),
                        _ => Expr::Var(tok),
                    })
                } else {
                    Err(GuardError::Token(tok))
                }
            }
            None => Err(GuardError::EndsEarly),
        }
    }
}

/// The laws of [`servoing_task`], as its runner implements them.
pub const SERVOING_LAWS: [&str; 9] = [
    "ibvs_four_points",
    "center_pitch_yaw_advance_z",
    "perpendicular_and_recenter",
    "perpendicular_joint_space",
    "recenter_xy",
    "move_gripper_to_camera",
    "descend_until_contact",
    "close_along_major_axis",
    "hold",
];

/// The laws of [`piston_cycle_task`].
pub const PISTON_CYCLE_LAWS: [&str; 5] =
    ["perceive_and_plan", "stretch_grasp_standing", "push_then_grasp", "render_and_count", "hold"];

/// A mode of a built-in task.
fn mode(name: &str, law: &str) -> ModeSpec {
    ModeSpec { name: name.into(), law: law.into() }
}

/// A transition of a built-in task, without resets.
fn transition(from: &str, to: &str, kind: TransitionKind, guard: &str) -> TransitionSpec {
    TransitionSpec { from: from.into(), to: to.into(), kind, guard: guard.into(), resets: BTreeMap::new() }
}

/// The servoing tasks' last stages: move the gripper to the camera's place, descend until
/// contact, close.
fn grasp_modes() -> [ModeSpec; 4] {
    [
        mode("shift", "move_gripper_to_camera"),
        mode("descend", "descend_until_contact"),
        mode("grasp", "close_along_major_axis"),
        mode("done", "hold"),
    ]
}

/// The transitions between [`grasp_modes`].
fn grasp_transitions() -> [TransitionSpec; 3] {
    use TransitionKind::Task;
    [
        transition("shift", "descend", Task, "arrived > 0"),
        transition("descend", "grasp", Task, "force >= contact_force"),
        transition("grasp", "done", Task, "closed > 0"),
    ]
}

/// The servoing task of the paper as an automaton: approach with 4-point IBVS (falling back
/// to centroid-only servoing while fewer than four points are seen), pre-grasp (tool
/// perpendicular to the table, object re-centred), move the gripper to the camera's place,
/// descend until the force sensor reports contact, close along the major axis.
///
/// Signals: `points` (feature points seen), `area` (object area, px), `area_grasp`,
/// `tilt` (rad from perpendicular), `offset` (px from the image centre), `arrived`
/// (1 when the gripper reached the camera's place), `force` (N), `contact_force`, `closed`.
pub fn servoing_task() -> AutomatonSpec {
    let (m, t) = (mode, transition);
    use TransitionKind::{Data, Task};
    AutomatonSpec {
        initial: "approach".into(),
        modes: vec![
            m("approach", "ibvs_four_points"),
            m("approach_centroid", "center_pitch_yaw_advance_z"),
            m("pregrasp", "perpendicular_and_recenter"),
        ]
        .into_iter()
        .chain(grasp_modes())
        .collect(),
        transitions: vec![
            t("approach", "approach_centroid", Data, "points < 4"),
            t("approach_centroid", "approach", Data, "points >= 4"),
            t("approach", "pregrasp", Task, "area >= area_grasp"),
            t("approach_centroid", "pregrasp", Task, "area >= area_grasp"),
            t("pregrasp", "shift", Task, "tilt < 0.005 && offset < 4"),
        ]
        .into_iter()
        .chain(grasp_transitions())
        .collect(),
    }
}

/// The servoing task with the paper's own laws throughout (its section 4): the approach
/// centres the part by pitch and yaw and advances by its image area (eqs. 6–7) with no
/// feature points; the pre-grasp turns the tool perpendicular to the table in joint space
/// (eq. 9) only while the part's whole face stays in view, and re-centres it by translation
/// alone (eq. 8) when it does not, alternating until the tool is perpendicular and the part
/// centred; then shift, descend and close as in [`servoing_task`].
///
/// Signals as [`servoing_task`]'s.
pub fn paper_servoing_task() -> AutomatonSpec {
    let (m, t) = (mode, transition);
    use TransitionKind::{Data, Task};
    AutomatonSpec {
        initial: "approach".into(),
        modes: vec![
            m("approach", "center_pitch_yaw_advance_z"),
            m("orient", "perpendicular_joint_space"),
            m("recenter", "recenter_xy"),
        ]
        .into_iter()
        .chain(grasp_modes())
        .collect(),
        transitions: vec![
            t("approach", "orient", Task, "area >= area_grasp"),
            t("orient", "recenter", Data, "points < 4 || tilt < 0.005"),
            t("recenter", "shift", Task, "tilt < 0.005 && offset < 4"),
            t("recenter", "orient", Task, "tilt >= 0.005 && offset < 4 && points >= 4"),
        ]
        .into_iter()
        .chain(grasp_transitions())
        .collect(),
    }
}

/// The piston cell's pick cycle as an automaton: perceive the belt and plan, grasp the
/// pistons standing, push the lying ones up (each followed by its grasp), look again, and
/// repeat for what is left.
///
/// Signals: `planned` (pistons with a plan in the last image), `remaining` (pistons still on
/// the belt), `stage_done` (1 once the current stage has run), `rounds_done`, `max_rounds`,
/// `progress` (pistons picked or pushed in the round), `deferred` (pushes it put off because a
/// neighbour was in the way) and `forced` (1 when the round pushed those too). A round that
/// did nothing but put off pushes is followed by one that pushes regardless; a round that did
/// nothing otherwise gives up.
pub fn piston_cycle_task() -> AutomatonSpec {
    let (m, t) = (mode, transition);
    use TransitionKind::{Data, Task};
    AutomatonSpec {
        initial: "perceive".into(),
        modes: vec![
            m("perceive", "perceive_and_plan"),
            m("grasp_standing", "stretch_grasp_standing"),
            m("push", "push_then_grasp"),
            m("look_again", "render_and_count"),
            m("done", "hold"),
            m("give_up", "hold"),
        ],
        transitions: vec![
            t("perceive", "done", Task, "remaining == 0"),
            t("perceive", "give_up", Data, "planned == 0"),
            t("perceive", "grasp_standing", Task, "stage_done > 0"),
            t("grasp_standing", "push", Task, "stage_done > 0"),
            t("push", "look_again", Task, "stage_done > 0"),
            t("look_again", "done", Task, "remaining == 0"),
            t(
                "look_again",
                "give_up",
                Task,
                "rounds_done >= max_rounds || (progress == 0 && (forced > 0 || deferred == 0))",
            ),
            t("look_again", "perceive", Task, "remaining > 0"),
        ],
    }
}

/// What a driver of [`piston_cycle_task`] knows after running a stage, as the signals its
/// guards read (`stage_done` is 1: the stage has run).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PistonCycleSignals {
    /// Pistons the last perception planned an action for.
    pub planned: usize,
    /// Pistons still on the belt.
    pub remaining: usize,
    /// Rounds done.
    pub rounds_done: usize,
    /// Rounds allowed.
    pub max_rounds: usize,
    /// Pistons picked or pushed in the round.
    pub progress: usize,
    /// Pushes put off because a neighbour was in the way.
    pub deferred: usize,
    /// Whether the round pushed those too.
    pub forced: bool,
}

impl PistonCycleSignals {
    /// The signals by name, for [`Automaton::step`].
    pub fn to_map(&self) -> BTreeMap<String, f64> {
        [
            ("planned", self.planned as f64),
            ("remaining", self.remaining as f64),
            ("stage_done", 1.0),
            ("rounds_done", self.rounds_done as f64),
            ("max_rounds", self.max_rounds as f64),
            ("progress", self.progress as f64),
            ("deferred", self.deferred as f64),
            ("forced", if self.forced { 1.0 } else { 0.0 }),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect()
    }
}

/// The 3D bin cell's pick cycle as an automaton, as the robot runs it: perceive (a new scan,
/// parts located, grasps planned), take the next object, get its grasp, execute the pick,
/// verify that the gripper holds the part, and then look again for the next one — or, after a
/// failed pick, retry from a new scan until `max_failures` picks in a row have failed.
///
/// Signals: `stage_done` (1 once the current stage has run), `objects` (objects waiting
/// with a feasible grasp), `picked` (1 when verify found the part in the gripper), `failures`
/// (failed picks in a row, counting this one) and `max_failures`.
pub fn bin_pick_task() -> AutomatonSpec {
    let (m, t) = (mode, transition);
    use TransitionKind::{Data, Task};
    AutomatonSpec {
        initial: "perceive".into(),
        modes: vec![
            m("perceive", "capture_locate_plan"),
            m("next_object", "take_best_object"),
            m("grasp", "request_grasp"),
            m("execute", "approach_close_lift"),
            m("verify", "check_gripper"),
            m("retry", "count_failure"),
            m("done", "hold"),
            m("give_up", "hold"),
        ],
        transitions: vec![
            t("perceive", "next_object", Task, "stage_done > 0"),
            t("next_object", "done", Data, "objects == 0"),
            t("next_object", "grasp", Task, "objects > 0"),
            t("grasp", "execute", Task, "stage_done > 0"),
            t("execute", "verify", Task, "stage_done > 0"),
            t("verify", "perceive", Task, "picked > 0"),
            t("verify", "retry", Data, "picked == 0"),
            t("retry", "give_up", Task, "failures >= max_failures"),
            t("retry", "perceive", Task, "failures < max_failures"),
        ],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sig(pairs: &[(&str, f64)]) -> BTreeMap<String, f64> {
        pairs.iter().map(|(k, v)| (k.to_string(), *v)).collect()
    }

    #[test]
    fn expressions_follow_precedence_and_short_circuit() {
        let look = |n: &str| match n {
            "a" => Some(3.0),
            "b" => Some(0.0),
            _ => None,
        };
        let ev = |s: &str| Expr::parse(s).unwrap().eval(&look).unwrap();
        assert_eq!(ev("a > 2 && !b"), 1.0);
        assert_eq!(ev("a + 2 * 3 == 9"), 1.0);
        assert_eq!(ev("(a + 2) * 3 == 9"), 0.0);
        assert_eq!(ev("b || a >= 3"), 1.0);
        assert_eq!(ev("-a < -2.5e0"), 1.0);
        // Short-circuit: the unknown name is never read.
        assert_eq!(ev("b && nobody > 1"), 0.0);
        assert!(Expr::parse("a > ").is_err());
        assert!(Expr::parse("a $ b").is_err());
        assert!(Expr::parse("(a > 1").is_err());
        assert!(Expr::parse("nobody").unwrap().eval(&look).is_err());
    }

    #[test]
    fn the_bin_cycle_picks_until_nothing_is_found_and_gives_up_after_failures_in_a_row() {
        let mut a = Automaton::new(&bin_pick_task()).unwrap();
        let done =
            sig(&[("stage_done", 1.0), ("objects", 3.0), ("picked", 1.0), ("failures", 0.0), ("max_failures", 2.0)]);
        let mut time = 0.0;
        let mut go = |a: &mut Automaton, s: &BTreeMap<String, f64>| {
            time += 1.0;
            a.step(time, s).unwrap().map(|sw| sw.to)
        };
        // A successful cycle comes back to perceive.
        for want in ["next_object", "grasp", "execute", "verify", "perceive"] {
            assert_eq!(go(&mut a, &done).as_deref(), Some(want));
        }
        // Two failures in a row: retry once, then give up.
        let failed = |f: f64| {
            sig(&[("stage_done", 1.0), ("objects", 3.0), ("picked", 0.0), ("failures", f), ("max_failures", 2.0)])
        };
        for want in ["next_object", "grasp", "execute", "verify", "retry", "perceive"] {
            assert_eq!(go(&mut a, &failed(1.0)).as_deref(), Some(want));
        }
        for want in ["next_object", "grasp", "execute", "verify", "retry", "give_up"] {
            assert_eq!(go(&mut a, &failed(2.0)).as_deref(), Some(want));
        }
        // Nothing found: done.
        let mut a = Automaton::new(&bin_pick_task()).unwrap();
        let empty = sig(&[("stage_done", 1.0), ("objects", 0.0)]);
        assert_eq!(go(&mut a, &empty).as_deref(), Some("next_object"));
        assert_eq!(go(&mut a, &empty).as_deref(), Some("done"));
    }

    #[test]
    fn the_piston_cycle_repeats_until_the_belt_is_empty_or_nothing_helps() {
        let mut a = Automaton::new(&piston_cycle_task()).unwrap();
        let go = |a: &mut Automaton, t: f64, planned: f64, remaining: f64, rounds: f64, progress: f64, forced: f64| {
            let s = sig(&[
                ("planned", planned),
                ("remaining", remaining),
                ("stage_done", 1.0),
                ("rounds_done", rounds),
                ("max_rounds", 4.0),
                ("progress", progress),
                ("forced", forced),
                ("deferred", 1.0),
            ]);
            a.step(t, &s).unwrap();
            a.mode().to_string()
        };
        assert_eq!(go(&mut a, 0.0, 6.0, 6.0, 0.0, 0.0, 0.0), "grasp_standing");
        assert_eq!(go(&mut a, 1.0, 6.0, 3.0, 0.0, 3.0, 0.0), "push");
        assert_eq!(go(&mut a, 2.0, 6.0, 1.0, 0.0, 5.0, 0.0), "look_again");
        assert_eq!(go(&mut a, 3.0, 6.0, 1.0, 1.0, 5.0, 0.0), "perceive");
        // A round that did nothing, forced: give up.
        go(&mut a, 4.0, 1.0, 1.0, 1.0, 0.0, 1.0);
        go(&mut a, 5.0, 1.0, 1.0, 1.0, 0.0, 1.0);
        assert_eq!(go(&mut a, 6.0, 1.0, 1.0, 1.0, 0.0, 1.0), "look_again");
        assert_eq!(go(&mut a, 7.0, 1.0, 1.0, 2.0, 0.0, 1.0), "give_up");
        // An empty belt ends the cycle.
        let mut b = Automaton::new(&piston_cycle_task()).unwrap();
        assert_eq!(go(&mut b, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), "done");
    }

    #[test]
    fn the_servoing_task_runs_through_its_modes_with_data_fallbacks() {
        let mut a = Automaton::new(&servoing_task()).unwrap();
        let base = [
            ("area_grasp", 12000.0),
            ("contact_force", 5.0),
            ("tilt", 0.3),
            ("offset", 40.0),
            ("arrived", 0.0),
            ("force", 0.0),
            ("closed", 0.0),
        ];
        let run = |a: &mut Automaton, t: f64, extra: &[(&str, f64)]| {
            let mut s = sig(&base);
            s.extend(sig(extra));
            a.step(t, &s).unwrap()
        };
        assert!(run(&mut a, 0.0, &[("points", 4.0), ("area", 3000.0)]).is_none());
        assert_eq!(a.law(), "ibvs_four_points");
        assert!(Automaton::with_laws(&servoing_task(), &SERVOING_LAWS).is_ok());
        assert!(Automaton::with_laws(&paper_servoing_task(), &SERVOING_LAWS).is_ok());
        assert!(Automaton::with_laws(&piston_cycle_task(), &PISTON_CYCLE_LAWS).is_ok());
        let mut typo = servoing_task();
        typo.modes[2].law = "perpendicular_and_recentre".into();
        let e = Automaton::with_laws(&typo, &SERVOING_LAWS).unwrap_err().to_string();
        assert!(e.contains("pregrasp") && e.contains("perpendicular_and_recentre"), "{e}");
        // Points lost, then found again: data transitions.
        assert_eq!(run(&mut a, 0.1, &[("points", 2.0), ("area", 4000.0)]).unwrap().kind, TransitionKind::Data);
        assert_eq!(a.mode(), "approach_centroid");
        run(&mut a, 0.2, &[("points", 4.0), ("area", 5000.0)]);
        assert_eq!(a.mode(), "approach");
        run(&mut a, 0.3, &[("points", 4.0), ("area", 12500.0)]);
        assert_eq!(a.mode(), "pregrasp");
        run(&mut a, 0.4, &[("points", 4.0), ("area", 12500.0), ("tilt", 0.001), ("offset", 0.5)]);
        run(&mut a, 0.5, &[("points", 4.0), ("area", 12500.0), ("arrived", 1.0)]);
        run(&mut a, 0.6, &[("points", 4.0), ("area", 12500.0), ("force", 6.0)]);
        run(&mut a, 0.7, &[("points", 4.0), ("area", 12500.0), ("closed", 1.0)]);
        assert_eq!(a.mode(), "done");
        let trace: Vec<(f64, &str, &str)> =
            a.trace().iter().map(|s| (s.time, s.from.as_str(), s.to.as_str())).collect();
        assert_eq!(
            trace,
            vec![
                (0.1, "approach", "approach_centroid"),
                (0.2, "approach_centroid", "approach"),
                (0.3, "approach", "pregrasp"),
                (0.4, "pregrasp", "shift"),
                (0.5, "shift", "descend"),
                (0.6, "descend", "grasp"),
                (0.7, "grasp", "done"),
            ]
        );
    }

    #[test]
    fn bad_specs_are_errors_and_resets_set_variables() {
        let mut spec = servoing_task();
        spec.initial = "nowhere".into();
        assert!(Automaton::new(&spec).unwrap_err().to_string().contains("no mode `nowhere`"));
        let mut spec = servoing_task();
        spec.transitions[0].guard = "points <".into();
        assert!(Automaton::new(&spec).unwrap_err().to_string().contains("transitions[0].guard"));
        let mut spec = servoing_task();
        spec.modes.push(spec.modes[0].clone());
        assert!(Automaton::new(&spec).is_err());
        // A timeout with a counter: time_in_mode and resets.
        let spec = AutomatonSpec {
            initial: "wait".into(),
            modes: vec![
                ModeSpec { name: "wait".into(), law: "hold".into() },
                ModeSpec { name: "retry".into(), law: "hold".into() },
            ],
            transitions: vec![TransitionSpec {
                from: "wait".into(),
                to: "retry".into(),
                kind: TransitionKind::Task,
                guard: "time_in_mode > 1.5".into(),
                resets: [("tries".to_string(), 1.0)].into(),
            }],
        };
        let mut a = Automaton::new(&spec).unwrap();
        assert!(a.step(1.0, &BTreeMap::new()).unwrap().is_none());
        assert!(a.step(2.0, &BTreeMap::new()).unwrap().is_some());
        assert_eq!(a.var("tries"), Some(1.0));
    }
}

#[cfg(test)]
mod file_tests {
    use super::*;

    #[test]
    fn an_automaton_loads_from_toml() {
        let text = r#"
initial = "approach"
[[modes]]
name = "approach"
law = "center_and_advance"
[[modes]]
name = "pregrasp"
law = "perpendicular"
[[transitions]]
from = "approach"
to = "pregrasp"
kind = "task"
guard = "area > 12000"
resets = { attempts = 0 }
"#;
        let spec: AutomatonSpec = toml::from_str(text).unwrap();
        let mut a = Automaton::new(&spec).unwrap();
        let s: BTreeMap<String, f64> = [("area".to_string(), 13000.0)].into();
        assert_eq!(a.step(0.5, &s).unwrap().unwrap().to, "pregrasp");
        assert_eq!(a.var("attempts"), Some(0.0));
        assert!(toml::from_str::<AutomatonSpec>(&text.replace("kind = \"task\"", "kind = \"later\"")).is_err());
    }
}
