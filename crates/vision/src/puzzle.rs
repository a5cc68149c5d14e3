//! Puzzle-piece recognition by contour curvature and homographies (section 2 of the servoing
//! paper).
//!
//! 1. **Segmentation**: pixels inside an RGB box are pieces (or slots, with their own box);
//!    the automatic option takes colourful pixels (chroma above a threshold) for pieces and
//!    dark ones for slots — the paper's pieces and slots have characteristic colours.
//! 2. **Contours**: 8-connected blobs, small ones dropped as noise; each blob's outer boundary
//!    traced once around (Moore neighbour tracing), counter-clockwise on screen, smoothed with
//!    a Gaussian and resampled to a fixed number of points by arc length.
//! 3. **Matching** a piece to a slot: the curvature plots (eq. 2) of the two contours,
//!    normalised to the same length, are aligned by the cyclic shift that makes their
//!    concavities and convexities coincide best (least squared difference); the shift gives a
//!    correspondence of contour indices, four evenly spread correspondences give the
//!    homography from the piece to the slot, and the mean squared distance between the
//!    transformed piece contour and the slot contour (relative to the slot's size) scores the
//!    match.
//! 4. Each slot takes its best piece; a slot whose runner-up (another piece) scores almost as
//!    well is reported **ambiguous** (convex look-alikes), not as a confident answer.

use binpick_core::{Homography, Point2, Real};
use image::RgbImage;

/// An inclusive RGB box.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RgbBox {
    /// Smallest R, G, B.
    pub min: [u8; 3],
    /// Largest R, G, B.
    pub max: [u8; 3],
}

impl RgbBox {
    /// Whether a pixel lies in the box.
    #[inline]
    pub fn contains(&self, p: &[u8; 3]) -> bool {
        (0..3).all(|k| p[k] >= self.min[k] && p[k] <= self.max[k])
    }
}

/// How pieces and slots are told from the background.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Segmentation {
    /// Pieces in one RGB box, slots in another.
    Boxes {
        /// The pieces' colours.
        pieces: RgbBox,
        /// The slots' colours.
        slots: RgbBox,
    },
    /// Pieces: chroma (max − min channel) at least this; slots: every channel at most the
    /// second value.
    Auto(u8, u8),
}

/// Recognition settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PuzzleOptions {
    /// Segmentation.
    pub segmentation: Segmentation,
    /// Blobs smaller than this many pixels are noise.
    pub min_area: usize,
    /// Contour points after resampling.
    pub samples: usize,
    /// Gaussian smoothing of the contour, as a fraction of its length.
    pub smoothing: Real,
    /// A slot is ambiguous when its runner-up scores within this factor of the best.
    pub ambiguity: Real,
}

impl Default for PuzzleOptions {
    fn default() -> Self {
        Self { segmentation: Segmentation::Auto(60, 70), min_area: 400, samples: 256, smoothing: 0.004, ambiguity: 1.5 }
    }
}

/// A segmented blob's contour.
#[derive(Debug, Clone, PartialEq)]
pub struct Shape {
    /// Centroid of the blob, pixels.
    pub centroid: Point2,
    /// Area, pixels.
    pub area: usize,
    /// The resampled, smoothed outer contour (counter-clockwise on screen).
    pub contour: Vec<Point2>,
    /// Its curvature at each point (eq. 2), scaled by the contour's length (so it does not
    /// depend on the image scale).
    pub curvature: Vec<Real>,
}

/// The match of a slot.
#[derive(Debug, Clone, PartialEq)]
pub struct SlotMatch {
    /// Index of the slot in [`Recognition::slots`].
    pub slot: usize,
    /// Index of the best piece in [`Recognition::pieces`].
    pub piece: Option<usize>,
    /// Its score (mean squared distance over the slot's squared size; lower is better).
    pub score: Real,
    /// The runner-up's score.
    pub runner_up: Real,
    /// Whether the runner-up scores within the ambiguity factor.
    pub ambiguous: bool,
    /// The homography from the piece's image to the slot's.
    pub homography: Option<Homography>,
}

/// Everything found in an image.
#[derive(Debug, Clone, PartialEq)]
pub struct Recognition {
    /// The pieces.
    pub pieces: Vec<Shape>,
    /// The slots.
    pub slots: Vec<Shape>,
    /// One match per slot.
    pub matches: Vec<SlotMatch>,
}

