//! JSON files: camera calibrations, poses and ellipses, in the shapes DESIGN.md fixes.
//!
//! - camera: `{"fx", "fy", "cx", "cy", "width", "height", "depth_unit_m"?, "distortion"?:
//!   {"k1", "k2", "p1", "p2", "k3"}}` — unknown keys are rejected so that a typo is an error,
//!   not a silently ignored setting.
//! - poses: `{"poses": [{"pose": [[r00, r01, r02, tx], [...], [...], [0, 0, 0, 1]], "score",
//!   "inliers"?}]}` — 4x4 row-major, metres; the rotation must be orthonormal.
//! - ellipses: `[{"cx", "cy", "a", "b", "angle", "score"}]` — pixels and radians.

use std::path::Path;

use binpick_core::{pose_from_rows, pose_to_rows, BrownConrady, CameraIntrinsics, Ellipse, Pose};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::error::{read_bytes, IoError, Result};
use crate::write::atomic_write;

/// Parses a JSON file into `T`, with the line and column of any error.
///
/// # Errors
/// [`IoError::Format`] for an empty or non-UTF-8 file, [`IoError::Parse`] for bad JSON or a
/// shape that does not match `T`.
pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let bytes = read_bytes(path)?;
    if bytes.iter().all(|b| b.is_ascii_whitespace()) {
        return Err(IoError::format(path, "empty file"));
    }
    serde_json::from_slice(&bytes).map_err(|e| IoError::Parse {
        path: path.to_path_buf(),
        line: e.line(),
        column: Some(e.column()),
        detail: e.to_string(),
    })
}

/// Writes `value` as pretty JSON, atomically.
///
/// # Errors
/// [`IoError::Io`] when the file cannot be written; [`IoError::Format`] when the value cannot
/// be represented in JSON (a NaN, say).
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let mut text = serde_json::to_string_pretty(value).map_err(|e| IoError::format(path, e.to_string()))?;
    text.push('\n');
    atomic_write(path, |w| std::io::Write::write_all(w, text.as_bytes()).map_err(|e| IoError::io(path, e)))
}

/// The camera file as stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraJson {
    /// Focal length x, pixels.
    pub fx: f64,
    /// Focal length y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Metres per count of the 16-bit depth images this camera produces.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_unit_m: Option<f64>,
    /// Brown–Conrady distortion.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distortion: Option<DistortionJson>,
}

/// Distortion coefficients as stored (missing ones are 0).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DistortionJson {
    /// First radial coefficient.
    #[serde(default)]
    pub k1: f64,
    /// Second radial coefficient.
    #[serde(default)]
    pub k2: f64,
    /// First tangential coefficient.
    #[serde(default)]
    pub p1: f64,
    /// Second tangential coefficient.
    #[serde(default)]
    pub p2: f64,
    /// Third radial coefficient.
    #[serde(default)]
    pub k3: f64,
}

/// A validated camera calibration file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraFile {
    /// The intrinsics.
    pub intrinsics: CameraIntrinsics,
    /// Metres per depth count, if the camera is a depth sensor.
    pub depth_unit_m: Option<f64>,
}

impl CameraFile {
    /// The depth unit, or an error naming the file when it has none.
    ///
    /// # Errors
    /// [`IoError::Field`] when the file has no `depth_unit_m`.
    pub fn require_depth_unit(&self, path: &Path) -> Result<f64> {
        self.depth_unit_m
            .ok_or_else(|| IoError::field(path, "depth_unit_m", "missing", "needed to read 16-bit depth images"))
    }
}

/// Reads and validates a camera file.
///
/// # Errors
/// [`IoError::Parse`] for malformed JSON, a missing or unknown key; [`IoError::Field`] for a
/// value out of range (named with its value).
pub fn read_camera(path: &Path) -> Result<CameraFile> {
    let j: CameraJson = read_json(path)?;
    let intrinsics = CameraIntrinsics {
        fx: j.fx,
        fy: j.fy,
        cx: j.cx,
        cy: j.cy,
        width: j.width,
        height: j.height,
        distortion: j.distortion.map(|d| BrownConrady { k1: d.k1, k2: d.k2, p1: d.p1, p2: d.p2, k3: d.k3 }),
    };
    if let Err(binpick_core::CoreError::InvalidParameter { name, value, reason }) = intrinsics.validate() {
        let field = if ["k1", "k2", "p1", "p2", "k3"].contains(&name) {
            format!("distortion.{name}")
        } else {
            name.to_string()
        };
        return Err(IoError::field(path, field, value, reason));
    }
    if let Some(u) = j.depth_unit_m {
        if !(u.is_finite() && u > 0.0 && u <= 1.0) {
            return Err(IoError::field(path, "depth_unit_m", u, "must be in (0, 1] metres"));
        }
    }
    Ok(CameraFile { intrinsics: intrinsics.with_distortion(intrinsics.distortion), depth_unit_m: j.depth_unit_m })
}

