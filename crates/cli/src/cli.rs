//! Command-line arguments.

use std::path::PathBuf;

use binpick_vision::DetectOptions;
use clap::{Parser, Subcommand};

/// binpick: vision-guided robotic picking — find parts in images and depth scans, plan
/// collision-free grasps, and drive the robot.
#[derive(Debug, Parser)]
#[command(name = "binpick", version, about, long_about = None, propagate_version = true)]
pub struct Args {
    /// Worker threads of every parallel stage (default: all cores).
    #[arg(long, value_name = "N", global = true)]
    pub threads: Option<usize>,
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Tell what files are and what they hold (images, depth, clouds, meshes, cameras, poses).
    Info(InfoArgs),
    /// Make simulated scenes with ground truth.
    #[command(subcommand)]
    Sim(SimCommand),
    /// Find things in camera images.
    #[command(subcommand)]
    Detect(DetectCommand),
    /// Part models for 3D localisation.
    #[command(subcommand)]
    Model(ModelCommand),
    /// Find CAD parts in a depth scan (RANSAM, ICP, multi-instance).
    Locate(LocateArgs),
    /// Choose collision-free grasps for located parts (key grasp frames, depth-image volumes).
    Grasp(GraspArgs),
    /// Propose key grasp frames for a part from its geometry (a start to check and edit).
    GraspFrames(GraspFramesArgs),
    /// Robot kinematics: forward and inverse.
    #[command(subcommand)]
    Robot(RobotCommand),
    /// Match shapes in images.
    #[command(subcommand)]
    Match(MatchCommand),
    /// Pistons on a belt: pushes that stand lying ones up, stretch grasps.
    #[command(subcommand)]
    Piston(PistonCommand),
    /// Benchmarks on datasets: recall and the BOP metrics against their ground truth.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Calibrations a cell needs: the bin.
    #[command(subcommand)]
    Calibrate(CalibrateCommand),
    /// Pick simulated bins of gears empty through the cell's server and the simulated robot on
    /// loopback, and write a report folder (binpick's main job).
    Demo(DemoArgs),
    /// Run the cell: a TCP server for robot controllers (frames) and PCs (JSON lines).
    Serve(ServeArgs),
    /// A simulated robot that picks a simulated bin empty through a running cell.
    RobotSim(RobotSimArgs),
}

/// Arguments of `binpick demo`.
#[derive(Debug, clap::Args)]
pub struct DemoArgs {
    /// Bins picked one after the other (0: the piston cell only).
    #[arg(long, default_value_t = 1)]
    pub bins: usize,
    /// Gears per bin.
    #[arg(long, default_value_t = 13)]
    pub count: usize,
    /// Seed of the first bin (bin k gets seed + k).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The report folder (report.json, summary.txt, overlays/, cell/).
    #[arg(long, default_value = "demo-report", value_name = "DIR")]
    pub out: PathBuf,
    /// The robot speaks JSON lines instead of frames.
    #[arg(long)]
    pub json_lines: bool,
    /// Overlay PNGs to write per cell (one per capture, from the first).
    #[arg(long, default_value_t = 16)]
    pub overlays: usize,
    /// Belts of pistons the piston cell picks after the bins (0: the bin cell only).
    #[arg(long, default_value_t = 1)]
    pub belts: usize,
    /// Pistons per belt.
    #[arg(long, default_value_t = 6)]
    pub pistons: usize,
    /// Of which lying on their side.
    #[arg(long, default_value_t = 3)]
    pub facing_forward: usize,
    /// The bin cell's part instead of binpick's gear: a mesh (.stl, .obj, .ply).
    #[arg(long, value_name = "FILE", requires = "grasps")]
    pub part: Option<PathBuf>,
    /// The part's key grasp frames for the gripper (`*.grasps.toml`; `binpick grasp-frames`
    /// proposes some).
    #[arg(long, value_name = "FILE", requires = "part")]
    pub grasps: Option<PathBuf>,
    /// The bin cell's gripper instead of the sample parallel jaws (`gripper.toml`; e.g.
    /// `samples/suction.toml`, a suction cup).
    #[arg(long, value_name = "FILE", requires = "part")]
    pub gripper: Option<PathBuf>,
    /// Metres per unit of the part's mesh file (0.001 for millimetres).
    #[arg(long, default_value_t = 1.0, value_name = "METRES")]
    pub mesh_unit: f64,
    /// Drop the bins' parts from a heap (layers, tilted, touching) instead of spreading them.
    #[arg(long)]
    pub pile: bool,
    /// Serve the operator's web view here while the demo runs (its address is printed; port 0
    /// picks a free one).
    #[arg(long, default_value = "127.0.0.1:0", value_name = "ADDR:PORT")]
    pub web: String,
    /// No web view.
    #[arg(long)]
    pub no_web: bool,
    /// Keep the web view up this many seconds after the last pick.
    #[arg(long, default_value_t = 0.0, value_name = "SECONDS")]
    pub web_linger: f64,
    /// Record every capture for the rerun viewer (scan, located parts, grasp) into this
    /// `.rrd` file; needs binpick built with `--features rerun`.
    #[arg(long, value_name = "FILE")]
    pub rerun: Option<PathBuf>,
}

