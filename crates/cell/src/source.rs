//! Where the cell's scans and images come from: a folder that a sensor's driver (or
//! `binpick robot-sim`) drops depth images or belt images into, or binpick's simulated bin and
//! belt.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::SystemTime;

use binpick_core::bin::BIN_MARGIN;
use binpick_core::{CameraIntrinsics, Mesh, Pose, Real};
use binpick_sim::bin_world::BinWorld;
use binpick_sim::scene::BinSceneOptions;

use crate::error::{CellError, Result};
use crate::pipeline::DepthScan;

/// A source of depth scans (bin cells) or belt images (piston cells).
#[derive(Debug, Clone)]
pub enum Source {
    /// The newest depth image (16-bit PNG/TIFF, float TIFF) or PCD cloud in a folder.
    Folder(Box<FolderSource>),
    /// A simulated bin (shared with whoever picks from it).
    Sim(Arc<Mutex<BinWorld>>),
    /// A simulated belt of pistons (shared with whoever pushes and picks on it).
    Belt(Arc<Mutex<crate::piston::BeltWorld>>),
    /// The newest gray PNG in a folder, from a camera `belt_distance` metres straight above
    /// the belt.
    BeltFolder(Box<FolderSource>, Real),
}

/// One look at a belt: the gray image, its camera, `T_belt_cam`.
#[derive(Debug, Clone)]
pub struct BeltImage {
    /// The image.
    pub image: image::GrayImage,
    /// Its camera.
    pub camera: CameraIntrinsics,
    /// `T_belt_cam`.
    pub t_belt_cam: Pose,
}

impl Source {
    /// The next scan.
    ///
    /// # Errors
    /// [`CellError::Source`]: no scan in the folder, an unreadable file, a simulator failure.
    pub fn capture(&self) -> Result<DepthScan> {
        match self {
            Source::Belt(_) | Source::BeltFolder(..) => {
                Err(CellError::source_msg("the source is a belt camera, not a depth camera"))
            }
            Source::Folder(f) => f.capture(),
            Source::Sim(world) => {
                let mut w = world.lock().map_err(|_| CellError::source_msg("the simulated bin was poisoned"))?;
                let scene = w.capture().map_err(|e| CellError::source_msg(format!("the simulated bin: {e}")))?;
                let t_cam_bin = w.t_world_cam().inverse();
                Ok(DepthScan {
                    name: format!("sim look (seed {})", scene.truth.seed),
                    depth: scene.frame.depth,
                    camera: scene.camera,
                    bin: Some(scene.truth.bin.calibrated(t_cam_bin, BIN_MARGIN)),
                })
            }
        }
    }

    /// The next belt image.
    ///
    /// # Errors
    /// [`CellError::Source`]: a depth source, an empty belt, an unreadable file.
    pub fn capture_belt(&self) -> Result<BeltImage> {
        match self {
            Source::BeltFolder(f, distance) => f.capture_belt(*distance),
            Source::Belt(world) => {
                let mut w = world.lock().map_err(|_| CellError::source_msg("the simulated belt was poisoned"))?;
                Ok(BeltImage { image: w.capture()?, camera: w.camera(), t_belt_cam: w.t_belt_cam() })
            }
            Source::Folder(_) | Source::Sim(_) => {
                Err(CellError::source_msg("the source is a depth camera, not a belt camera"))
            }
        }
    }
}

/// A simulated bin of `count` copies of `part` (binpick's default bin, camera and sensor).
///
/// # Errors
/// [`CellError::Source`] when the simulator refuses the part or the count.
pub fn sim_world(part: &Mesh, count: usize, seed: u64) -> Result<BinWorld> {
    sim_bin(part, count, seed, false)
}

/// [`sim_world`], the parts dropped from a heap (`pile`: several layers, tilted, touching)
/// or spread over the floor.
///
/// # Errors
/// As [`sim_world`].
pub fn sim_bin(part: &Mesh, count: usize, seed: u64, pile: bool) -> Result<BinWorld> {
    BinWorld::new(&BinSceneOptions { pile, ..BinSceneOptions::new(part.clone(), count, seed) })
        .map_err(|e| CellError::source_msg(format!("the simulated bin: {e}")))
}

/// Scans in a folder: a capture reads the newest `*.png`, `*.tif` or `*.pcd` (by modification
/// time, then name). A depth image is read in the camera file's unit (a float TIFF in metres); a
/// PCD cloud, in the sensor's frame, is projected through the camera file's intrinsics. Writers should write under another name and rename, so that a capture never reads
/// half a file. The camera file (and the bin file, when one is configured) is read at every
/// capture, so that a recalibration is picked up as new scans are.
#[derive(Debug, Clone)]
pub struct FolderSource {
    dir: PathBuf,
    camera: PathBuf,
    bin: Option<PathBuf>,
}

impl FolderSource {
    /// A folder source, created when missing; `camera` defaults to `camera.json` in the folder.
    ///
    /// # Errors
    /// [`CellError::Config`] when the folder cannot be created.
    pub fn new(dir: &Path, camera: Option<&Path>, bin: Option<&Path>) -> Result<FolderSource> {
        if !dir.is_dir() {
            std::fs::create_dir_all(dir)
                .map_err(|e| CellError::config_from(format!("source.dir {}", dir.display()), e))?;
        }
        Ok(FolderSource {
            dir: dir.to_path_buf(),
            camera: camera.map(Path::to_path_buf).unwrap_or_else(|| dir.join("camera.json")),
            bin: bin.map(Path::to_path_buf),
        })
    }

