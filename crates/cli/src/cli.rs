//! Command-line arguments.

use std::path::PathBuf;

use clap::{Parser, Subcommand};

/// binpick: vision-guided robotic picking — find parts in images and depth scans, plan
/// collision-free grasps, and drive the robot.
#[derive(Debug, Parser)]
#[command(name = "binpick", version, about, long_about = None, propagate_version = true)]
pub struct Args {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Tell what files are and what they hold (images, depth, clouds, meshes, cameras, poses).
    Info(InfoArgs),
}

/// Arguments of `binpick info`.
#[derive(Debug, clap::Args)]
pub struct InfoArgs {
    /// Files to inspect.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Camera file whose `depth_unit_m` scales 16-bit depth images.
    #[arg(long, value_name = "CAMERA.json")]
    pub camera: Option<PathBuf>,
    /// Metres per depth count (overrides the camera file; default 0.001).
    #[arg(long, value_name = "METRES")]
    pub depth_unit: Option<f64>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}