/// Arguments of `binpick serve`.
#[derive(Debug, clap::Args)]
pub struct ServeArgs {
    /// The cell's configuration.
    #[arg(long, value_name = "cell.toml")]
    pub config: PathBuf,
    /// Listen here instead of the configuration's `server.listen`.
    #[arg(long, value_name = "ADDR:PORT")]
    pub listen: Option<String>,
    /// Serve the operator's web view here (instead of the configuration's `web.listen`).
    #[arg(long, value_name = "ADDR:PORT")]
    pub web: Option<String>,
    /// Record every capture for the rerun viewer into this `.rrd` file (finished on Ctrl-C);
    /// needs binpick built with `--features rerun`.
    #[arg(long, value_name = "FILE")]
    pub rerun: Option<PathBuf>,
}

/// Arguments of `binpick robot-sim`.
#[derive(Debug, clap::Args)]
pub struct RobotSimArgs {
    /// The cell's address.
    #[arg(long, value_name = "ADDR:PORT")]
    pub connect: String,
    /// The folder the cell reads scans from (its `source.dir`): the robot puts each look of its
    /// bin there before asking for a capture.
    #[arg(long, value_name = "DIR")]
    pub scans: PathBuf,
    /// Gears in the bin.
    #[arg(long, default_value_t = 13)]
    pub count: usize,
    /// Seed of the bin.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The gripper (the cell's, for the simulated pick); binpick's sample if not given.
    #[arg(long, value_name = "gripper.toml")]
    pub gripper: Option<PathBuf>,
    /// Speak JSON lines instead of frames.
    #[arg(long)]
    pub json_lines: bool,
    /// Print the run as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The `binpick piston` subcommands.
#[derive(Debug, Subcommand)]
pub enum PistonCommand {
    /// The actions for every piston in a belt image: stretch grasp, or push then stretch grasp.
    Plan(PistonPlanArgs),
}

/// Arguments of `binpick piston plan`.
#[derive(Debug, clap::Args)]
pub struct PistonPlanArgs {
    /// The image of the belt, seen from straight above.
    pub image: PathBuf,
    /// The camera (camera.json).
    #[arg(long, value_name = "camera.json")]
    pub camera: PathBuf,
    /// The piston and the belt.
    #[command(flatten)]
    pub belt: BeltArgs,
    /// Print the plans as JSON.
    #[arg(long)]
    pub json: bool,
    /// Write the image with each piston's plan drawn.
    #[arg(long, value_name = "OUT.png")]
    pub overlay: Option<PathBuf>,
}

/// The piston and the belt it lies on.
#[derive(Debug, clap::Args)]
pub struct BeltArgs {
    /// The piston: its dimensions (metres), mass, friction and gripper (piston.toml);
    /// binpick's default piston if not given.
    #[arg(long, value_name = "piston.toml")]
    pub piston: Option<PathBuf>,
    /// Distance from the camera to the belt, metres: the camera looks straight down, image x
    /// along the belt's x, image y against its y.
    #[arg(long, default_value_t = 0.8, value_name = "METRES")]
    pub belt_distance: f64,
}

/// The `binpick match` subcommands.
#[derive(Debug, Subcommand)]
pub enum MatchCommand {
    /// Which puzzle piece fits each slot (contour curvature, homographies).
    Pieces(MatchPiecesArgs),
}

/// Arguments of `binpick match pieces`.
#[derive(Debug, clap::Args)]
pub struct MatchPiecesArgs {
    /// An RGB image of the pieces and the board.
    pub image: std::path::PathBuf,
    /// The pieces' RGB box, `rmin,gmin,bmin,rmax,gmax,bmax` (default: colourful pixels).
    #[arg(long, value_name = "BOX", value_parser = parse_rgb_box)]
    pub piece_box: Option<binpick_vision::puzzle::RgbBox>,
    /// The slots' RGB box (default: dark pixels).
    #[arg(long, value_name = "BOX", value_parser = parse_rgb_box)]
    pub slot_box: Option<binpick_vision::puzzle::RgbBox>,
    /// Print the matches as JSON.
    #[arg(long)]
    pub json: bool,
    /// Write the image with each slot joined to its piece.
    #[arg(long, value_name = "OUT.png")]
    pub overlay: Option<std::path::PathBuf>,
}

/// The `binpick robot` subcommands.
#[derive(Debug, Subcommand)]
pub enum RobotCommand {
    /// The flange pose of a joint vector.
    Fk(RobotFkArgs),
    /// A joint vector (within the limits) for a flange pose.
    Ik(RobotIkArgs),
}

/// Which robot.
#[derive(Debug, clap::Args)]
pub struct RobotArg {
    /// `puma560` (built in, standard DH) or a URDF file.
    #[arg(long, value_name = "puma560|FILE.urdf")]
    pub robot: String,
    /// The URDF link the chain ends at (default: the tree's only leaf).
    #[arg(long, value_name = "LINK")]
    pub tip: Option<String>,
    /// Joint angles in degrees instead of radians.
    #[arg(long)]
    pub degrees: bool,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `binpick robot fk`.
#[derive(Debug, clap::Args)]
pub struct RobotFkArgs {
    /// The robot.
    #[command(flatten)]
    pub robot: RobotArg,
    /// Joint values, comma-separated (radians, metres for prismatic joints).
    #[arg(long, value_name = "q1,...,qn", allow_hyphen_values = true, value_parser = parse_joints)]
    pub q: Joints,
}

/// Arguments of `binpick robot ik`.
#[derive(Debug, clap::Args)]
pub struct RobotIkArgs {
    /// The robot.
    #[command(flatten)]
    pub robot: RobotArg,
    /// The flange pose in the base frame: 16 comma-separated numbers (4x4, row-major, metres)
    /// or a JSON file with {"pose": 4x4}.
    #[arg(long, value_name = "POSE", allow_hyphen_values = true)]
    pub pose: String,
    /// Joint values to start from (default: the middle of the limits).
    #[arg(long, value_name = "q1,...,qn", allow_hyphen_values = true, value_parser = parse_joints)]
    pub seed_q: Option<Joints>,
}

/// Arguments of `binpick grasp`.
#[derive(Debug, clap::Args)]
pub struct GraspArgs {
    /// The scan: a depth image (with --camera) or a point cloud (.ply, .pcd; an organised cloud
    /// is read as its sensor's depth image), bin included.
    #[arg(long, value_name = "depth.png|cloud.ply")]
    pub scan: std::path::PathBuf,
    /// The depth camera (camera.json with depth_unit_m).
    #[arg(long, value_name = "camera.json")]
    pub camera: Option<std::path::PathBuf>,
    /// The located parts (as `binpick locate --json` writes them).
    #[arg(long, value_name = "poses.json")]
    pub poses: std::path::PathBuf,
    /// The gripper (gripper.toml).
    #[arg(long, value_name = "gripper.toml")]
    pub gripper: std::path::PathBuf,
    /// The part's key grasp frames (part.grasps.toml).
    #[arg(long, value_name = "part.grasps.toml")]
    pub grasps: std::path::PathBuf,
    /// The calibrated bin (bin.toml): its walls fill the depth the sensor lost on them.
    #[arg(long, value_name = "bin.toml")]
    pub bin: Option<std::path::PathBuf>,
    /// The part's mesh (.stl, .obj, .ply): space the located parts fill is then known, not
    /// unseen (steep and shiny faces the sensor lost no longer count as threat).
    #[arg(long, value_name = "MESH")]
    pub part: Option<std::path::PathBuf>,
    /// Metres per unit of the part's mesh file (0.001 for millimetres).
    #[arg(long, default_value_t = 1.0, value_name = "METRES", requires = "part")]
    pub mesh_unit: f64,
    /// Pixel size of the through-the-gripper images, metres.
    #[arg(long, default_value_t = binpick_grasp::PlanOptions::default().pixel, value_name = "METRES")]
    pub pixel: f64,
    /// Print the grasps as JSON: {"grasps": [{"part", "kgf", "pose", "opening", "penalty", ...}]}.
    #[arg(long)]
    pub json: bool,
    /// Write the depth image with the best grasps' gripper outlined.
    #[arg(long, value_name = "OUT.png")]
    pub overlay: Option<std::path::PathBuf>,
    /// Print the time taken to stderr.
    #[arg(long)]
    pub timings: bool,
}

/// Arguments of `binpick grasp-frames`.
#[derive(Debug, clap::Args)]
pub struct GraspFramesArgs {
    /// The part's mesh (.stl, .obj, .ply).
    #[arg(long, value_name = "MESH")]
    pub part: std::path::PathBuf,
    /// Metres per unit of the part's mesh file (0.001 for millimetres).
    #[arg(long, default_value_t = 1.0, value_name = "METRES")]
    pub mesh_unit: f64,
    /// The gripper (gripper.toml): parallel jaws that close on the part (`kind = "external"`) or
    /// spread in its bore (`"internal"`), or a suction cup (`"suction"`).
    #[arg(long, value_name = "gripper.toml")]
    pub gripper: std::path::PathBuf,
    /// Room between each jaw and the part as the gripper approaches, metres.
    #[arg(long, default_value_t = 0.005, value_name = "METRES")]
    pub clearance: f64,
    /// The part's density: the frames file then gives its mass and centre of mass (`[part]`),
    /// and a suction cup's grasps are checked against its weight (steel 7850, aluminium 2700).
    #[arg(long, value_name = "KG_PER_M3")]
    pub density: Option<f64>,
    /// Write the frames here (part.grasps.toml) instead of printing them.
    #[arg(long, short = 'o', value_name = "FILE")]
    pub out: Option<std::path::PathBuf>,
}

/// The `binpick model` subcommands.
#[derive(Debug, Subcommand)]
pub enum ModelCommand {
    /// Sample a mesh and build its relation table into a `.bpm` cache file.
    Build(ModelBuildArgs),
}

/// Arguments of `binpick model build`.
#[derive(Debug, clap::Args)]
pub struct ModelBuildArgs {
    /// The part's mesh (.stl, .obj, .ply).
    pub mesh: PathBuf,
    /// The cache file to write (default: the mesh's name with `.bpm`).
    #[arg(short, long, value_name = "OUT.bpm")]
    pub out: Option<PathBuf>,
    /// Metres per unit of the mesh file (0.001 for millimetre CAD files).
    #[arg(long, default_value_t = 1.0, value_name = "METRES")]
    pub mesh_unit: f64,
    /// Sample spacing as a fraction of the part's diameter.
    #[arg(long, default_value_t = 0.04, value_name = "FRACTION")]
    pub sampling: f64,
}

/// Search modes of `binpick locate`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LocateMode {
    /// Oriented point pairs on the whole surface (the default).
    Dipole,
    /// Point triangles on depth-edge points, for parts made of planar faces.
    Tripole,
    /// Dipoles (binpick's verification, edge alignment and turned-over checks deal with the
    /// planar-face ambiguity the paper's tripoles address; see the README).
    Auto,
}

/// Arguments of `binpick locate`.
#[derive(Debug, clap::Args)]
pub struct LocateArgs {
    /// The part: a mesh (.stl, .obj, .ply; built on the fly) or a `.bpm` cache. With --bop:
    /// default `models/obj_ID.ply` beside the split, in millimetres.
    #[arg(long, value_name = "part.stl|part.bpm", required_unless_present = "bop")]
    pub model: Option<PathBuf>,
    /// The scan: a depth image (.png/.tif; 16-bit with --camera, or float metres), or a
    /// point cloud (.ply, .pcd; an organised cloud is read as its sensor's depth image).
    #[arg(long, value_name = "depth.png|cloud.pcd", required_unless_present = "bop", conflicts_with = "bop")]
    pub scan: Option<PathBuf>,
    /// One image of a BOP dataset: the split folder (DATASET/test), with --scene, --image and
    /// --obj. The camera, depth unit and model come from the dataset.
    #[arg(long, value_name = "SPLIT_DIR", requires_all = ["scene", "image", "obj"])]
    pub bop: Option<PathBuf>,
    /// BOP scene id (with --bop).
    #[arg(long, value_name = "ID", requires = "bop")]
    pub scene: Option<u32>,
    /// BOP image id in the scene (with --bop).
    #[arg(long, value_name = "ID", requires = "bop")]
    pub image: Option<u32>,
    /// BOP object id (with --bop).
    #[arg(long, value_name = "ID", requires = "bop")]
    pub obj: Option<u32>,
    /// The depth camera (camera.json with depth_unit_m); needed for depth images and overlays.
    #[arg(long, value_name = "camera.json")]
    pub camera: Option<PathBuf>,
    /// The calibrated bin (bin.toml): its points leave the matching set.
    #[arg(long, value_name = "bin.toml")]
    pub bin: Option<PathBuf>,
    /// Move the largest plane out of the matching set whenever it holds at least a fifth of
    /// the points, even where it does not look like a support (without --bin, a floor or
    /// table the parts lie on is removed anyway).
    #[arg(long, conflicts_with = "keep_plane")]
    pub remove_plane: bool,
    /// Keep every plane: no floor or table is removed without --bin.
    #[arg(long)]
    pub keep_plane: bool,
    /// Metres per unit of the mesh file.
    #[arg(long, default_value_t = 1.0, value_name = "METRES")]
    pub mesh_unit: f64,
    /// Most parts to return.
    #[arg(long, default_value_t = binpick_locate::LocateOptions::default().max_parts, value_name = "N")]
    pub max: usize,
    /// Search mode.
    #[arg(long, value_enum, default_value_t = LocateMode::Auto)]
    pub mode: LocateMode,
    /// Seed of the random search.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print the poses as JSON: {"poses": [{"pose": 4x4 T_cam_part, "score", "inliers"}]}.
    #[arg(long)]
    pub json: bool,
    /// Write the depth image with each located part drawn and numbered.
    #[arg(long, value_name = "OUT.png")]
    pub overlay: Option<PathBuf>,
    /// Print each stage's time to stderr.
    #[arg(long)]
    pub timings: bool,
}

/// The `binpick calibrate` subcommands.
#[derive(Debug, Subcommand)]
pub enum CalibrateCommand {
    /// The camera's intrinsics and lens distortion (camera.json) from photographs of a board.
    Camera(CalibrateCameraArgs),
    /// The camera's pose on the flange (eye-in-hand) or in the robot's base (eye-to-hand) from
    /// photographs of a board at robot stations.
    HandEye(CalibrateHandEyeArgs),
    /// The bin's pose and size (bin.toml) from a depth scan of it empty: floor and wall planes.
    Bin(CalibrateBinArgs),
}

/// The calibration board.
#[derive(Debug, Clone, clap::Args)]
pub struct BoardArgs {
    /// The board's pattern: chessboard, circles or asymmetric-circles (OpenCV's grids).
    #[arg(long, value_parser = binpick_calib::Pattern::parse)]
    pub pattern: binpick_calib::Pattern,
    /// The grid, COLSxROWS: a chessboard's inner corners, or dots per row x rows.
    #[arg(long, value_name = "CxR", value_parser = binpick_calib::board::parse_grid)]
    pub grid: (usize, usize),
    /// The grid's period, metres: a chessboard's square, the dots' spacing (OpenCV's square
    /// size for asymmetric grids).
    #[arg(long, value_name = "M")]
    pub spacing: f64,
    /// The dots' radius, metres (circle grids); measured from the images when not given.
    #[arg(long, value_name = "M")]
    pub radius: Option<f64>,
}

/// Arguments of `binpick calibrate camera`.
#[derive(Debug, clap::Args)]
pub struct CalibrateCameraArgs {
    /// Photographs of the board from varied angles (PNG, JPEG, PNM, TIFF; 3 or more, 10–20
    /// recommended).
    #[arg(required = true, value_name = "IMAGE")]
    pub images: Vec<PathBuf>,
    /// The board.
    #[command(flatten)]
    pub board: BoardArgs,
    /// Where to write camera.json (default: print it).
    #[arg(long, short, value_name = "camera.json")]
    pub out: Option<PathBuf>,
    /// Print a JSON report (camera, uncertainties, per-image errors and detections).
    #[arg(long)]
    pub json: bool,
    /// Write each image with its detected (green) and reprojected (red) points into DIR.
    #[arg(long, value_name = "DIR")]
    pub overlay: Option<PathBuf>,
    /// Keep k3 at 0 (for lenses with little distortion or few views).
    #[arg(long)]
    pub fix_k3: bool,
    /// Keep the tangential coefficients p1, p2 at 0.
    #[arg(long)]
    pub no_tangential: bool,
}

/// Where the camera is, for hand-eye calibration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MountArg {
    /// On the flange, looking at a fixed board: finds T_flange_cam.
    EyeInHand,
    /// Fixed, looking at a board on the flange: finds T_base_cam (cell.toml's t_base_cam).
    EyeToHand,
}