    /// The newest scan's path.
    ///
    /// # Errors
    /// [`CellError::Source`] when there is none or the folder cannot be read.
    pub fn newest(&self) -> Result<PathBuf> {
        let entries =
            std::fs::read_dir(&self.dir).map_err(|e| CellError::source_from(self.dir.display().to_string(), e))?;
        let mut best: Option<(SystemTime, PathBuf)> = None;
        for e in entries.flatten() {
            let p = e.path();
            let ext = p.extension().and_then(|x| x.to_str()).map(str::to_ascii_lowercase).unwrap_or_default();
            if !matches!(ext.as_str(), "png" | "tif" | "tiff" | "pcd") {
                continue;
            }
            let Ok(meta) = e.metadata() else { continue };
            if !meta.is_file() {
                continue;
            }
            let t = meta.modified().unwrap_or(SystemTime::UNIX_EPOCH);
            if best.as_ref().is_none_or(|(bt, bp)| (t, &p) > (*bt, bp)) {
                best = Some((t, p));
            }
        }
        best.map(|(_, p)| p).ok_or_else(|| {
            CellError::source_msg(format!("{}: no depth image (.png, .tif) or cloud (.pcd) yet", self.dir.display()))
        })
    }

    /// Reads the newest image as a gray belt image, the camera `distance` straight above the
    /// belt, with the camera file as it is now.
    ///
    /// # Errors
    /// As [`Self::newest`]; a missing or bad camera file; an image of another size.
    pub fn capture_belt(&self, distance: Real) -> Result<BeltImage> {
        let path = self.newest()?;
        let cam =
            binpick_io::json::read_camera(&self.camera).map_err(|e| CellError::source_from("the folder's scan", e))?;
        let image = binpick_io::image::read_gray8(&path).map_err(|e| CellError::source_from("the folder's scan", e))?;
        if image.width() != cam.intrinsics.width || image.height() != cam.intrinsics.height {
            return Err(CellError::source_msg(format!(
                "{}: the image is {}x{} but the camera is {}x{}",
                path.display(),
                image.width(),
                image.height(),
                cam.intrinsics.width,
                cam.intrinsics.height
            )));
        }
        Ok(BeltImage { image, camera: cam.intrinsics, t_belt_cam: crate::piston::belt_camera_above(distance) })
    }

    /// Reads the newest scan with the camera (and bin) files as they are now.
    ///
    /// # Errors
    /// As [`Self::newest`]; a missing or bad camera or bin file; a file that is no depth image
    /// of the camera's size.
    pub fn capture(&self) -> Result<DepthScan> {
        let path = self.newest()?;
        let cam =
            binpick_io::json::read_camera(&self.camera).map_err(|e| CellError::source_from("the folder's scan", e))?;
        let unit = cam.require_depth_unit(&self.camera).map_err(|e| CellError::source_from("the folder's scan", e))?;
        let camera: CameraIntrinsics = cam.intrinsics;
        let bin = match &self.bin {
            Some(b) => Some(
                binpick_io::config::read_calibrated_bin(b)
                    .map_err(|e| CellError::source_from("the folder's scan", e))?,
            ),
            None => None,
        };
        let is_pcd = path.extension().and_then(|x| x.to_str()).is_some_and(|x| x.eq_ignore_ascii_case("pcd"));
        let depth = if is_pcd {
            // A cloud in the sensor's frame, seen through the calibrated camera.
            let cloud =
                binpick_io::pcd::read_pcd_cloud(&path).map_err(|e| CellError::source_from("the folder's scan", e))?;
            binpick_core::DepthImage::from_points(&camera, cloud.points())
        } else {
            binpick_io::depth::read_depth(&path, unit).map_err(|e| CellError::source_from("the folder's scan", e))?
        };
        if depth.width() != camera.width || depth.height() != camera.height {
            return Err(CellError::source_msg(format!(
                "{}: the image is {}x{} but the camera is {}x{}",
                path.display(),
                depth.width(),
                depth.height(),
                camera.width,
                camera.height
            )));
        }
        Ok(DepthScan {
            name: path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
            depth,
            camera,
            bin,
        })
    }
}

/// Where binpick's simulated robot stands: `T_world_base` (world = the bin frame). Its base is
/// 0.65 m from the bin's centre along the bin's −x, 0.25 m below its floor, and turned a
/// quarter turn about z: a transform that no frame mix-up survives.
pub fn sim_t_world_base() -> Pose {
    Pose::from_parts(
        binpick_core::Translation3::new(-0.65, 0.0, -0.25),
        binpick_core::UnitQuaternion::from_euler_angles(0.0, 0.0, -std::f64::consts::FRAC_PI_2),
    )
}

/// `T_base_cam` of the simulated cell (the camera above the bin, [`sim_t_world_base`]).
pub fn sim_t_base_cam(world: &BinWorld) -> Pose {
    sim_t_world_base().inverse() * world.t_world_cam()
}

/// Writes what a folder-source cell needs to know about a simulated bin into `dir`: the depth
/// camera (`camera.json`, depth unit `depth_unit_m`) and the calibrated bin (`bin.toml`).
///
/// # Errors
/// [`CellError::Output`] when the folder cannot be written.
pub fn write_sim_calibration(dir: &Path, world: &BinWorld, depth_unit_m: Real) -> Result<()> {
    let fail = |e: binpick_io::IoError| CellError::output("the simulated cell's calibration", e);
    binpick_io::json::write_camera(&dir.join("camera.json"), &world.options().camera, Some(depth_unit_m))
        .map_err(fail)?;
    let b = world.options().bin;
    let file = binpick_io::config::BinFile {
        length: b.length,
        width: b.width,
        height: b.height,
        wall_slope: b.wall_slope,
        margin: BIN_MARGIN,
        wall_thickness: b.wall_thickness,
        t_cam_bin: binpick_core::pose_to_rows(&world.t_world_cam().inverse()),
    };
    binpick_io::config::write_bin(&dir.join("bin.toml"), &file).map_err(fail)
}