/// Writes a camera file.
///
/// # Errors
/// As [`write_json`].
pub fn write_camera(path: &Path, camera: &CameraIntrinsics, depth_unit_m: Option<f64>) -> Result<()> {
    let j = CameraJson {
        fx: camera.fx,
        fy: camera.fy,
        cx: camera.cx,
        cy: camera.cy,
        width: camera.width,
        height: camera.height,
        depth_unit_m,
        distortion: camera.distortion.map(|d| DistortionJson { k1: d.k1, k2: d.k2, p1: d.p1, p2: d.p2, k3: d.k3 }),
    };
    write_json(path, &j)
}

/// One pose with its score, as in `{"poses": [...]}`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseRecord {
    /// The pose (e.g. `T_cam_part`), metres.
    pub pose: Pose,
    /// Quality in [0, 1] (higher is better).
    pub score: f64,
    /// Number of scan points that support the pose, when known.
    pub inliers: Option<usize>,
}

#[derive(Serialize, Deserialize)]
struct PoseJson {
    pose: [[f64; 4]; 4],
    #[serde(default)]
    score: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    inliers: Option<usize>,
}

#[derive(Serialize, Deserialize)]
struct PosesJson {
    poses: Vec<PoseJson>,
}

/// Reads `{"poses": [...]}`.
///
/// # Errors
/// [`IoError::Parse`] for malformed JSON or a wrong shape, [`IoError::Field`] naming the pose
/// (`poses[i].pose`) whose matrix is not a rigid transform.
pub fn read_poses(path: &Path) -> Result<Vec<PoseRecord>> {
    let j: PosesJson = read_json(path)?;
    j.poses
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let pose = pose_from_rows(&p.pose).map_err(|e| {
                IoError::field(path, format!("poses[{i}].pose"), format!("{:?}", p.pose), e.to_string())
            })?;
            if !p.score.is_finite() {
                return Err(IoError::field(path, format!("poses[{i}].score"), p.score, "must be finite"));
            }
            Ok(PoseRecord { pose, score: p.score, inliers: p.inliers })
        })
        .collect()
}

/// Writes `{"poses": [...]}`.
///
/// # Errors
/// As [`write_json`].
pub fn write_poses(path: &Path, poses: &[PoseRecord]) -> Result<()> {
    write_json(path, &poses_json(poses))
}

fn poses_json(poses: &[PoseRecord]) -> PosesJson {
    PosesJson {
        poses: poses
            .iter()
            .map(|p| PoseJson { pose: pose_to_rows(&p.pose), score: p.score, inliers: p.inliers })
            .collect(),
    }
}

/// The pose list as pretty JSON text (what [`write_poses`] writes).
///
/// # Errors
/// Never in practice (the shape always serialises); a serde error otherwise.
pub fn poses_to_string(poses: &[PoseRecord]) -> std::result::Result<String, serde_json::Error> {
    serde_json::to_string_pretty(&poses_json(poses))
}

/// One ellipse with its score, as in the ellipse list.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EllipseJson {
    /// Centre x, pixels.
    pub cx: f64,
    /// Centre y, pixels.
    pub cy: f64,
    /// Semi-major axis, pixels.
    pub a: f64,
    /// Semi-minor axis, pixels.
    pub b: f64,
    /// Angle of the major axis from +x towards +y, radians.
    pub angle: f64,
    /// Detection score in [0, 1].
    #[serde(default)]
    pub score: f64,
}

impl EllipseJson {
    /// The record of an ellipse and its score.
    pub fn new(e: &Ellipse, score: f64) -> Self {
        Self { cx: e.cx, cy: e.cy, a: e.a, b: e.b, angle: e.angle, score }
    }
}