/// Arguments of `binpick calibrate hand-eye`.
#[derive(Debug, clap::Args)]
pub struct CalibrateHandEyeArgs {
    /// The board's photographs, one per robot station (3 or more, rotating the flange about
    /// different axes; 10–20 recommended).
    #[arg(required = true, value_name = "IMAGE")]
    pub images: Vec<PathBuf>,
    /// The board.
    #[command(flatten)]
    pub board: BoardArgs,
    /// Where the camera is.
    #[arg(long, value_enum)]
    pub mode: MountArg,
    /// The stations: {"stations": [{"image": "view_00.png", "t_base_flange": 4x4}]} or with
    /// "joints": [q1, ...] (then --robot), matched to the images by file name when named, else
    /// in order.
    #[arg(long, value_name = "stations.json")]
    pub robot_poses: PathBuf,
    /// The robot, for stations that give joints: `puma560` or a URDF file.
    #[arg(long, value_name = "puma560|robot.urdf")]
    pub robot: Option<String>,
    /// The URDF link whose pose is the flange (default: the end of the longest chain).
    #[arg(long, value_name = "LINK", requires = "robot")]
    pub tip: Option<String>,
    /// The stations' joints are in degrees instead of radians (every joint value is scaled).
    #[arg(long, requires = "robot")]
    pub degrees: bool,
    /// The camera's calibration; default: calibrated from the same images.
    #[arg(long, value_name = "camera.json")]
    pub camera: Option<PathBuf>,
    /// The robot's pose noise, millimetres and degrees (σ per axis), weighing its poses
    /// against the images in the refinement.
    #[arg(long, value_name = "MM,DEG", default_value = "0.1,0.01", value_parser = parse_noise)]
    pub robot_noise: (f64, f64),
    /// Where to write the result (JSON; default: print it).
    #[arg(long, short, value_name = "hand_eye.json")]
    pub out: Option<PathBuf>,
    /// Print the JSON result instead of the summary.
    #[arg(long)]
    pub json: bool,
}