/// Segments, traces and matches (see the module docs).
pub fn recognise(img: &RgbImage, o: &PuzzleOptions) -> Recognition {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let (mut piece_mask, mut slot_mask) = (vec![false; w * h], vec![false; w * h]);
    for (i, p) in img.pixels().enumerate() {
        let c = p.0;
        match o.segmentation {
            Segmentation::Boxes { pieces, slots } => {
                piece_mask[i] = pieces.contains(&c);
                slot_mask[i] = slots.contains(&c);
            }
            Segmentation::Auto(chroma, dark) => {
                let (mx, mn) = (c.iter().max().copied().unwrap_or(0), c.iter().min().copied().unwrap_or(0));
                piece_mask[i] = mx - mn >= chroma;
                slot_mask[i] = mx <= dark;
            }
        }
    }
    let pieces = shapes_of(&piece_mask, w, h, o);
    let slots = shapes_of(&slot_mask, w, h, o);
    let matches = (0..slots.len()).map(|s| match_slot(s, &slots[s], &pieces, o)).collect();
    Recognition { pieces, slots, matches }
}

fn shapes_of(mask: &[bool], w: usize, h: usize, o: &PuzzleOptions) -> Vec<Shape> {
    let mut label = vec![u32::MAX; w * h];
    let mut out = Vec::new();
    for blob in crate::blob::components(mask, w, h) {
        // The blob's first pixel in raster order (where its boundary's trace starts) tags it.
        let start = blob[0];
        let tag = start as u32;
        let (n, mut sx, mut sy) = (blob.len(), 0.0, 0.0);
        let mut touches_border = false;
        for &i in &blob {
            label[i] = tag;
            let (x, y) = (i % w, i / w);
            sx += x as Real;
            sy += y as Real;
            touches_border |= x == 0 || y == 0 || x + 1 == w || y + 1 == h;
        }
        if n < o.min_area || touches_border {
            continue;
        }
        let boundary = trace(&label, w, h, start, tag);
        if boundary.len() < 16 {
            continue;
        }
        let contour = resample(&smooth(&boundary, o.smoothing), o.samples);
        let curvature = curvature(&contour);
        out.push(Shape { centroid: Point2::new(sx / n as Real, sy / n as Real), area: n, contour, curvature });
    }
    out
}

/// Moore-neighbour tracing of the outer boundary of the blob `tag`, from its first pixel in
/// raster order (which has no blob pixel above or to its left).
fn trace(label: &[u32], w: usize, h: usize, start: usize, tag: u32) -> Vec<Point2> {
    // The eight neighbours clockwise on screen (y down), starting west.
    const DIRS: [(i64, i64); 8] = [(-1, 0), (-1, -1), (0, -1), (1, -1), (1, 0), (1, 1), (0, 1), (-1, 1)];
    let inside = |x: i64, y: i64| {
        x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h && label[y as usize * w + x as usize] == tag
    };
    let (sx, sy) = ((start % w) as i64, (start / w) as i64);
    let mut out = vec![Point2::new(sx as Real, sy as Real)];
    let (mut x, mut y) = (sx, sy);
    // Entered from the west (the pixel to the left is background).
    let mut back = 0usize;
    for _ in 0..4 * (w + h) * 4 {
        let mut moved = false;
        for k in 1..=8 {
            let d = (back + k) % 8;
            let (nx, ny) = (x + DIRS[d].0, y + DIRS[d].1);
            if inside(nx, ny) {
                // The next search starts from the neighbour before this one.
                back = (d + 4 + 1) % 8;
                x = nx;
                y = ny;
                moved = true;
                break;
            }
        }
        if !moved || (x == sx && y == sy) {
            break;
        }
        out.push(Point2::new(x as Real, y as Real));
    }
    // Clockwise on screen with y down is counter-clockwise in a y-up view; keep it as traced
    // (every contour goes the same way, which is all the matching needs).
    out
}

