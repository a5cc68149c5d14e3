//! TOML configuration files deserialised into options structs.

use std::path::Path;

use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::error::{read_bytes, IoError, Result};
use crate::write::atomic_write;

/// Parses a TOML file into `T`, with the line and column of any error.
///
/// # Errors
/// [`IoError::Format`] for a non-UTF-8 file, [`IoError::Parse`] for bad TOML or a shape that
/// does not match `T` (unknown keys included, when `T` denies them).
pub fn read_toml<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let bytes = read_bytes(path)?;
    let text = String::from_utf8(bytes).map_err(|_| IoError::format(path, "not a TOML file (not UTF-8 text)"))?;
    toml::from_str(&text).map_err(|e| {
        let (line, column) = e.span().map_or((1, None), |s| {
            let before = &text[..s.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
            (line, Some(col))
        });
        IoError::Parse { path: path.to_path_buf(), line, column, detail: e.message().to_string() }
    })
}

/// `value` as TOML text (what [`write_toml`] writes).
///
/// # Errors
/// [`IoError::Format`] when the value has no TOML form (`path` names it in the message).
pub fn to_toml<T: Serialize>(path: &Path, value: &T) -> Result<String> {
    toml::to_string_pretty(value).map_err(|e| IoError::format(path, e.to_string()))
}

/// Writes `value` as TOML, atomically.
///
/// # Errors
/// [`IoError::Format`] when the value has no TOML form, [`IoError::Io`].
pub fn write_toml<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let text = to_toml(path, value)?;
    atomic_write(path, |w| std::io::Write::write_all(w, text.as_bytes()).map_err(|e| IoError::io(path, e)))
}

/// A calibrated bin, `bin.toml`: its inner dimensions (metres), the outward slope of its
/// walls (radians), how close to floor and walls a point counts as bin (metres), the walls'
/// thickness (metres), and its pose
/// in the camera frame (`T_cam_bin`, 4x4 row-major; the bin frame has its origin at the
/// centre of the floor's top face and +z up).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BinFile {
    /// Inner length of the floor (bin x), metres.
    pub length: f64,
    /// Inner width of the floor (bin y), metres.
    pub width: f64,
    /// Wall height, metres.
    pub height: f64,
    /// Outward slope of the walls from vertical, radians.
    #[serde(default)]
    pub wall_slope: f64,
    /// Points this close to the floor or a wall are bin, metres.
    #[serde(default = "default_bin_margin")]
    pub margin: f64,
    /// Thickness of the walls and floor, metres (for collision checks).
    #[serde(default = "default_wall_thickness")]
    pub wall_thickness: f64,
    /// `T_cam_bin`, 4x4 row-major.
    pub t_cam_bin: [[f64; 4]; 4],
}

fn default_bin_margin() -> f64 {
    binpick_core::bin::BIN_MARGIN
}

fn default_wall_thickness() -> f64 {
    binpick_core::bin::WALL_THICKNESS
}

/// Reads `bin.toml` and its pose.
///
/// # Errors
/// As [`read_toml`], and [`IoError::Field`] naming a size that is not a positive finite
/// number, a margin that is negative or over half the width, a slope outside [0, 1.2) rad,
/// a wall thickness outside (0, 0.5) m, or a `t_cam_bin` that is not a rigid transform
/// ([`binpick_core::CalibratedBin::validate`]).
pub fn read_bin(path: &Path) -> Result<(BinFile, binpick_core::Pose)> {
    let b: BinFile = read_toml(path)?;
    let pose = binpick_core::pose_from_rows(&b.t_cam_bin)
        .map_err(|e| IoError::field(path, "t_cam_bin", format!("{:?}", b.t_cam_bin), e.to_string()))?;
    calibrated(&b, pose).validate().map_err(|e| match e {
        binpick_core::CoreError::InvalidParameter { name, value, reason } => IoError::field(path, name, value, reason),
        other => IoError::field(path, "t_cam_bin", format!("{:?}", b.t_cam_bin), other.to_string()),
    })?;
    Ok((b, pose))
}

/// Reads `bin.toml` as the calibrated bin.
///
/// # Errors
/// As [`read_bin`].
pub fn read_calibrated_bin(path: &Path) -> Result<binpick_core::CalibratedBin> {
    let (b, t_cam_bin) = read_bin(path)?;
    Ok(calibrated(&b, t_cam_bin))
}

fn calibrated(b: &BinFile, t_cam_bin: binpick_core::Pose) -> binpick_core::CalibratedBin {
    binpick_core::CalibratedBin {
        length: b.length,
        width: b.width,
        height: b.height,
        wall_thickness: b.wall_thickness,
        wall_slope: b.wall_slope,
        margin: b.margin,
        t_cam_bin,
    }
}

/// Writes `bin.toml` (with the pose as four rows of four, one row per line), atomically.
///
/// # Errors
/// [`IoError::Io`].
pub fn write_bin(path: &Path, bin: &BinFile) -> Result<()> {
    use std::fmt::Write as _;
    let mut t = String::new();
    let _ = writeln!(t, "# A calibrated bin: inner sizes (m), wall slope (rad), margin (m), T_cam_bin (4x4 rows).");
    let _ = writeln!(t, "length = {:?}", bin.length);
    let _ = writeln!(t, "width = {:?}", bin.width);
    let _ = writeln!(t, "height = {:?}", bin.height);
    let _ = writeln!(t, "wall_slope = {:?}", bin.wall_slope);
    let _ = writeln!(t, "margin = {:?}", bin.margin);
    let _ = writeln!(t, "wall_thickness = {:?}", bin.wall_thickness);
    let _ = writeln!(t, "t_cam_bin = [");
    for row in &bin.t_cam_bin {
        let _ = writeln!(t, "    [{:?}, {:?}, {:?}, {:?}],", row[0], row[1], row[2], row[3]);
    }
    let _ = writeln!(t, "]");
    atomic_write(path, |w| std::io::Write::write_all(w, t.as_bytes()).map_err(|e| IoError::io(path, e)))
}