/// Comma-separated finite numbers.
pub(crate) fn numbers(s: &str) -> Result<Vec<f64>, String> {
    s.split(',')
        .map(|t| {
            let t = t.trim();
            t.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| format!("`{t}` is not a finite number"))
        })
        .collect()
}

/// Joint values as given (`--degrees` decides their unit), comma-separated.
#[derive(Debug, Clone, PartialEq)]
pub struct Joints(pub Vec<f64>);

fn parse_joints(s: &str) -> Result<Joints, String> {
    numbers(s).map(Joints)
}

/// `rmin,gmin,bmin,rmax,gmax,bmax`, each 0 to 255, each min at most its max.
fn parse_rgb_box(s: &str) -> Result<binpick_vision::puzzle::RgbBox, String> {
    let v: Vec<u8> = s
        .split(',')
        .map(|t| t.trim().parse::<u8>().map_err(|_| format!("`{}` is not 0 to 255", t.trim())))
        .collect::<Result<_, _>>()?;
    if v.len() != 6 || (0..3).any(|k| v[k] > v[k + 3]) {
        return Err("expected rmin,gmin,bmin,rmax,gmax,bmax with each min <= max".into());
    }
    Ok(binpick_vision::puzzle::RgbBox { min: [v[0], v[1], v[2]], max: [v[3], v[4], v[5]] })
}

