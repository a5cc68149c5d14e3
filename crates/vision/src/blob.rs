//! Bright parts on a darker table, as the servoing paper's camera sees them: Otsu's threshold,
//! 8-connected components, the image moments of the largest one (area, centroid, the major
//! axis the gripper closes along) and, for a four-sided part whose whole face is in view, its
//! corners.
//!
//! The threshold is Otsu's (the level that maximises the variance between the two classes of
//! the histogram) where its two classes are far apart for their spread
//! ([`BlobOptions::min_separation`]). Otsu's split fails for a part that fills a small corner of
//! the image (it splits the table's texture instead); then the level is the table's: its
//! median plus that many robust standard deviations (from the median absolute deviation), as
//! the table fills most of such a view. A view of the bare, textured table yields no part
//! rather than a patch of its texture.
//!
//! The part is the largest blob that lies whole inside the image; only when none does, the
//! largest cut by the border (the part half out of view). A bright band of the table running
//! off the image's edge can be larger than the part, but it is never whole.

use binpick_core::Real;
use image::GrayImage;

/// Settings of [`bright_blob`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlobOptions {
    /// Fewest pixels of a part. Default 30.
    pub min_area: usize,
    /// Fewest pixels for the corners to be taken. Default 200.
    pub min_corner_area: usize,
    /// Least gap between the mean levels of the two classes, in units of the darker class's
    /// standard deviation. Default 4.
    pub min_separation: Real,
    /// Fewest pixels between two corners. Default 6.
    pub min_corner_gap: Real,
}

impl Default for BlobOptions {
    fn default() -> Self {
        Self { min_area: 30, min_corner_area: 200, min_separation: 4.0, min_corner_gap: 6.0 }
    }
}

/// The part's image features.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlobFeatures {
    /// Pixels of the blob.
    pub area: Real,
    /// Centroid, pixels.
    pub centroid: (Real, Real),
    /// Direction of the major axis from the second-order central moments, radians in
    /// (−π/2, π/2].
    pub axis: Real,
    /// Whether a pixel of the blob lies within 2 pixels of the image's border.
    pub touches_border: bool,
    /// The four corners, when the blob is whole (off the border) and large enough: in the order
    /// (+major, +minor), (−, +), (−, −), (+, −) of the principal frame.
    pub corners: Option<[(Real, Real); 4]>,
}

/// Otsu's threshold of `image`: pixels above the level are the bright class. With it, the two
/// classes' means and the darker class's standard deviation. `None` for an image of one level.
pub fn otsu(image: &GrayImage) -> Option<(u8, Real, Real, Real)> {
    otsu_of(&histogram(image))
}

/// The count of pixels at each level.
fn histogram(image: &GrayImage) -> [u64; 256] {
    let mut hist = [0u64; 256];
    for p in image.as_raw() {
        hist[*p as usize] += 1;
    }
    hist
}

/// [`otsu`] on a histogram.
fn otsu_of(hist: &[u64; 256]) -> Option<(u8, Real, Real, Real)> {
    let total: u64 = hist.iter().sum();
    let sum: Real = hist.iter().enumerate().map(|(i, &c)| i as Real * c as Real).sum();
    let (mut best, mut level) = (-1.0, 0u8);
    let (mut n0, mut s0) = (0u64, 0.0);
    for (t, &c) in hist.iter().enumerate().take(255) {
        n0 += c;
        s0 += t as Real * c as Real;
        let n1 = total - n0;
        if n0 == 0 || n1 == 0 {
            continue;
        }
        let (m0, m1) = (s0 / n0 as Real, (sum - s0) / n1 as Real);
        let between = n0 as Real * n1 as Real * (m1 - m0).powi(2);
        if between > best {
            (best, level) = (between, t as u8);
        }
    }
    if best < 0.0 {
        return None;
    }
    let (mut n0, mut s0, mut q0, mut n1, mut s1) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (i, &c) in hist.iter().enumerate() {
        let (v, c) = (i as Real, c as Real);
        if i <= level as usize {
            (n0, s0, q0) = (n0 + c, s0 + v * c, q0 + v * v * c);
        } else {
            (n1, s1) = (n1 + c, s1 + v * c);
        }
    }
    let m0 = s0 / Real::max(n0, 1.0);
    let sd0 = (q0 / Real::max(n0, 1.0) - m0 * m0).max(0.0).sqrt();
    Some((level, m0, s1 / Real::max(n1, 1.0), sd0))
}

/// The level above which pixels are the part's (module docs); `None` when no level separates
/// a bright part from the table.
pub fn threshold(image: &GrayImage, o: &BlobOptions) -> Option<u8> {
    let hist = histogram(image);
    let (level, dark, bright, spread) = otsu_of(&hist)?;
    if bright - dark >= o.min_separation * spread.max(1.0) {
        return Some(level);
    }
    let quantile = |h: &[u64; 256], q: u64| {
        let mut seen = 0;
        h.iter().position(|&c| {
            seen += c;
            seen > q
        })
    };
    let n = image.as_raw().len() as u64;
    let median = quantile(&hist, n / 2)?;
    let mut deviations = [0u64; 256];
    for (v, &c) in hist.iter().enumerate() {
        deviations[v.abs_diff(median)] += c;
    }
    let mad = quantile(&deviations, n / 2)?;
    let sigma = (1.4826 * mad as Real).max(1.0);
    let level = median as Real + o.min_separation * sigma;
    (level < 255.0).then_some(level as u8)
}