/// Cyclic Gaussian smoothing with σ = `fraction` of the contour's point count (at least 1).
fn smooth(p: &[Point2], fraction: Real) -> Vec<Point2> {
    let n = p.len();
    let sigma = (fraction * n as Real).max(1.0);
    let r = (3.0 * sigma).ceil() as i64;
    let k: Vec<Real> = (-r..=r).map(|i| (-(i * i) as Real / (2.0 * sigma * sigma)).exp()).collect();
    let ks: Real = k.iter().sum();
    (0..n)
        .map(|i| {
            let mut acc = binpick_core::Vector2::zeros();
            for (j, &wk) in k.iter().enumerate() {
                let idx = (i as i64 + j as i64 - r).rem_euclid(n as i64) as usize;
                acc += p[idx].coords * wk;
            }
            Point2::from(acc / ks)
        })
        .collect()
}

/// `m` points evenly spaced by arc length along the closed contour.
fn resample(p: &[Point2], m: usize) -> Vec<Point2> {
    let n = p.len();
    let mut cum = vec![0.0; n + 1];
    for i in 0..n {
        cum[i + 1] = cum[i] + (p[(i + 1) % n] - p[i]).norm();
    }
    let total = cum[n];
    let mut out = Vec::with_capacity(m);
    let mut seg = 0;
    for k in 0..m {
        let s = total * k as Real / m as Real;
        while seg + 1 < n && cum[seg + 1] < s {
            seg += 1;
        }
        let len = (cum[seg + 1] - cum[seg]).max(1e-12);
        let t = (s - cum[seg]) / len;
        out.push(p[seg] + (p[(seg + 1) % n] - p[seg]) * t);
    }
    out
}

/// Curvature (eq. 2) by central differences on the closed, evenly sampled contour, times the
/// contour's length.
fn curvature(p: &[Point2]) -> Vec<Real> {
    let n = p.len();
    let length: Real = (0..n).map(|i| (p[(i + 1) % n] - p[i]).norm()).sum();
    (0..n)
        .map(|i| {
            let (a, b, c) = (p[(i + n - 1) % n], p[i], p[(i + 1) % n]);
            let d1 = (c - a) / 2.0;
            let d2 = c - b * 2.0 + a.coords;
            let den = d1.norm_squared().powf(1.5).max(1e-12);
            (d1.x * d2.y - d2.x * d1.y) / den * length
        })
        .collect()
}

/// The best cyclic shift of `b`'s curvature against `a`'s (least squared difference).
fn best_shift(a: &[Real], b: &[Real]) -> usize {
    let n = a.len();
    (0..n)
        .min_by(|&s, &t| {
            let cost = |d: usize| -> Real { (0..n).map(|i| (a[i] - b[(i + d) % n]).powi(2)).sum() };
            cost(s).total_cmp(&cost(t))
        })
        .unwrap_or(0)
}

/// Score of `piece` against `slot`: the homography from four evenly spread correspondences
/// of the aligned contours, and the mean squared distance over the slot's squared size.
pub fn match_score(slot: &Shape, piece: &Shape) -> Option<(Real, Homography)> {
    let n = slot.contour.len();
    if piece.contour.len() != n || n < 8 {
        return None;
    }
    let d = best_shift(&slot.curvature, &piece.curvature);
    let idx: Vec<usize> = (0..4).map(|k| k * n / 4).collect();
    let src: Vec<Point2> = idx.iter().map(|&i| piece.contour[(i + d) % n]).collect();
    let dst: Vec<Point2> = idx.iter().map(|&i| slot.contour[i]).collect();
    let hmg = Homography::from_correspondences(&src, &dst).ok()?;
    let size2 = slot.area as Real;
    let mut sum = 0.0;
    for i in 0..n {
        let q = hmg.apply(&piece.contour[(i + d) % n])?;
        sum += (q - slot.contour[i]).norm_squared();
    }
    Some((sum / n as Real / size2, hmg))
}

fn match_slot(index: usize, slot: &Shape, pieces: &[Shape], o: &PuzzleOptions) -> SlotMatch {
    let mut scored: Vec<(usize, Real, Homography)> =
        pieces.iter().enumerate().filter_map(|(k, p)| match_score(slot, p).map(|(s, h)| (k, s, h))).collect();
    scored.sort_by(|a, b| a.1.total_cmp(&b.1));
    let best = scored.first();
    let runner_up = scored.get(1).map_or(Real::INFINITY, |r| r.1);
    SlotMatch {
        slot: index,
        piece: best.map(|b| b.0),
        score: best.map_or(Real::INFINITY, |b| b.1),
        runner_up,
        ambiguous: best.is_some_and(|b| runner_up <= o.ambiguity * b.1),
        homography: best.map(|b| b.2),
    }
}
