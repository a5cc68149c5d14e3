//! Stage 1 of the detector: the edge map (Canny, with thresholds chosen from the image).
//!
//! imageproc's Canny (Gaussian σ 1.4, Sobel, non-maximum suppression, hysteresis) does the
//! work; what the paper leaves open is the thresholds. binpick derives them from the image's
//! noise: in flat regions the magnitude of the smoothed Sobel gradient of Gaussian noise is
//! Rayleigh distributed, and most pixels of a picking image are flat, so the median gradient
//! magnitude estimates the Rayleigh scale `s = median / 1.1774`. The high threshold is `4.5 s`
//! (a noise pixel exceeds it with probability e^(−10.1) ≈ 4e-5) and the low one `2.5 s`
//! (hysteresis keeps only weak pixels connected to strong ones). A floor keeps a noiseless
//! image from making every quantisation step an edge.

use image::GrayImage;
use imageproc::filter::{filter_clamped, gaussian_blur_f32};
use imageproc::kernel;

use crate::error::VisionError;

/// Options of [`edge_map`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgeOptions {
    /// Hysteresis thresholds `(low, high)` in Sobel gradient units; `None` chooses them from
    /// the image's noise (module docs).
    pub thresholds: Option<(f32, f32)>,
    /// The high threshold's multiple of the noise scale (default 4.5).
    pub high_sigmas: f32,
    /// The low threshold's multiple of the noise scale (default 2.5).
    pub low_sigmas: f32,
    /// Smallest automatic high threshold, Sobel units (default 24: a step of about 3 grey
    /// levels after smoothing).
    pub min_high: f32,
}

impl Default for EdgeOptions {
    fn default() -> Self {
        Self { thresholds: None, high_sigmas: 4.5, low_sigmas: 2.5, min_high: 24.0 }
    }
}

/// The thresholds [`edge_map`] would choose for an image: `(low, high)`.
pub fn auto_thresholds(image: &GrayImage, options: &EdgeOptions) -> (f32, f32) {
    let blurred = gaussian_blur_f32(image, 1.4);
    let gx: image::ImageBuffer<image::Luma<i16>, Vec<i16>> = filter_clamped(&blurred, kernel::SOBEL_HORIZONTAL_3X3);
    let gy: image::ImageBuffer<image::Luma<i16>, Vec<i16>> = filter_clamped(&blurred, kernel::SOBEL_VERTICAL_3X3);
    // A histogram of magnitudes (Sobel on 8-bit data stays below 1443).
    let mut hist = vec![0u32; 1444];
    for (h, v) in gx.iter().zip(gy.iter()) {
        let m = (*h as f32).hypot(*v as f32) as usize;
        hist[m.min(1443)] += 1;
    }
    let total: u32 = hist.iter().sum();
    let mut acc = 0;
    let median = hist
        .iter()
        .position(|&c| {
            acc += c;
            acc * 2 >= total
        })
        .unwrap_or(0) as f32
        + 0.5;
    let scale = median / 1.1774;
    let high = (options.high_sigmas * scale).max(options.min_high);
    let low = (options.low_sigmas * scale).max(options.min_high * options.low_sigmas / options.high_sigmas);
    (low.min(high), high)
}

/// The Canny edge map: 255 on edge pixels, 0 elsewhere.
///
/// # Errors
/// [`VisionError::Degenerate`] for an image smaller than 3x3 or thresholds that are negative,
/// non-finite or with low > high.
pub fn edge_map(image: &GrayImage, options: &EdgeOptions) -> Result<GrayImage, VisionError> {
    let what = "edge map";
    if image.width() < 3 || image.height() < 3 {
        return Err(VisionError::Degenerate {
            what,
            why: format!("the image is {}x{}; edges need at least 3x3", image.width(), image.height()),
        });
    }
    let (low, high) = options.thresholds.unwrap_or_else(|| auto_thresholds(image, options));
    if !(low.is_finite() && high.is_finite() && low >= 0.0 && low <= high) {
        return Err(VisionError::Degenerate { what, why: format!("thresholds ({low}, {high}) need 0 <= low <= high") });
    }
    Ok(imageproc::edges::canny(image, low, high))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_a_step_and_ignores_flat_noise() {
        // A vertical step of 60 grey levels at x = 20, plus ±6 levels of pseudo-random noise.
        let mut state = 12345u32;
        let img = GrayImage::from_fn(40, 30, |x, _| {
            state = state.wrapping_mul(1664525).wrapping_add(1013904223);
            let noise = (state >> 24) as i32 % 13 - 6;
            image::Luma([((if x < 20 { 80 } else { 140 }) + noise) as u8])
        });
        let e = edge_map(&img, &EdgeOptions::default()).unwrap();
        let on: Vec<(u32, u32)> = e.enumerate_pixels().filter(|p| p.2[0] > 0).map(|p| (p.0, p.1)).collect();
        assert!(on.len() >= 20, "{} edge pixels", on.len());
        assert!(on.iter().all(|&(x, _)| (18..=21).contains(&x)), "{on:?}");
        // Constant and tiny images.
        assert_eq!(
            edge_map(&GrayImage::new(10, 10), &EdgeOptions::default()).unwrap().iter().filter(|p| **p > 0).count(),
            0
        );
        assert!(edge_map(&GrayImage::new(2, 10), &EdgeOptions::default()).is_err());
        assert!(edge_map(&img, &EdgeOptions { thresholds: Some((5.0, 1.0)), ..Default::default() }).is_err());
    }
}