/// The 8-connected components of `mask` (`w` × `h`, row-major), as lists of pixel indices.
pub fn components(mask: &[bool], w: usize, h: usize) -> Vec<Vec<usize>> {
    let mut seen = vec![false; mask.len()];
    let mut out = Vec::new();
    let mut stack = Vec::new();
    for start in 0..mask.len().min(w * h) {
        if !mask[start] || seen[start] {
            continue;
        }
        seen[start] = true;
        stack.push(start);
        let mut blob = Vec::new();
        while let Some(i) = stack.pop() {
            blob.push(i);
            let (x, y) = (i % w, i / w);
            for ny in y.saturating_sub(1)..=(y + 1).min(h - 1) {
                for nx in x.saturating_sub(1)..=(x + 1).min(w - 1) {
                    let j = ny * w + nx;
                    if mask[j] && !seen[j] {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        out.push(blob);
    }
    out
}

/// The largest bright blob of `image` and its features; `None` when the image has no bright
/// class well apart from the dark one, or its largest blob is under `min_area`.
pub fn bright_blob(image: &GrayImage, o: &BlobOptions) -> Option<BlobFeatures> {
    let (w, h) = (image.width() as usize, image.height() as usize);
    if w == 0 || h == 0 {
        return None;
    }
    let level = threshold(image, o)?;
    let mask: Vec<bool> = image.as_raw().iter().map(|&p| p > level).collect();
    // The largest whole blob; the largest cut by the border only when none is whole: a
    // bright band of the table's texture running off the image is larger than the part
    // but never whole.
    let whole =
        |b: &Vec<usize>| !b.iter().any(|&i| near_border((i % w) as Real, (i / w) as Real, w as Real, h as Real));
    let blobs: Vec<Vec<usize>> = components(&mask, w, h).into_iter().filter(|b| b.len() >= o.min_area.max(1)).collect();
    let blob = match blobs.iter().filter(|b| whole(b)).max_by_key(|b| b.len()) {
        Some(b) => b,
        None => blobs.iter().max_by_key(|b| b.len())?,
    };
    let pixels: Vec<(Real, Real)> = blob.iter().map(|&i| ((i % w) as Real, (i / w) as Real)).collect();
    Some(features(&pixels, w as Real, h as Real, o))
}

/// Whether pixel (`u`, `v`) lies within 2 pixels of the border of a `w` × `h` image.
fn near_border(u: Real, v: Real, w: Real, h: Real) -> bool {
    u < 2.0 || v < 2.0 || u > w - 3.0 || v > h - 3.0
}

/// Moments and corners of a blob's pixels in a `w` × `h` image.
pub fn features(pixels: &[(Real, Real)], w: Real, h: Real, o: &BlobOptions) -> BlobFeatures {
    let n = pixels.len().max(1) as Real;
    let (cu, cv) = pixels.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    let (cu, cv) = (cu / n, cv / n);
    let (mut mxx, mut myy, mut mxy) = (0.0, 0.0, 0.0);
    let mut touches_border = false;
    for &(u, v) in pixels {
        let (du, dv) = (u - cu, v - cv);
        mxx += du * du;
        myy += dv * dv;
        mxy += du * dv;
        touches_border |= near_border(u, v, w, h);
    }
    let (mxx, myy, mxy) = (mxx / n, myy / n, mxy / n);
    let axis = 0.5 * (2.0 * mxy).atan2(mxx - myy);
    // Corners: the extreme pixels along the four diagonals of the principal frame scaled by
    // the spreads (a rectangle's corners, also under moderate perspective).
    let corners = if touches_border || pixels.len() < o.min_corner_area {
        None
    } else {
        let (c, s) = (axis.cos(), axis.sin());
        let half = 0.5 * (mxx + myy);
        let root = (0.25 * (mxx - myy).powi(2) + mxy * mxy).sqrt();
        let (sa, sb) = ((half + root).max(1e-9).sqrt(), (half - root).max(1e-9).sqrt());
        let signs = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)];
        let mut best = [(Real::NEG_INFINITY, (0.0, 0.0)); 4];
        for &(u, v) in pixels {
            let (du, dv) = (u - cu, v - cv);
            let (a, b) = ((c * du + s * dv) / sa, (-s * du + c * dv) / sb);
            for (slot, (ka, kb)) in best.iter_mut().zip(signs) {
                let score = ka * a + kb * b;
                if score > slot.0 {
                    *slot = (score, (u, v));
                }
            }
        }
        let pts = best.map(|b| b.1);
        let distinct = (0..4).all(|i| {
            let (p, q) = (pts[i], pts[(i + 1) % 4]);
            (p.0 - q.0).hypot(p.1 - q.1) > o.min_corner_gap
        });
        distinct.then_some(pts)
    };
    BlobFeatures { area: n, centroid: (cu, cv), axis, touches_border, corners }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Luma;

    /// A `w` × `h` image of level `bg` with a rectangle of level `fg`, `a` × `b` pixels, turned
    /// by `angle` about (`cx`, `cy`); and a ±`ripple` pattern on the background.
    fn rectangle(w: u32, h: u32, (cx, cy): (Real, Real), (a, b): (Real, Real), angle: Real, ripple: Real) -> GrayImage {
        GrayImage::from_fn(w, h, |x, y| {
            let (du, dv) = (x as Real - cx, y as Real - cy);
            let (p, q) = (angle.cos() * du + angle.sin() * dv, -angle.sin() * du + angle.cos() * dv);
            let inside = p.abs() <= a / 2.0 && q.abs() <= b / 2.0;
            let bg = 80.0 + ripple * ((x as Real * 0.37).sin() + (y as Real * 0.23).cos());
            Luma([if inside { 200 } else { bg.round() as u8 }])
        })
    }

    #[test]
    fn a_turned_rectangle_gives_its_centroid_axis_and_corners() {
        let angle: Real = 0.4;
        let img = rectangle(320, 240, (150.0, 110.0), (90.0, 40.0), angle, 10.0);
        let f = bright_blob(&img, &BlobOptions::default()).unwrap();
        assert!((f.area - 3600.0).abs() < 150.0, "{}", f.area);
        assert!((f.centroid.0 - 150.0).abs() < 0.5 && (f.centroid.1 - 110.0).abs() < 0.5, "{:?}", f.centroid);
        assert!((f.axis - angle).abs() < 0.01, "{}", f.axis);
        let corners = f.corners.unwrap();
        let (c, s) = (angle.cos(), angle.sin());
        for (k, (ka, kb)) in [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)].into_iter().enumerate() {
            let (p, q) = (ka * 45.0, kb * 20.0);
            let want = (150.0 + c * p - s * q, 110.0 + s * p + c * q);
            let got = corners[k];
            assert!((got.0 - want.0).hypot(got.1 - want.1) < 2.0, "corner {k}: {got:?} against {want:?}");
        }
    }

    #[test]
    fn a_bare_textured_table_has_no_part_and_a_cut_part_no_corners() {
        // The background's ripple alone: Otsu splits it, but its classes are not apart.
        let bare = rectangle(320, 240, (-500.0, -500.0), (10.0, 10.0), 0.0, 25.0);
        assert_eq!(bright_blob(&bare, &BlobOptions::default()), None);
        let flat = GrayImage::from_pixel(64, 48, Luma([90]));
        assert_eq!(bright_blob(&flat, &BlobOptions::default()), None);
        // A small part at the edge of a textured view: Otsu's split takes the texture (its
        // classes are not apart), the table's own level finds the part.
        let small = rectangle(320, 240, (20.0, 30.0), (16.0, 10.0), 0.0, 20.0);
        let (_, dark, bright, spread) = otsu(&small).unwrap();
        assert!(bright - dark < 4.0 * spread, "Otsu alone would do: {dark} {bright} {spread}");
        let f = bright_blob(&small, &BlobOptions::default()).unwrap();
        assert!((f.area - 160.0).abs() < 30.0 && (f.centroid.0 - 20.0).abs() < 1.0, "{f:?}");
        // Half off the image: moments, but no corners.
        let cut = rectangle(320, 240, (10.0, 120.0), (80.0, 40.0), 0.0, 10.0);
        let f = bright_blob(&cut, &BlobOptions::default()).unwrap();
        assert!(f.touches_border && f.corners.is_none());
    }

    #[test]
    fn a_bright_band_off_the_edge_does_not_hide_the_part() {
        // A band of the table's texture along the right edge, brighter than the threshold and
        // nine times the part's size (as in the first frame of servo seed 1027).
        let mut img = rectangle(320, 240, (60.0, 90.0), (40.0, 20.0), 0.5, 4.0);
        for (x, _, p) in img.enumerate_pixels_mut() {
            if x >= 290 {
                p.0[0] = 150;
            }
        }
        let f = bright_blob(&img, &BlobOptions::default()).unwrap();
        assert!((f.centroid.0 - 60.0).abs() < 1.0 && (f.centroid.1 - 90.0).abs() < 1.0, "{f:?}");
        assert!(!f.touches_border && f.corners.is_some());
    }

    #[test]
    fn otsu_splits_two_levels_between_them() {
        let img = GrayImage::from_fn(100, 10, |x, _| Luma([if x < 30 { 50 } else { 180 }]));
        let (level, dark, bright, spread) = otsu(&img).unwrap();
        assert!((50..180).contains(&level));
        assert_eq!((dark, bright, spread), (50.0, 180.0, 0.0));
        assert_eq!(components(&img.as_raw().iter().map(|&p| p > level).collect::<Vec<_>>(), 100, 10).len(), 1);
    }
}
