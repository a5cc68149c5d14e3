//! 16-bit depth images (PNG or TIFF) and their unit.
//!
//! A depth file stores unsigned 16-bit integers; multiplied by the camera's `depth_unit_m`
//! they give the z of the surface in metres, and 0 means "no return". Reading refuses 8-bit
//! and colour images rather than guessing a scale; writing rounds to the nearest unit and
//! refuses depths that do not fit in 16 bits instead of clipping them.

use std::path::Path;

use ::image::{DynamicImage, ImageBuffer, Luma};
use binpick_core::DepthImage;

use crate::error::{extension, IoError, Result};
use crate::image::{read_image, write_image};

fn check_unit(path: &Path, unit_m: f64) -> Result<()> {
    if !(unit_m.is_finite() && unit_m > 0.0 && unit_m <= 1.0) {
        return Err(IoError::field(path, "depth_unit_m", unit_m, "must be in (0, 1] metres"));
    }
    Ok(())
}

/// Reads a 16-bit single-channel depth image, scaling by `unit_m` metres per count.
///
/// # Errors
/// [`IoError::Field`] for a unit outside (0, 1] m; [`IoError::Format`] for a file that is not
/// a 16-bit gray PNG/TIFF (named with what it is instead), or is truncated or corrupt.
pub fn read_depth(path: &Path, unit_m: f64) -> Result<DepthImage> {
    check_unit(path, unit_m)?;
    let (img, info) = read_image(path)?;
    let DynamicImage::ImageLuma16(buf) = img else {
        return Err(IoError::format(
            path,
            format!(
                "a depth image must be 16-bit single-channel; this is a {}-bit, {}-channel {}",
                info.bits, info.channels, info.format
            ),
        ));
    };
    let (w, h) = buf.dimensions();
    let data: Vec<f32> = buf.into_raw().into_iter().map(|d| (d as f64 * unit_m) as f32).collect();
    DepthImage::new(w, h, data).map_err(|e| IoError::format(path, e.to_string()))
}

/// Writes a depth image as 16-bit PNG or TIFF (by extension) in counts of `unit_m` metres.
///
/// # Errors
/// [`IoError::Field`] for a bad unit or a depth beyond `65535 × unit_m`;
/// [`IoError::Unsupported`] for an extension other than .png/.tif/.tiff; [`IoError::Io`].
pub fn write_depth(path: &Path, depth: &DepthImage, unit_m: f64) -> Result<()> {
    check_unit(path, unit_m)?;
    let ext = extension(path);
    if !matches!(ext.as_str(), "png" | "tif" | "tiff") {
        return Err(IoError::unsupported(path, format!("depth extension `.{ext}` (use .png or .tif)")));
    }
    let mut counts = Vec::with_capacity(depth.data().len());
    for (i, &d) in depth.data().iter().enumerate() {
        let c = (d as f64 / unit_m).round();
        if c > u16::MAX as f64 {
            let (u, v) = (i as u32 % depth.width(), i as u32 / depth.width());
            return Err(IoError::field(
                path,
                format!("depth at pixel ({u}, {v})"),
                format!("{d} m"),
                format!("exceeds the 16-bit range of {} m at a unit of {unit_m} m", u16::MAX as f64 * unit_m),
            ));
        }
        counts.push(c as u16);
    }
    let buf: ImageBuffer<Luma<u16>, Vec<u16>> = ImageBuffer::from_raw(depth.width(), depth.height(), counts)
        .ok_or_else(|| IoError::format(path, "depth buffer size mismatch"))?;
    write_image(path, &DynamicImage::ImageLuma16(buf))
}
