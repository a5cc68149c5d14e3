//! Stage 1 of the detector: the edge map (Canny, with thresholds chosen from the image).
//!
//! Canny's steps (Gaussian σ 1.4 and Sobel from imageproc, then non-maximum suppression and
//! hysteresis here, so that the gradients serve both the thresholds and the detector's
//! validation instead of being computed twice); what the paper leaves open is the thresholds. binpick derives them from the image's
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

/// The smoothed image's Sobel gradient, row-major, in Sobel units (8 × grey levels per pixel).
#[derive(Debug, Clone, PartialEq)]
pub struct Gradients {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Horizontal derivative (towards +x).
    pub gx: Vec<i16>,
    /// Vertical derivative (towards +y).
    pub gy: Vec<i16>,
}

impl Gradients {
    /// The Sobel gradient of an image smoothed by a Gaussian of σ 1.4 (Canny's first steps).
    pub fn of(image: &GrayImage) -> Self {
        let blurred = gaussian_blur_f32(image, 1.4);
        let gx: image::ImageBuffer<image::Luma<i16>, Vec<i16>> = filter_clamped(&blurred, kernel::SOBEL_HORIZONTAL_3X3);
        let gy: image::ImageBuffer<image::Luma<i16>, Vec<i16>> = filter_clamped(&blurred, kernel::SOBEL_VERTICAL_3X3);
        Self { width: image.width(), height: image.height(), gx: gx.into_raw(), gy: gy.into_raw() }
    }

    /// The gradient at a pixel, `(gx, gy)`; zero outside the image.
    pub fn at(&self, x: i64, y: i64) -> (f32, f32) {
        if x < 0 || y < 0 || x >= self.width as i64 || y >= self.height as i64 {
            return (0.0, 0.0);
        }
        let i = (y * self.width as i64 + x) as usize;
        (self.gx[i] as f32, self.gy[i] as f32)
    }
}

/// The thresholds [`edge_map`] would choose for an image: `(low, high)`.
pub fn auto_thresholds(image: &GrayImage, options: &EdgeOptions) -> (f32, f32) {
    thresholds_of(&Gradients::of(image), options)
}

fn thresholds_of(g: &Gradients, options: &EdgeOptions) -> (f32, f32) {
    // A histogram of magnitudes (Sobel on 8-bit data stays below 1443).
    let mut hist = vec![0u32; 1444];
    for (h, v) in g.gx.iter().zip(g.gy.iter()) {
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
    edge_map_with_gradients(image, options).map(|(e, _)| e)
}

/// [`edge_map`] and the gradients it was computed from (the detector checks that an ellipse's
/// edge pixels have gradients across it).
///
/// Canny's steps: Gaussian smoothing (σ 1.4) and Sobel derivatives (imageproc), then
/// non-maximum suppression along the gradient direction (quantised to 0°, 45°, 90°, 135°) and
/// hysteresis from pixels above the high threshold through 8-connected pixels above the low one.
///
/// # Errors
/// As [`edge_map`].
pub fn edge_map_with_gradients(
    image: &GrayImage,
    options: &EdgeOptions,
) -> Result<(GrayImage, Gradients), VisionError> {
    let what = "edge map";
    if image.width() < 3 || image.height() < 3 {
        return Err(VisionError::Degenerate {
            what,
            why: format!("the image is {}x{}; edges need at least 3x3", image.width(), image.height()),
        });
    }
    if let Some((low, high)) = options.thresholds {
        if !(low.is_finite() && high.is_finite() && low >= 0.0 && low <= high) {
            return Err(VisionError::Degenerate {
                what,
                why: format!("thresholds ({low}, {high}) need 0 <= low <= high"),
            });
        }
    }
    let g = Gradients::of(image);
    let (low, high) = options.thresholds.unwrap_or_else(|| thresholds_of(&g, options));
    let (w, h) = (image.width() as usize, image.height() as usize);
    let mag: Vec<f32> = g.gx.iter().zip(&g.gy).map(|(&x, &y)| (x as f32).hypot(y as f32)).collect();
    // Non-maximum suppression; 1 = weak candidate, 2 = strong.
    let mut class = vec![0u8; w * h];
    let tan22 = 0.414_213_57_f32;
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let i = y * w + x;
            let m = mag[i];
            if m < low || m == 0.0 {
                continue;
            }
            let (gx, gy) = (g.gx[i] as f32, g.gy[i] as f32);
            let (ax, ay) = (gx.abs(), gy.abs());
            let (a, b) = if ay <= tan22 * ax {
                (mag[i - 1], mag[i + 1])
            } else if ax <= tan22 * ay {
                (mag[i - w], mag[i + w])
            } else if (gx > 0.0) == (gy > 0.0) {
                (mag[i - w - 1], mag[i + w + 1])
            } else {
                (mag[i - w + 1], mag[i + w - 1])
            };
            // Ties: keep the pixel against its predecessor only, so a plateau stays one wide.
            if m > a && m >= b {
                class[i] = if m >= high { 2 } else { 1 };
            }
        }
    }
    // Hysteresis.
    let mut out = vec![0u8; w * h];
    let mut stack = Vec::new();
    for i in 0..w * h {
        if class[i] != 2 || out[i] != 0 {
            continue;
        }
        out[i] = 255;
        stack.push(i);
        while let Some(j) = stack.pop() {
            let (x, y) = (j % w, j / w);
            for ny in y.saturating_sub(1)..(y + 2).min(h) {
                for nx in x.saturating_sub(1)..(x + 2).min(w) {
                    let k = ny * w + nx;
                    if class[k] != 0 && out[k] == 0 {
                        out[k] = 255;
                        stack.push(k);
                    }
                }
            }
        }
    }
    let edges = GrayImage::from_raw(image.width(), image.height(), out).expect("buffer of the image's size");
    Ok((edges, g))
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
