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

/// Options of [`edge_map`] (the cell's `[detect.edges]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EdgeOptions {
    /// Hysteresis thresholds `(low, high)` in Sobel gradient units; `None` chooses them from
    /// the image's noise (module docs; default `None`).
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

/// σ of the Gaussian that smooths the image before its gradient is taken, pixels (the 9 taps
/// of [`Gradients::of`] approximate it).
pub const SMOOTHING_SIGMA: f64 = 1.4;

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
        g.compute(image, &mut Vec::new(), &mut Vec::new(), &mut Vec::new());
        g
    }

    /// [`Self::of`] into these buffers (and two scratch ones), with the squared magnitudes
    /// into `mag2`, allocating nothing once they have grown to the image's size.
    fn compute(&mut self, image: &GrayImage, tmp: &mut Vec<u16>, blurred: &mut Vec<u8>, mag2: &mut Vec<u32>) {
        let (w, h) = (image.width() as usize, image.height() as usize);
        self.width = image.width();
        self.height = image.height();
        if w == 0 || h == 0 {
            // No pixels, no gradients.
            self.gx.clear();
            self.gy.clear();
            mag2.clear();
            return;
        }
        let src = image.as_raw();
        // Gaussian σ 1.4, 9 taps, summing to 256. Each pass sums at most 255 · 256 and fits
        // 16 bits, which baseline x86-64 (SSE2) multiplies eight at a time; each pass rounds
        // back to 8 bits.
        const K: [u16; 9] = [1, 7, 26, 57, 74, 57, 26, 7, 1];
        // Horizontal: each row padded by 4 replicated pixels a side, then a straight 9-tap sum.
        fit(tmp, w * h);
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
            // The kernel is symmetric: one multiply per pair of taps.
            for (o, &p) in out.iter_mut().zip(&padded[4..4 + w]) {
                *o = 128 + K[4] * p;
            }
            for (k, &c) in K[..4].iter().enumerate() {
                let (near, far) = (&padded[k..k + w], &padded[8 - k..8 - k + w]);
                for ((o, &p), &q) in out.iter_mut().zip(near).zip(far) {
                    *o += c * (p + q);
                }
            }
            for o in out.iter_mut() {
                *o >>= 8;
            }
        }
        // Vertical: whole rows at a time.
        fit(blurred, w * h);
        let mut acc = vec![0u16; w];
        let row = |r: usize| &tmp[r.saturating_sub(4).min(h - 1) * w..][..w];
        for y in 0..h {
            for (a, &t) in acc.iter_mut().zip(row(y + 4)) {
                *a = 128 + K[4] * t;
            }
            for (k, &c) in K[..4].iter().enumerate() {
                for ((a, &p), &q) in acc.iter_mut().zip(row(y + k)).zip(row(y + 8 - k)) {
                    *a += c * (p + q);
                }
            }
            for (o, &a) in blurred[y * w..(y + 1) * w].iter_mut().zip(&acc) {
                *o = (a >> 8) as u8;
            }
        }
        // Sobel, separable: the vertical [1 2 1] and [−1 0 1] sums of each row, then the
        // horizontal ones, on rows padded by one replicated pixel.
        fit(&mut self.gx, w * h);
        fit(&mut self.gy, w * h);
        fit(mag2, w * h);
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
            for ((m, &x), &y) in mag2[y * w..(y + 1) * w].iter_mut().zip(ox.iter()).zip(oy.iter()) {
                let (x, y) = (x as i32, y as i32);
                *m = (x * x + y * y) as u32;
            }
        }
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

/// Resizes a buffer to `n` elements for a pass that overwrites every one (no zeroing).
fn fit<T: Copy + Default>(v: &mut Vec<T>, n: usize) {
    v.resize(n, T::default());
}

/// Resizes a buffer to `n` zeros, keeping its allocation.
fn reuse<T: Copy + Default>(v: &mut Vec<T>, n: usize) {
    v.clear();
    v.resize(n, T::default());
}

/// The thresholds [`edge_map`] would choose for an image: `(low, high)`.
pub fn auto_thresholds(image: &GrayImage, options: &EdgeOptions) -> (f32, f32) {
    let mut mag = Vec::new();
    Gradients::default().compute(image, &mut Vec::new(), &mut Vec::new(), &mut mag);
    thresholds_of(&mag, options, &mut Vec::new())
}