fn parse_sim_noise(s: &str) -> Result<(f64, f64), String> {
    match numbers(s) {
        Ok(v) if v.len() == 2 && v.iter().all(|x| *x == 0.0) => Ok((0.0, 0.0)),
        _ => parse_noise(s),
    }
}

fn parse_noise(s: &str) -> Result<(f64, f64), String> {
    let v = numbers(s)?;
    match v[..] {
        [mm, deg] if mm.is_finite() && deg.is_finite() && mm > 0.0 && deg > 0.0 => Ok((mm, deg)),
        [_, _] => Err("both noises must be finite and > 0".into()),
        _ => Err(format!("two values MM,DEG are needed, got {}", v.len())),
    }
}

/// Arguments of `binpick calibrate bin`.
#[derive(Debug, clap::Args)]
pub struct CalibrateBinArgs {
    /// A depth scan of the empty bin (16-bit PNG/TIFF with --camera's unit, or float TIFF).
    #[arg(long, value_name = "empty.png")]
    pub scan: PathBuf,
    /// The depth camera (camera.json with depth_unit_m).
    #[arg(long, value_name = "camera.json")]
    pub camera: PathBuf,
    /// The bin's inner length, width and wall height, metres, when known: one wall of each
    /// direction is then enough, and the sizes are not measured.
    #[arg(long, value_name = "L,W,H", value_parser = parse_bin_size)]
    pub size: Option<[f64; 3]>,
    /// Where to write bin.toml (default: print it).
    #[arg(long, short, value_name = "bin.toml")]
    pub out: Option<PathBuf>,
    /// Print the result as JSON (with the fit's residuals) instead of TOML.
    #[arg(long)]
    pub json: bool,
}

