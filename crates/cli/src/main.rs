//! The `binpick` command-line tool: argument parsing and glue. Each subcommand is a thin call
//! into a library crate; this file maps errors onto exit codes (0 ok, 1 failure, 2 bad usage
//! or bad input).

mod bop;
mod calibrate;
mod cell;
mod cli;
mod detect;
mod grasp;
mod info;
mod locate;
mod pieces;
mod piston;
mod robot;
mod sim;

use std::process::ExitCode;

use clap::Parser;

/// An error caused by what the user gave: a missing, malformed or out-of-range input (exit 2).
#[derive(Debug)]
pub struct BadInput(pub anyhow::Error);

impl std::fmt::Display for BadInput {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:#}", self.0)
    }
}

impl std::error::Error for BadInput {}

/// Writes a command's output to stdout. A reader that stops early (`| head`) is not an error:
/// the rest is dropped quietly.
pub fn emit(text: &str) -> anyhow::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => Ok(other?),
    }
}

/// Marks a library error as the user's input being at fault.
pub fn bad_input<E: Into<anyhow::Error>>(e: E) -> anyhow::Error {
    anyhow::Error::new(BadInput(e.into()))
}

fn run(args: cli::Args) -> anyhow::Result<()> {
    locate::set_threads(args.threads)?;
    match args.command {
        cli::Command::Info(a) => info::run(&a),
        cli::Command::Sim(cli::SimCommand::Bin(a)) => sim::run_bin(&a),
        cli::Command::Sim(cli::SimCommand::Conveyor(a)) => sim::run_conveyor(&a),
        cli::Command::Sim(cli::SimCommand::Puzzle(a)) => sim::run_puzzle(&a),
        cli::Command::Sim(cli::SimCommand::Servo(a)) => sim::run_servo(&a),
        cli::Command::Detect(cli::DetectCommand::Ellipses(a)) => detect::run_ellipses(&a),
        cli::Command::Detect(cli::DetectCommand::Pistons(a)) => detect::run_pistons(&a),
        cli::Command::Model(cli::ModelCommand::Build(a)) => locate::run_model_build(&a),
        cli::Command::Locate(a) => locate::run_locate(&a),
        cli::Command::Grasp(a) => grasp::run_grasp(&a),
        cli::Command::GraspFrames(a) => grasp::run_grasp_frames(&a),
        cli::Command::Robot(cli::RobotCommand::Fk(a)) => robot::run_fk(&a),
        cli::Command::Robot(cli::RobotCommand::Ik(a)) => robot::run_ik(&a),
        cli::Command::Match(cli::MatchCommand::Pieces(a)) => pieces::run(&a),
        cli::Command::Piston(cli::PistonCommand::Plan(a)) => piston::run_plan(&a),
        cli::Command::Sim(cli::SimCommand::PistonCycle(a)) => piston::run_cycle(&a),
        cli::Command::Bench(cli::BenchCommand::Bop(a)) => bop::run(&a),
        cli::Command::Calibrate(cli::CalibrateCommand::Bin(a)) => calibrate::run_bin(&a),
        cli::Command::Calibrate(cli::CalibrateCommand::Camera(a)) => calibrate::run_camera(&a),
        cli::Command::Calibrate(cli::CalibrateCommand::HandEye(a)) => calibrate::run_hand_eye(&a),
        cli::Command::Sim(cli::SimCommand::Calibration(a)) => calibrate::run_sim(&a),
        cli::Command::Demo(a) => cell::run_demo(&a),
        cli::Command::Serve(a) => cell::run_serve(&a),
        cli::Command::RobotSim(a) => cell::run_robot_sim(&a),
    }
}

fn main() -> ExitCode {
    let args = match cli::Args::try_parse() {
        Ok(a) => a,
        Err(e) => {
            // --help and --version print and succeed; usage errors exit 2.
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let code = if e.downcast_ref::<BadInput>().is_some() { 2 } else { 1 };
            eprintln!("binpick: error: {e:#}");
            ExitCode::from(code)
        }
    }
}