/// Bins of the histogram of squared magnitudes that finds their median: 16 KB, which stays
/// in the L1 cache while the image streams past.
const HIST_BINS: usize = 1 << 12;

/// The thresholds from the median gradient magnitude, taken over every second pixel: a
/// histogram of squared magnitudes below 2¹² (a median above 64 Sobel units, an image that is
/// all texture, falls back to a selection).
fn thresholds_of(mag2: &[u32], options: &EdgeOptions, hist: &mut Vec<u32>) -> (f32, f32) {
    reuse(hist, HIST_BINS);
    let mut n = 0u32;
    for &m in mag2.iter().step_by(2) {
        hist[(m as usize).min(HIST_BINS - 1)] += 1;
        n += 1;
    }
    let mut acc = 0;
    let mut median2 = None;
    for (v, &c) in hist.iter().enumerate().take(HIST_BINS - 1) {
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
    sort_tmp: Vec<usize>,
}

/// The edge map of [`edge_map`] into reusable buffers (`buf.edges`, `buf.gradients`).
///
/// Canny's steps: Gaussian smoothing (σ 1.4) and Sobel derivatives ([`Gradients::of`]), then
/// non-maximum suppression along the gradient direction (quantised to 0°, 45°, 90°, 135°) and
/// hysteresis from pixels above the high threshold through 8-connected pixels above the low one.
/// Suppression is decided only where hysteresis asks (the strong pixels and the neighbours of
/// edge pixels): the same map as suppressing everywhere first, for a fraction of the work.
///
/// # Errors
/// As [`edge_map`].
pub fn edge_map_into(image: &GrayImage, options: &EdgeOptions, buf: &mut EdgeBuffers) -> Result<(), VisionError> {
    check_edge_input(image, options)?;
    buf.gradients.compute(image, &mut buf.tmp, &mut buf.blurred, &mut buf.mag);
    let g = &buf.gradients;
    let mag = &buf.mag;
    let (low, high) = options.thresholds.unwrap_or_else(|| thresholds_of(mag, options, &mut buf.hist));
    buf.thresholds = (low, high);
    let (w, h) = (image.width() as usize, image.height() as usize);
    // Hysteresis first, suppression on demand: non-maximum suppression is decided only for
    // the strong pixels (the seeds) and for the neighbours that the growth from them reaches,
    // not for every pixel above the low threshold (in a noisy image a tenth of all pixels).
    // The edges are the same: suppressed pixels above the low threshold, 8-connected to a
    // suppressed pixel above the high one. `class`: 0 undecided, 1 not an edge, 2 edge.
    let (low2, high2) = ((low * low).ceil() as u32, (high * high).ceil() as u32);
    let floor = low2.max(1);
    let seed_floor = high2.max(floor);
    reuse(&mut buf.class, w * h);
    reuse(&mut buf.edges, w * h);
    let (class, out, stack, pixels) = (&mut buf.class, &mut buf.edges, &mut buf.stack, &mut buf.pixels);
    stack.clear();
    pixels.clear();
    // Across-edge neighbour offset by (not horizontal, not vertical, falling): horizontal,
    // vertical, or one of the diagonals (both bits clear cannot happen above the floor).
    let offsets = [1, w, 1, w + 1, 1, w, 1, w - 1];
    // Whether interior pixel i is a maximum along its gradient ([`direction`]). Ties: a pixel
    // wins against its predecessor only, so a plateau stays one wide.
    let maximum = |i: usize| {
        let m = mag[i];
        let (not_horizontal, not_vertical, falling) = direction(g.gx[i], g.gy[i]);
        let off = offsets[not_horizontal as usize | (not_vertical as usize) << 1 | (falling as usize) << 2];
        // m > a and m >= b as one sign test: noise makes a branch on either unpredictable.
        let (m, a, b) = (m as i64, mag[i - off] as i64, mag[i + off] as i64);
        ((m - a - 1) | (m - b)) >= 0
    };
    let mut accept = |i: usize, class: &mut [u8], stack: &mut Vec<usize>| {
        class[i] = 2;
        out[i] = 255;
        stack.push(i);
        pixels.push(i);
    };
    // Seeds: runs of 16 pixels below the high threshold are skipped with one vectorised
    // test.
    for y in 1..h - 1 {
        let row = &mag[y * w..(y + 1) * w];
        let mut x0 = 1;
        while x0 < w - 1 {
            let x1 = (x0 + RUN).min(w - 1);
            if !row[x0..x1].iter().fold(false, |a, &m| a | (m >= seed_floor)) {
                x0 = x1;
                continue;
            }
            if x1 - x0 == RUN {
                // A whole run: every pixel's suppression at once, without branches (the strong
                // pixels of a blurred rim come in bands where a branch is a coin toss).
                let i0 = y * w + x0;
                let rows = [&mag[i0 - w - 1..][..RUN + 2], &mag[i0 - 1..][..RUN + 2], &mag[i0 + w - 1..][..RUN + 2]];
                let (c, mut seeds) = suppress_run(rows, &g.gx[i0..i0 + RUN], &g.gy[i0..i0 + RUN], seed_floor);
                class[i0..i0 + RUN].copy_from_slice(&c);
                while seeds != 0 {
                    let i = i0 + seeds.trailing_zeros() as usize;
                    seeds &= seeds - 1;
                    accept(i, class, stack);
                }
            } else {
                for (x, &m) in (x0..x1).zip(&row[x0..x1]) {
                    if m < seed_floor {
                        continue;
                    }
                    let i = y * w + x;
                    if maximum(i) {
                        accept(i, class, stack);
                    } else {
                        class[i] = 1;
                    }
                }
            }
            x0 = x1;
        }
    }
    // Growth through 8-connected interior pixels above the low threshold that are maxima.
    // Every pixel grown from is interior, so its eight neighbours are fixed offsets; the
    // border, never an edge, is decided beforehand.
    for x in 0..w {
        (class[x], class[(h - 1) * w + x]) = (1, 1);
    }
    for y in 0..h {
        (class[y * w], class[y * w + w - 1]) = (1, 1);
    }
    let ring = [w + 1, w, w - 1, 1];
    while let Some(j) = stack.pop() {
        for k in ring.iter().flat_map(|&o| [j - o, j + o]) {
            if class[k] != 0 {
                continue;
            }
            if mag[k] >= floor && maximum(k) {
                accept(k, class, stack);
            } else {
                class[k] = 1;
            }
        }
    }
    crate::sort_indices(&mut buf.pixels, &mut buf.sort_tmp, w * h);
    Ok(())
}

/// An image of at least 3x3 pixels and thresholds, when given, with 0 <= low <= high.
fn check_edge_input(image: &GrayImage, options: &EdgeOptions) -> Result<(), VisionError> {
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
    Ok(())
}

/// The gradient's direction quantised to 0°, 45°, 90° or 135°, as `(not horizontal, not
/// vertical, falling)`: the across-edge neighbours are horizontal unless the first, vertical
/// unless the second, else the diagonal the third picks (tan 22.5° in 8-bit fixed point,
/// 106/256 = 0.414).
#[inline]
fn direction(gx: i16, gy: i16) -> (bool, bool, bool) {
    let (x, y) = (gx as i32, gy as i32);
    let (ax, ay) = (x.abs(), y.abs());
    (ay * 256 > 106 * ax, ax * 256 > 106 * ay, (x > 0) != (y > 0))
}

/// Pixels of a row that the seed search takes at once.
const RUN: usize = 16;

/// Non-maximum suppression of a run of [`RUN`] interior pixels, branch-free so that it
/// vectorises: `rows` are the squared magnitudes of the rows above, of and below the run, each
/// from one pixel before it to one after; `gx`, `gy` the run's gradients. Returns each
/// pixel's class (0 below `seed_floor`, 1 suppressed, 2 a seed) and a bit mask of the seeds.
/// The same tests as [`edge_map_into`]'s one-pixel suppression, for all four directions, with
/// the one the gradient picks kept.
#[inline]
fn suppress_run(rows: [&[u32]; 3], gx: &[i16], gy: &[i16], seed_floor: u32) -> ([u8; RUN], u32) {
    let [up, mid, down] = rows;
    let (up, mid, down): (&[u32; RUN + 2], &[u32; RUN + 2], &[u32; RUN + 2]) =
        (up.try_into().expect("run"), mid.try_into().expect("run"), down.try_into().expect("run"));
    let (gx, gy): (&[i16; RUN], &[i16; RUN]) = (gx.try_into().expect("run"), gy.try_into().expect("run"));
    let mut class = [0u8; RUN];
    for k in 0..RUN {
        let m = mid[k + 1];
        // m > a and m >= b, across the edge in each direction.
        let across = |a: u32, b: u32| (m > a) & (m >= b);
        let horizontal = across(mid[k], mid[k + 2]);
        let vertical = across(up[k + 1], down[k + 1]);
        let rising = across(up[k], down[k + 2]);
        let falling_diag = across(up[k + 2], down[k]);
        let (not_horizontal, not_vertical, falling) = direction(gx[k], gy[k]);
        let keep = (!not_horizontal & horizontal)
            | (not_horizontal & !not_vertical & vertical)
            | (not_horizontal & not_vertical & !falling & rising)
            | (not_horizontal & not_vertical & falling & falling_diag);
        class[k] = (m >= seed_floor) as u8 * (1 + keep as u8);
    }
    let mut seeds = 0u32;
    for (k, &c) in class.iter().enumerate() {
        seeds |= ((c == 2) as u32) << k;
    }
    (class, seeds)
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

    /// Canny as textbooks write it: suppression at every pixel, then hysteresis.
    fn reference_canny(image: &GrayImage, low: f32, high: f32) -> Vec<u8> {
        let g = Gradients::of(image);
        let (w, h) = (image.width() as usize, image.height() as usize);
        let m2 = |i: usize| magnitude2_ref(g.gx[i], g.gy[i]);
        let (low2, high2) = ((low * low).ceil() as u32, (high * high).ceil() as u32);
        let mut class = vec![0u8; w * h];
        for y in 1..h - 1 {
            for x in 1..w - 1 {
                let i = y * w + x;
                let m = m2(i);
                if m < low2.max(1) {
                    continue;
                }
                let angle = (g.gy[i] as f64).atan2(g.gx[i] as f64).to_degrees().rem_euclid(180.0);
                let off = if !(22.5..157.5).contains(&angle) {
                    1
                } else if (67.5..112.5).contains(&angle) {
                    w
                } else if angle < 90.0 {
                    w + 1
                } else {
                    w - 1
                };
                if m > m2(i - off) && m >= m2(i + off) {
                    class[i] = if m >= high2 { 2 } else { 1 };
                }
            }
        }
        let mut out = vec![0u8; w * h];
        let mut stack: Vec<usize> = (0..w * h).filter(|&i| class[i] == 2).collect();
        for &i in &stack {
            out[i] = 255;
        }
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
        out
    }

    fn magnitude2_ref(x: i16, y: i16) -> u32 {
        (x as i32 * x as i32 + y as i32 * y as i32) as u32
    }

    #[test]
    fn gradients_of_empty_and_single_pixel_images() {
        for (w, h) in [(0, 0), (0, 5), (5, 0)] {
            let g = Gradients::of(&GrayImage::new(w, h));
            assert!(g.gx.is_empty() && g.gy.is_empty());
        }
        let g = Gradients::of(&GrayImage::from_pixel(1, 1, image::Luma([200])));
        assert_eq!((g.gx[0], g.gy[0]), (0, 0));
    }

    #[test]
    fn suppression_on_demand_gives_textbook_canny() {
        // Discs and a ramp under heavy noise: many weak pixels, chains of every length.
        let mut state = 7u32;
        let img = GrayImage::from_fn(203, 151, |x, y| {
            state = state.wrapping_mul(1664525).wrapping_add(1013904223);
            let noise = (state >> 24) as i32 % 41 - 20;
            let (dx, dy) = (x as f64 - 80.0, y as f64 - 70.0);
            let disc = dx.hypot(dy) < 40.0 || (x as f64 - 160.0).hypot(y as f64 - 100.0) < 25.0;
            let base = if disc { 150 } else { 90 + (x as i32) / 8 };
            image::Luma([(base + noise).clamp(0, 255) as u8])
        });
        for thresholds in [None, Some((10.0, 40.0)), Some((0.0, 0.0)), Some((30.0, 30.0))] {
            let options = EdgeOptions { thresholds, ..Default::default() };
            let (low, high) = thresholds.unwrap_or_else(|| auto_thresholds(&img, &options));
            let ours = edge_map(&img, &options).unwrap();
            let theirs = reference_canny(&img, low, high);
            assert_eq!(ours.as_raw(), &theirs, "thresholds {thresholds:?}");
        }
    }
}