/// The `binpick bench` subcommands.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Locate every target of a BOP split; write the BOP results CSV and print recall at
    /// ADD-S < 0.1 d and the BOP 2019 recalls of MSSD and MSPD.
    Bop(BenchBopArgs),
}

/// Arguments of `binpick bench bop`.
#[derive(Debug, clap::Args)]
pub struct BenchBopArgs {
    /// The split folder (DATASET/test, DATASET/val, ...), holding scenes 000000/ ...
    pub split: PathBuf,
    /// The models folder (obj_NNNNNN.ply in mm, models_info.json); default: DATASET/models.
    #[arg(long, value_name = "DIR")]
    pub models: Option<PathBuf>,
    /// The object to locate (default: every object the targets name).
    #[arg(long, value_name = "ID")]
    pub obj: Option<u32>,
    /// The targets file; default: DATASET/test_targets_bop19.json when present, else every
    /// image of the split with the object, all its instances with at least 10 % visible.
    #[arg(long, value_name = "test_targets_bop19.json")]
    pub targets: Option<PathBuf>,
    /// Where to write the BOP results CSV (default: binpick_DATASET-SPLIT.csv here).
    #[arg(long, short, value_name = "FILE.csv")]
    pub out: Option<PathBuf>,
    /// Stop after this many targets (a quick look at a large split).
    #[arg(long, value_name = "N")]
    pub limit: Option<usize>,
    /// Seed of the random search.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The `binpick detect` subcommands.
#[derive(Debug, Subcommand)]
pub enum DetectCommand {
    /// Ellipses (circular edges seen in perspective) in a gray or colour image.
    Ellipses(DetectEllipsesArgs),
    /// Pistons on a conveyor: facing up or forwards, their centres and lying axes.
    Pistons(DetectPistonsArgs),
}

/// Arguments of `binpick detect ellipses`.
#[derive(Debug, clap::Args)]
pub struct DetectEllipsesArgs {
    /// The image (PNG, PGM, JPEG, TIFF; colour is converted to gray, 16-bit scaled to 8).
    pub image: PathBuf,
    /// Print the ellipses as JSON: a list of {cx, cy, a, b, angle, score}.
    #[arg(long)]
    pub json: bool,
    /// Write the image with each ellipse drawn and numbered.
    #[arg(long, value_name = "OUT.png")]
    pub overlay: Option<PathBuf>,
    /// Print each stage's time to stderr.
    #[arg(long)]
    pub timings: bool,
    /// Run the detector this many times (keeping its buffers, as a camera loop does) and
    /// report the run with the median total time (1 to 1000).
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub repeat: usize,
    /// Fraction of the perimeter that edge pixels must support.
    #[arg(long, value_name = "FRACTION", default_value_t = DetectOptions::default().min_support)]
    pub min_support: f64,
    /// Largest RMS distance of an ellipse's edge pixels, pixels.
    #[arg(long, value_name = "PX", default_value_t = DetectOptions::default().max_residual)]
    pub max_residual: f64,
    /// Keep only ellipses whose contrast runs one way along this share of their support
    /// (0.9-0.95 for parts on a plain background; 0: off).
    #[arg(long, value_name = "FRACTION", default_value_t = DetectOptions::default().min_polarity)]
    pub min_polarity: f64,
    /// Smallest semi-minor axis of an ellipse, pixels (ellipses under 6 px must pass
    /// stricter tests: support 0.9, one contrast all round; raise it to 6 where nothing that
    /// small matters, such as highlights on glossy parts).
    #[arg(long, value_name = "PX", default_value_t = DetectOptions::default().min_axis)]
    pub min_axis: f64,
    /// Make every candidate a single curve (stage 5 off), to measure what grouping the arcs
    /// of broken rims buys.
    #[arg(long)]
    pub no_grouping: bool,
}

/// Arguments of `binpick detect pistons`.
#[derive(Debug, clap::Args)]
pub struct DetectPistonsArgs {
    /// The image of the belt, seen from above.
    pub image: PathBuf,
    /// The camera (camera.json): with it, pistons are told apart by their expected sizes.
    #[arg(long, value_name = "camera.json")]
    pub camera: Option<PathBuf>,
    /// The piston and the belt (the distance is used with --camera).
    #[command(flatten)]
    pub belt: BeltArgs,
    /// Print the pistons as JSON.
    #[arg(long)]
    pub json: bool,
    /// Write the image with each piston's ellipse drawn and numbered.
    #[arg(long, value_name = "OUT.png")]
    pub overlay: Option<PathBuf>,
    /// Fraction of the perimeter that edge pixels must support.
    #[arg(long, value_name = "FRACTION", default_value_t = DetectOptions::default().min_support)]
    pub min_support: f64,
}

/// The `binpick sim` subcommands.
#[derive(Debug, Subcommand)]
pub enum SimCommand {
    /// Parts dropped into a bin and settled, seen by a depth camera from above.
    Bin(SimBinArgs),
    /// Pistons on a conveyor belt seen by a gray camera from above.
    Conveyor(SimConveyorArgs),
    /// Puzzle pieces beside a board with their slots, seen by an RGB camera from above.
    Puzzle(SimPuzzleArgs),
    /// Eye-in-hand servoing trials: a Puma 560 with a flange camera picks a part off a table.
    Servo(SimServoArgs),
    /// Piston pick cycles on a simulated belt: image, detection, plans, pushes in physics, picks.
    PistonCycle(SimPistonCycleArgs),
    /// Calibration boards seen by a camera with known intrinsics, distortion and poses, from a
    /// robot's flange or a fixed mount: ground truth for `calibrate camera` and `hand-eye`.
    Calibration(SimCalibrationArgs),
}

/// Arguments of `binpick sim calibration`.
#[derive(Debug, clap::Args)]
pub struct SimCalibrationArgs {
    /// The board.
    #[command(flatten)]
    pub board: BoardArgs,
    /// Number of robot stations (views).
    #[arg(long, default_value_t = 15)]
    pub views: usize,
    /// Where the camera is.
    #[arg(long, value_enum, default_value = "eye-in-hand")]
    pub mount: MountArg,
    /// Image noise, grey levels (σ).
    #[arg(long, default_value_t = 2.0)]
    pub noise: f64,
    /// The reported robot poses' noise, millimetres and degrees (σ per axis; 0 for none).
    #[arg(long, value_name = "MM,DEG", default_value = "0.1,0.01", value_parser = parse_sim_noise)]
    pub robot_noise: (f64, f64),
    /// Seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output folder (created if needed): view_NN.png, camera_truth.json, stations.json,
    /// truth.json.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// Arguments of `binpick sim piston-cycle`.
#[derive(Debug, clap::Args)]
pub struct SimPistonCycleArgs {
    /// Pistons per scene.
    #[arg(long, default_value_t = 6)]
    pub pistons: usize,
    /// How many of them lie on their side (facing forwards).
    #[arg(long, default_value_t = 3)]
    pub facing_forward: usize,
    /// Number of scenes (scene i uses seed + i).
    #[arg(long, default_value_t = 1)]
    pub scenes: u64,
    /// Seed of the first scene.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The piston, its mass, friction and gripper (piston.toml); binpick's defaults if not given.
    #[arg(long, value_name = "piston.toml")]
    pub piston: Option<PathBuf>,
    /// Write report.json, summary.txt and the first image of a scene with its plans drawn (the
    /// first scene and each that left a piston behind) into this folder.
    #[arg(long, value_name = "DIR")]
    pub report: Option<PathBuf>,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `binpick sim servo`.
#[derive(Debug, clap::Args)]
pub struct SimServoArgs {
    /// Number of trials (random part pose and start pose each).
    #[arg(long, default_value_t = 10)]
    pub trials: u64,
    /// Seed of the first trial (trial i uses seed + i).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Image noise, grey levels.
    #[arg(long, default_value_t = 6.0)]
    pub noise: f64,
    /// Camera frames per second (the control loop runs at 100 Hz on the latest frame).
    #[arg(long, default_value_t = 30.0)]
    pub frame_rate: f64,
    /// Lens blur of the camera image, pixels (σ).
    #[arg(long, default_value_t = 0.8)]
    pub blur: f64,
    /// The control scheme: binpick's four-point IBVS, or the paper's laws (eqs. 6-9).
    #[arg(long, value_enum, default_value_t = ServoSchemeArg::FourPoint)]
    pub scheme: ServoSchemeArg,
    /// Print the trials as JSON.
    #[arg(long)]
    pub json: bool,
    /// Also write the trials (JSON) and a text summary into this folder.
    #[arg(long, value_name = "DIR")]
    pub report: Option<std::path::PathBuf>,
}

/// `--scheme` of `binpick sim servo`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ServoSchemeArg {
    /// Four-point IBVS approach, the paper's centroid law as its fallback.
    FourPoint,
    /// The paper's laws throughout: centroid approach, joint-space pre-grasp while in view.
    Paper,
}

/// Arguments of `binpick sim puzzle`.
#[derive(Debug, clap::Args)]
pub struct SimPuzzleArgs {
    /// Pieces (and slots) on the table, 1 to 12.
    #[arg(long, default_value_t = 6)]
    pub pieces: usize,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output folder (created if needed).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// Arguments of `binpick sim conveyor`.
#[derive(Debug, clap::Args)]
pub struct SimConveyorArgs {
    /// Pistons per image.
    #[arg(long, default_value_t = 6)]
    pub pistons: usize,
    /// How many of them lie on their side (facing forwards).
    #[arg(long, default_value_t = 3)]
    pub facing_forward: usize,
    /// Number of scenes (each in its own `scene-NNNN` folder when more than one).
    #[arg(long, default_value_t = 1)]
    pub scenes: usize,
    /// Seed of the first scene (scene i uses seed + i).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Image noise, grey levels (standard deviation).
    #[arg(long, default_value_t = 8.0)]
    pub noise: f64,
    /// Gaussian blur, pixels (standard deviation; 0 for none).
    #[arg(long, default_value_t = 1.0)]
    pub blur: f64,
    /// JPEG quality of a lossy round trip (1-100), for compression artefacts.
    #[arg(long)]
    pub jpeg: Option<u8>,
    /// Flat bars laid across pistons above the belt, hiding parts of their rims.
    #[arg(long, default_value_t = 0)]
    pub occluders: usize,
    /// Output folder (created if needed).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// Arguments of `binpick sim bin`.
#[derive(Debug, clap::Args)]
pub struct SimBinArgs {
    /// The part: a mesh file (.stl, .obj, .ply), or `piston` or `gear` for binpick's
    /// parametric parts.
    #[arg(long, value_name = "FILE|piston|gear")]
    pub part: String,
    /// Metres per unit of the mesh file (0.001 for millimetre CAD files).
    #[arg(long, default_value_t = 1.0, value_name = "METRES")]
    pub mesh_unit: f64,
    /// Parts per bin.
    #[arg(long, default_value_t = 10)]
    pub count: usize,
    /// Number of scenes (each in its own `scene-NNNN` folder when more than one).
    #[arg(long, default_value_t = 1)]
    pub scenes: usize,
    /// Seed of the first scene (scene i uses seed + i).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The part is metallic: the sensor loses some returns on it.
    #[arg(long)]
    pub metallic: bool,
    /// Drop the parts from a heap over the bin's centre, so that they lie in several
    /// layers, tilted, touching and partly hidden (default: spread over the floor).
    #[arg(long)]
    pub pile: bool,
    /// The bin's inner length, width and wall height, metres (default 0.6,0.4,0.25).
    #[arg(long, value_name = "L,W,H", value_parser = parse_bin_size, conflicts_with = "bin")]
    pub bin_size: Option<[f64; 3]>,
    /// Take the bin's sizes and wall slope from a bin.toml.
    #[arg(long, value_name = "bin.toml")]
    pub bin: Option<PathBuf>,
    /// Height of the depth camera above the bin floor, metres (default 1.1).
    #[arg(long, value_name = "METRES")]
    pub camera_height: Option<f64>,
    /// Multiply the sensor's depth noise by this (2 for a noisier sensor).
    #[arg(long, default_value_t = 1.0, value_name = "FACTOR")]
    pub noise_scale: f64,
    /// Layout of the output: binpick's scene folders, or a BOP dataset (`models/` in mm with
    /// `models_info.json` and the part's symmetries, `test/NNNNNN/` per scene,
    /// `test_targets_bop19.json`).
    #[arg(long, value_enum, default_value_t = SceneFormat::Binpick)]
    pub format: SceneFormat,
    /// Output folder (created if needed).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// How `binpick sim bin` lays out its scenes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SceneFormat {
    /// One folder per scene: depth.png, camera.json, cloud.ply, truth.json, part.stl, bin.toml.
    Binpick,
    /// The BOP benchmark's dataset layout.
    Bop,
}

/// `L,W,H` in metres, each finite and > 0.
fn parse_bin_size(s: &str) -> Result<[f64; 3], String> {
    let v = numbers(s)?;
    match v[..] {
        [l, w, h] if v.iter().all(|x| x.is_finite() && *x > 0.0 && *x <= 10.0) => Ok([l, w, h]),
        [_, _, _] => Err("each size must be a number in (0, 10] metres".into()),
        _ => Err(format!("three sizes L,W,H are needed, got {}", v.len())),
    }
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
