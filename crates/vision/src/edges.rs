//! Stage 1 of the detector: the edge map (Canny, with thresholds chosen from the image).
//!
//! Canny's steps are written out here — integer separable Gaussian (σ 1.4) and Sobel filters,
//! non-maximum suppression, hysteresis — so that the gradients serve both the thresholds and
//! the detector's validation, and so that the whole map of a 1024x768 image costs a few
//! milliseconds (imageproc's generic float filters took 40). What the paper leaves open is
//! the thresholds. binpick derives them from the image's
//! noise: in flat regions the magnitude of the smoothed Sobel gradient of Gaussian noise is
//! Rayleigh distributed, and most pixels of a picking image are flat, so the median gradient
//! magnitude estimates the Rayleigh scale `s = median / 1.1774`. The high threshold is `4.5 s`
//! (a noise pixel exceeds it with probability e^(−10.1) ≈ 4e-5) and the low one `2.5 s`
//! (hysteresis keeps only weak pixels connected to strong ones). A floor keeps a noiseless
//! image from making every quantisation step an edge.

use image::GrayImage;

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
#[derive(Debug, Clone, Default, PartialEq)]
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
    ///
    /// Both are separable integer filters over the 8-bit image, borders replicated: the
    /// Gaussian's 9 taps (±2.9σ) in 8.8 fixed point, each pass rounded back to 8 bits, then
    /// Sobel's [1 2 1] ⊗ [−1 0 1].
    pub fn of(image: &GrayImage) -> Self {
        let mut g = Self::default();
        g.compute(image, &mut Vec::new(), &mut Vec::new());
        g
    }

    /// [`Self::of`] into these buffers (and two scratch ones), allocating nothing once they
    /// have grown to the image's size.
    fn compute(&mut self, image: &GrayImage, tmp: &mut Vec<u16>, blurred: &mut Vec<u8>) {
        let (w, h) = (image.width() as usize, image.height() as usize);
        let src = image.as_raw();
        // Gaussian σ 1.4, 9 taps, summing to 256. Each pass sums at most 255 · 256 and fits
        // 16 bits, which baseline x86-64 (SSE2) multiplies eight at a time; each pass rounds
        // back to 8 bits.
        const K: [u16; 9] = [1, 7, 26, 57, 74, 57, 26, 7, 1];
        // Horizontal: each row padded by 4 replicated pixels a side, then a straight 9-tap sum.
        reuse(tmp, w * h);
        let mut padded = vec![0u16; w + 8];
        for y in 0..h {
            let row = &src[y * w..(y + 1) * w];
            for (p, &v) in padded[4..4 + w].iter_mut().zip(row) {
                *p = v as u16;
            }
            let (first, last) = (row[0] as u16, row[w - 1] as u16);
            padded[..4].fill(first);
            padded[w + 4..].fill(last);
            let out = &mut tmp[y * w..(y + 1) * w];
            out.fill(128);
            for (k, &c) in K.iter().enumerate() {
                for (o, &p) in out.iter_mut().zip(&padded[k..k + w]) {
                    *o += c * p;
                }
            }
            for o in out.iter_mut() {
                *o >>= 8;
            }
        }
        // Vertical: whole rows at a time.
        reuse(blurred, w * h);
        let mut acc = vec![0u16; w];
        for y in 0..h {
            acc.fill(128);
            for (k, &c) in K.iter().enumerate() {
                let r = (y + k).saturating_sub(4).min(h - 1);
                for (a, &t) in acc.iter_mut().zip(&tmp[r * w..(r + 1) * w]) {
                    *a += c * t;
                }
            }
            for (o, &a) in blurred[y * w..(y + 1) * w].iter_mut().zip(&acc) {
                *o = (a >> 8) as u8;
            }
        }
        // Sobel, separable: the vertical [1 2 1] and [−1 0 1] sums of each row, then the
        // horizontal ones, on rows padded by one replicated pixel.
        reuse(&mut self.gx, w * h);
        reuse(&mut self.gy, w * h);
        let (gx, gy) = (&mut self.gx, &mut self.gy);
        let mut smooth = vec![0i16; w + 2];
        let mut diff = vec![0i16; w + 2];
        for y in 0..h {
            let up = &blurred[y.saturating_sub(1) * w..][..w];
            let mid = &blurred[y * w..][..w];
            let down = &blurred[(y + 1).min(h - 1) * w..][..w];
            for (((s, d), (&u, &m)), &dn) in
                smooth[1..w + 1].iter_mut().zip(&mut diff[1..w + 1]).zip(up.iter().zip(mid)).zip(down)
            {
                let (u, m, dn) = (u as i16, m as i16, dn as i16);
                *s = u + 2 * m + dn;
                *d = dn - u;
            }
            (smooth[0], diff[0]) = (smooth[1], diff[1]);
            (smooth[w + 1], diff[w + 1]) = (smooth[w], diff[w]);
            let (ox, oy) = (&mut gx[y * w..(y + 1) * w], &mut gy[y * w..(y + 1) * w]);
            for ((o, &a), &b) in ox.iter_mut().zip(&smooth[2..]).zip(&smooth[..w]) {
                *o = a - b;
            }
            for (((o, &a), &b), &c) in oy.iter_mut().zip(&diff[..w]).zip(&diff[1..]).zip(&diff[2..]) {
                *o = a + 2 * b + c;
            }
        }
        self.width = image.width();
        self.height = image.height();
    }

    /// Squared gradient magnitudes, into `out`.
    fn magnitudes2(&self, out: &mut Vec<u32>) {
        out.clear();
        out.extend(self.gx.iter().zip(&self.gy).map(|(&x, &y)| {
            let (x, y) = (x as i32, y as i32);
            (x * x + y * y) as u32
        }));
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

/// Resizes a buffer to `n` zeros, keeping its allocation.
fn reuse<T: Copy + Default>(v: &mut Vec<T>, n: usize) {
    v.clear();
    v.resize(n, T::default());
}

/// The thresholds [`edge_map`] would choose for an image: `(low, high)`.
pub fn auto_thresholds(image: &GrayImage, options: &EdgeOptions) -> (f32, f32) {
    let g = Gradients::of(image);
    let mut mag = Vec::new();
    g.magnitudes2(&mut mag);
    thresholds_of(&mag, options, &mut Vec::new())
}

/// The thresholds from the median gradient magnitude, taken over every second pixel: a
/// histogram of squared magnitudes below 2¹⁶ (a median above 256 Sobel units, an image that is
/// all texture, falls back to a selection).
fn thresholds_of(mag2: &[u32], options: &EdgeOptions, hist: &mut Vec<u32>) -> (f32, f32) {
    reuse(hist, 1 << 16);
    let mut n = 0u32;
    for &m in mag2.iter().step_by(2) {
        hist[(m as usize).min((1 << 16) - 1)] += 1;
        n += 1;
    }
    let mut acc = 0;
    let mut median2 = None;
    for (v, &c) in hist.iter().enumerate().take((1 << 16) - 1) {
        acc += c;
        if acc * 2 >= n {
            median2 = Some(v as u32);
            break;
        }
    }
    let median2 = median2.unwrap_or_else(|| {
        let mut sample: Vec<u32> = mag2.iter().step_by(2).copied().collect();
        let mid = sample.len() / 2;
        *sample.select_nth_unstable(mid).1
    });
    let median = (median2 as f32).sqrt();
    let scale = (median + 0.5) / 1.1774;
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
/// # Errors
/// As [`edge_map`].
pub fn edge_map_with_gradients(
    image: &GrayImage,
    options: &EdgeOptions,
) -> Result<(GrayImage, Gradients), VisionError> {
    let mut buf = EdgeBuffers::default();
    edge_map_into(image, options, &mut buf)?;
    let edges = GrayImage::from_raw(image.width(), image.height(), std::mem::take(&mut buf.edges))
        .expect("buffer of the image's size");
    Ok((edges, buf.gradients))
}

/// Reusable buffers of [`edge_map_into`]: a camera loop that keeps them allocates nothing
/// after the first frame.
#[derive(Debug, Clone, Default)]
pub struct EdgeBuffers {
    /// The gradients of the last image.
    pub gradients: Gradients,
    /// The last edge map, row-major: 255 on edge pixels, 0 elsewhere.
    pub edges: Vec<u8>,
    /// The thresholds `(low, high)` used for the last image.
    pub thresholds: (f32, f32),
    /// The edge pixels of the last map, row-major indices in increasing order.
    pub pixels: Vec<usize>,
    tmp: Vec<u16>,
    blurred: Vec<u8>,
    mag: Vec<u32>,
    class: Vec<u8>,
    hist: Vec<u32>,
    stack: Vec<usize>,
}

/// The edge map of [`edge_map`] into reusable buffers (`buf.edges`, `buf.gradients`).
///
/// Canny's steps: Gaussian smoothing (σ 1.4) and Sobel derivatives ([`Gradients::of`]), then
/// non-maximum suppression along the gradient direction (quantised to 0°, 45°, 90°, 135°) and
/// hysteresis from pixels above the high threshold through 8-connected pixels above the low one.
///
/// # Errors
/// As [`edge_map`].
pub fn edge_map_into(image: &GrayImage, options: &EdgeOptions, buf: &mut EdgeBuffers) -> Result<(), VisionError> {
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
    buf.gradients.compute(image, &mut buf.tmp, &mut buf.blurred);
    let g = &buf.gradients;
    g.magnitudes2(&mut buf.mag);
    let mag = &buf.mag;
    let (low, high) = options.thresholds.unwrap_or_else(|| thresholds_of(mag, options, &mut buf.hist));
    buf.thresholds = (low, high);
    let (w, h) = (image.width() as usize, image.height() as usize);
    // Non-maximum suppression on squared magnitudes; 1 = weak candidate, 2 = strong.
    let (low2, high2) = ((low * low).ceil() as u32, (high * high).ceil() as u32);
    reuse(&mut buf.class, w * h);
    let class = &mut buf.class;
    // Strong pixels, the seeds of hysteresis.
    let stack = &mut buf.stack;
    stack.clear();
    let floor = low2.max(1);
    let offsets = [1, w, w + 1, w - 1];
    for y in 1..h - 1 {
        let row = &mag[y * w..(y + 1) * w];
        // Most of an image is flat: skip runs of 16 pixels below the low threshold with one
        // vectorised maximum.
        let mut x0 = 1;
        while x0 < w - 1 {
            let x1 = (x0 + 16).min(w - 1);
            if row[x0..x1].iter().fold(0, |a, &m| a.max(m)) < floor {
                x0 = x1;
                continue;
            }
            for x in x0..x1 {
                let i = y * w + x;
                let m = mag[i];
                if m < floor {
                    continue;
                }
                let (gx, gy) = (g.gx[i] as i32, g.gy[i] as i32);
                let (ax, ay) = (gx.abs(), gy.abs());
                // The neighbours across the edge, chosen without branches: horizontal,
                // vertical, or one of the diagonals (tan 22.5° in 8-bit fixed point,
                // 106/256 = 0.414).
                let not_horizontal = (ay * 256 > 106 * ax) as usize;
                let not_vertical = (ax * 256 > 106 * ay) as usize;
                let falling = ((gx > 0) != (gy > 0)) as usize;
                let off = offsets[not_horizontal * (1 + not_vertical * (1 + falling))];
                let (a, b) = (mag[i - off], mag[i + off]);
                // Ties: keep the pixel against its predecessor only, so a plateau stays one wide.
                if m > a && m >= b {
                    if m >= high2 {
                        class[i] = 2;
                        stack.push(i);
                    } else {
                        class[i] = 1;
                    }
                }
            }
            x0 = x1;
        }
    }
    // Hysteresis: from every strong pixel through 8-connected candidates.
    reuse(&mut buf.edges, w * h);
    let out = &mut buf.edges;
    for &i in stack.iter() {
        out[i] = 255;
    }
    buf.pixels.clear();
    buf.pixels.extend_from_slice(stack);
    while let Some(j) = stack.pop() {
        let (x, y) = (j % w, j / w);
        for ny in y.saturating_sub(1)..(y + 2).min(h) {
            for nx in x.saturating_sub(1)..(x + 2).min(w) {
                let k = ny * w + nx;
                if class[k] != 0 && out[k] == 0 {
                    out[k] = 255;
                    stack.push(k);
                    buf.pixels.push(k);
                }
            }
        }
    }
    buf.pixels.sort_unstable();
    Ok(())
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