/// Reads a list of ellipses, validated and brought to binpick's conventions.
///
/// # Errors
/// [`IoError::Parse`] for malformed JSON, [`IoError::Field`] naming the ellipse with a
/// non-finite value or a semi-axis ≤ 0.
pub fn read_ellipses(path: &Path) -> Result<Vec<(Ellipse, f64)>> {
    let list: Vec<EllipseJson> = read_json(path)?;
    list.iter()
        .enumerate()
        .map(|(i, e)| {
            let el = Ellipse::new(e.cx, e.cy, e.a, e.b, e.angle)
                .map_err(|err| IoError::field(path, format!("[{i}]"), format!("{e:?}"), err.to_string()))?;
            Ok((el, e.score))
        })
        .collect()
}

/// Writes a list of ellipses with scores.
///
/// # Errors
/// As [`write_json`].
pub fn write_ellipses(path: &Path, ellipses: &[(Ellipse, f64)]) -> Result<()> {
    let list: Vec<EllipseJson> = ellipses.iter().map(|(e, s)| EllipseJson::new(e, *s)).collect();
    write_json(path, &list)
}

/// Where the robot was at a hand-eye station.
#[derive(Debug, Clone, PartialEq)]
pub enum StationPose {
    /// `T_base_flange` as the controller reports it, metres.
    Flange(Pose),
    /// The joint values (radians, metres for prismatic joints, or degrees where the caller
    /// says so), for the caller's kinematic model to turn into the flange's pose.
    Joints(Vec<f64>),
}

/// One robot station for hand-eye calibration: where the robot was and the image taken there.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotStation {
    /// The image's file name, when the file names it (stations are then matched by name).
    pub image: Option<String>,
    /// The flange's pose or the joints.
    pub pose: StationPose,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct StationJson {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    image: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    t_base_flange: Option<[[f64; 4]; 4]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    joints: Option<Vec<f64>>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct StationsJson {
    stations: Vec<StationJson>,
}

/// Reads `{"stations": [{"image": "view_00.png", "t_base_flange": [[...4], ...]}, ...]}`
/// (4x4 row-major, metres) or with `"joints": [q1, ...]` instead of `t_base_flange`;
/// `image` is optional.
///
/// # Errors
/// [`IoError::Parse`] for malformed JSON or a wrong shape, [`IoError::Field`] naming the
/// station whose matrix is not a rigid transform, whose joints are not finite, or that gives
/// both or neither of the pose and the joints.
pub fn read_robot_stations(path: &Path) -> Result<Vec<RobotStation>> {
    let j: StationsJson = read_json(path)?;
    j.stations
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let pose = match (&s.t_base_flange, &s.joints) {
                (Some(rows), None) => StationPose::Flange(pose_from_rows(rows).map_err(|e| {
                    IoError::field(path, format!("stations[{i}].t_base_flange"), format!("{rows:?}"), e.to_string())
                })?),
                (None, Some(q)) if !q.is_empty() && q.iter().all(|v| v.is_finite()) => StationPose::Joints(q.clone()),
                (None, Some(q)) => {
                    return Err(IoError::field(
                        path,
                        format!("stations[{i}].joints"),
                        format!("{q:?}"),
                        "must be finite numbers",
                    ))
                }
                _ => {
                    return Err(IoError::field(
                        path,
                        format!("stations[{i}]"),
                        "",
                        "give either t_base_flange (4x4) or joints, not both or neither",
                    ))
                }
            };
            Ok(RobotStation { image: s.image.clone(), pose })
        })
        .collect()
}

/// Writes the stations as [`read_robot_stations`] reads them.
///
/// # Errors
/// As [`write_json`].
pub fn write_robot_stations(path: &Path, stations: &[RobotStation]) -> Result<()> {
    let j = StationsJson {
        stations: stations
            .iter()
            .map(|s| {
                let (t, q) = match &s.pose {
                    StationPose::Flange(p) => (Some(pose_to_rows(p)), None),
                    StationPose::Joints(q) => (None, Some(q.clone())),
                };
                StationJson { image: s.image.clone(), t_base_flange: t, joints: q }
            })
            .collect(),
    };
    write_json(path, &j)
}
