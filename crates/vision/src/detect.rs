//! Stages 5–6 of the detector — candidates and targets (§2.2–2.3 of the pistons paper) — and
//! the whole pipeline, [`detect_ellipses`].
//!
//! **Candidates.** Every neat curve whose direct fit is an ellipse of plausible size, that its
//! own pixels follow (RMS Sampson distance at most [`DetectOptions::max_residual`]), is
//! described by [`CurveDescriptor`]; a curve that its fit does not follow (a rim that runs on
//! smoothly into a silhouette tangent to it, without the corner or inflection that would split
//! it) is halved until its pieces fit or get too short. Curves are taken longest first as
//! seeds of groups; a seed grows by the other curves that are
//! 1. **close**: their pixels lie near the group's ellipse (mean Sampson distance at most
//!    [`DetectOptions::closeness`] px), or their fitted centres are within
//!    [`DetectOptions::centre_closeness`] of the group's semi-major axis and their sizes are
//!    similar (eqs. 1–2, [`DetectOptions::eta`]), or one of its ends lies within
//!    `max(2 closeness, 3)` px, or 25 % of the shorter curve's length, of a group member's end
//!    (the two halves of a thin ellipse, cut apart at its pointed tips; the arcs a bar leaves of
//!    a rim, whose own fits are far off);
//! 2. **consistent**: the joint direct fit of the group and the curve follows every pixel (RMS
//!    residual within [`DetectOptions::curve_residual`], and within 0.5 px of the better of the
//!    separate fits: arcs of two concentric rims fit one ellipse to a pixel or two, but much
//!    worse than each fits its own);
//! 3. **complementary**: the share of the curve's extent that the group already covers is at
//!    most [`DetectOptions::beta`] (eqs. 3–4: `1 − μ(j−i)/μ(j)`), both measured around the
//!    joint ellipse in 64 bins of its parameter (the paper's eight directions are too coarse:
//!    two arcs that meet within a 45° sector would count as repeating each other).
//!
//! The direct fit of a short arc is biased and loose (it shrinks towards the arc's chord), so
//! the paper's size and closeness tests serve as a loose prefilter and the joint fit decides.
//!
//! A group is a candidate when its curves cover more than [`DetectOptions::gamma`] of the eight
//! directions and at least [`DetectOptions::min_integrity`] of the ellipse (eq. 5); a single
//! near-complete curve is the paper's "direct" candidate, a group of one.
//!
//! **Targets.** Each candidate is refitted on every aligned edge pixel within 3 px of it (less a
//! concentric rim of the other contrast that the wide band reaches: a ring's other edge), then
//! within 1.5 px of the refit (junction pixels and short curves included: "the best matched
//! target of each edge pixel"),
//! then validated: its **support** is the fraction of its perimeter (one sample a pixel) with an
//! edge pixel within one pixel (the 3x3 neighbourhood) whose gradient runs across the ellipse
//! (within [`DetectOptions::min_alignment`] of its normal; an edge that merely passes near, a
//! bar's side or a shading contour, does not support it), its **residual** the RMS Sampson
//! distance of those pixels. Targets with support of at least [`DetectOptions::min_support`]
//! and a residual within [`DetectOptions::max_residual`] (and, if asked, a contrast of one
//! sign along at least [`DetectOptions::min_polarity`] of the support) are kept, scored
//! `support / (1 + residual²)`, moved back from a concentric rim of the other contrast a few
//! pixels away (a printed ring's other edge, which smoothing pushes it from), grown by the
//! smoothing's inward shift of a curved edge (about
//! σ²/(2R) for a disc of radius R and the gradient's σ 1.4: 0.35 px at 2.8 px, 0.05 px at
//! 20 px; without it a small dot's fit falls short of its rim) and checked against
//! [`DetectOptions::min_axis`] (until then the size test allows half a pixel), and
//! duplicates removed: a target whose centre lies within the
//! neighbouring field (the kept ellipse scaled by [`DetectOptions::field`]) of a better one and
//! overlaps it with IoU of at least [`DetectOptions::duplicate_iou`] is the same ellipse, and
//! one most of whose edge pixels (over half) better ones already claim is an arc of theirs
//! closed into a chance ellipse by an occluder's or the clutter's edges. (The paper's field
//! merges all concentric ellipses, which are one piston; the ellipse detector keeps concentric
//! rims apart and the piston stage, [`crate::pistons`], joins them.)

use std::f64::consts::FRAC_PI_2;
use std::time::{Duration, Instant};

use binpick_core::{Conic, Ellipse, Point2, Real};
use image::GrayImage;

use crate::curves::{CurveBuffers, CurveOptions};
use crate::descriptor::{similar_size, CurveDescriptor};
use crate::edges::{edge_map_into, EdgeBuffers, EdgeOptions, Gradients, SMOOTHING_SIGMA};
use crate::error::VisionError;
use crate::fit::{fit_conic_direct, fit_ellipse_direct, rms_residual};

/// Options of [`detect_ellipses`]; the defaults suit 8-bit camera images of 0.3–5 Mpx. A
/// configuration file (the cell's `[detect]`) may set any of them.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectOptions {
    /// The edge map (stage 1; `[detect.edges]`).
    pub edges: EdgeOptions,
    /// Neat curves (stages 2–3; `[detect.curves]`).
    pub curves: CurveOptions,
    /// Smallest semi-minor axis of an ellipse, pixels (default 3: calibration dots and holes
    /// far from the camera). Ellipses under [`DetectOptions::small_axis`] must pass the
    /// stricter small tests, since chance alignments of texture edges — the relief of a coin,
    /// a scratch — fit small ellipses as well as real rims do. Raise it (to 6) where nothing
    /// that small matters: specular highlights on glossy parts are small ellipses too.
    pub min_axis: Real,
    /// Largest semi-major axis, as a fraction of the image diagonal (default 0.5).
    pub max_axis_fraction: Real,
    /// Smallest ratio of semi-minor to semi-major axis (default 0.15).
    pub min_aspect: Real,
    /// Below this semi-minor axis, pixels, an ellipse is small and must pass the stricter
    /// tests below (default 6): a few pixels of texture edge fit a small ellipse by chance.
    pub small_axis: Real,
    /// Least support of a small ellipse (default 0.9).
    pub small_support: Real,
    /// Least polarity of a small ellipse (default 0.95: a dot or a hole keeps one contrast all
    /// round; chance ellipses in texture mix both).
    pub small_polarity: Real,
    /// Largest RMS Sampson distance of a small ellipse's pixels, pixels (default 1.0).
    pub small_residual: Real,
    /// Largest RMS Sampson distance of a curve's or a target's pixels to its ellipse, pixels
    /// (default 1.5: Canny's pixel-grid edges of a blurred, noisy rim scatter by about 0.5).
    pub max_residual: Real,
    /// Largest RMS Sampson distance of a curve's or a group's pixels to their joint fit, pixels
    /// (default 2.0: looser than the targets' test, since a target is refitted on the edge
    /// pixels near it, which pulls a candidate spoilt by a stray stretch of curve back).
    pub curve_residual: Real,
    /// Closeness: mean distance of a curve's pixels to a group's ellipse, pixels (default 2).
    pub closeness: Real,
    /// Closeness of two fits: distance of their centres as a fraction of the group's
    /// semi-major axis (default 0.6; partial arcs fit loosely, the joint fit decides).
    pub centre_closeness: Real,
    /// Size similarity of eqs. 1–2: every compared ratio of axes above this (default 0.6).
    pub eta: Real,
    /// Direction complementarity of eqs. 3–4: at most this share of a curve's extent may
    /// repeat the group's (default 0.34; measured in 64 bins of the ellipse's parameter).
    pub beta: Real,
    /// Group integrity of eq. 5: a candidate covers more than this many of the eight
    /// directions (default 4).
    pub gamma: usize,
    /// A candidate's curves cover at least this fraction of its ellipse (default 0.35).
    pub min_integrity: Real,
    /// A target's perimeter has edge pixels along at least this fraction (default 0.6: a rim
    /// hidden by up to 30–40 % still passes).
    pub min_support: Real,
    /// The neighbouring field: the kept ellipse's axes scaled by this (default 0.25).
    pub field: Real,
    /// Two targets overlapping by at least this IoU are one (default 0.8).
    pub duplicate_iou: Real,
    /// An edge pixel supports an ellipse only if its gradient is within acos(this) of the
    /// ellipse's normal there (default 0.85, about 32°).
    pub min_alignment: Real,
    /// Smallest [`Detection::polarity`] kept (default 0: off). A rim against a uniform
    /// background keeps one contrast all round (polarity 1); chance ellipses in texture mix
    /// both. Raise it (0.9–0.95) for parts on a plain tray; leave it off where a rim's
    /// background changes from darker to brighter than the part.
    pub min_polarity: Real,
    /// Largest image, pixels (default 100 Mpx: the detector needs about 12 bytes a pixel).
    pub max_pixels: u64,
    /// Group complementary curves into candidates (stage 5; default on). Off, every candidate
    /// is a single curve: for measuring what grouping buys (rims broken into arcs by
    /// occluders, glare or clutter).
    pub grouping: bool,
}

impl Default for DetectOptions {
    fn default() -> Self {
        Self {
            edges: EdgeOptions::default(),
            curves: CurveOptions::default(),
            min_axis: 3.0,
            small_axis: 6.0,
            small_support: 0.9,
            small_polarity: 0.95,
            small_residual: 1.0,
            max_axis_fraction: 0.5,
            min_aspect: 0.15,
            max_residual: 1.5,
            curve_residual: 2.0,
            closeness: 2.0,
            centre_closeness: 0.6,
            eta: 0.6,
            beta: 0.34,
            gamma: 4,
            min_integrity: 0.35,
            min_support: 0.6,
            field: 0.25,
            duplicate_iou: 0.8,
            min_alignment: 0.85,
            min_polarity: 0.0,
            max_pixels: 100_000_000,
            grouping: true,
        }
    }
}

impl DetectOptions {
    /// Checks every option's range.
    ///
    /// # Errors
    /// [`VisionError::InvalidOption`] naming the first bad option.
    pub fn validate(&self) -> Result<(), VisionError> {
        let unit = [
            ("max_axis_fraction", self.max_axis_fraction),
            ("min_aspect", self.min_aspect),
            ("centre_closeness", self.centre_closeness),
            ("eta", self.eta),
            ("beta", self.beta),
            ("min_integrity", self.min_integrity),
            ("min_support", self.min_support),
            ("field", self.field),
            ("duplicate_iou", self.duplicate_iou),
            ("min_alignment", self.min_alignment),
            ("min_polarity", self.min_polarity),
            ("small_support", self.small_support),
            ("small_polarity", self.small_polarity),
        ];
        for (name, v) in unit {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return Err(VisionError::InvalidOption { name, value: v, reason: "must be in [0, 1]" });
            }
        }
        for (name, v) in [
            ("min_axis", self.min_axis),
            ("small_axis", self.small_axis),
            ("small_residual", self.small_residual),
            ("max_residual", self.max_residual),
            ("curve_residual", self.curve_residual),
            ("closeness", self.closeness),
        ] {
            if !(v.is_finite() && v > 0.0 && v < 1e6) {
                return Err(VisionError::InvalidOption { name, value: v, reason: "must be finite and > 0" });
            }
        }
        if self.gamma > 7 {
            return Err(VisionError::InvalidOption {
                name: "gamma",
                value: self.gamma as Real,
                reason: "must be < 8 (there are eight directions)",
            });
        }
        Ok(())
    }
}

/// A detected ellipse.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// The ellipse, pixels.
    pub ellipse: Ellipse,
    /// `support / (1 + residual²)`, in [0, 1]; detections are sorted by it, best first.
    pub score: Real,
    /// Fraction of the perimeter with an edge pixel within one pixel.
    pub support: Real,
    /// RMS Sampson distance of the supporting edge pixels, pixels.
    pub residual: Real,
    /// Share of the supporting samples whose contrast runs the majority's way (brighter inside,
    /// or brighter outside), in [0.5, 1].
    pub polarity: Real,
    /// Number of neat curves the candidate was grouped from.
    pub curves: usize,
}

/// Wall-clock time of each stage of one [`detect_ellipses`] call.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimings {
    /// Edge map (Canny with automatic thresholds).
    pub edges: Duration,
    /// Thinning.
    pub thinning: Duration,
    /// Neat curves.
    pub curves: Duration,
    /// Direct fits and descriptors of the curves.
    pub fitting: Duration,
    /// Grouping into candidates.
    pub grouping: Duration,
    /// Refit, validation and duplicate removal.
    pub targets: Duration,
}

impl StageTimings {
    /// The sum of the stages.
    pub fn total(&self) -> Duration {
        self.edges + self.thinning + self.curves + self.fitting + self.grouping + self.targets
    }

    /// `(name, duration)` of each stage, in pipeline order.
    pub fn stages(&self) -> [(&'static str, Duration); 6] {
        [
            ("edges", self.edges),
            ("thinning", self.thinning),
            ("curves", self.curves),
            ("fitting", self.fitting),
            ("grouping", self.grouping),
            ("targets", self.targets),
        ]
    }
}

/// What [`detect_ellipses`] found, with the counts and timings of its stages.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Detections {
    /// The ellipses, best first.
    pub ellipses: Vec<Detection>,
    /// Edge pixels after thinning.
    pub edge_pixels: usize,
    /// Neat curves.
    pub curves: usize,
    /// Curves whose fit is a plausible ellipse.
    pub elliptic_curves: usize,
    /// Candidates before validation.
    pub candidates: usize,
    /// Time of each stage.
    pub timings: StageTimings,
}

/// A curve with its fit.
struct FittedCurve {
    points: Vec<Point2>,
    desc: CurveDescriptor,
    /// RMS Sampson distance of the points to the fit.
    residual: Real,
}

fn mean_distance(conic: &Conic, points: &[Point2]) -> Real {
    points.iter().map(|p| conic.sampson_distance(p)).sum::<Real>() / points.len().max(1) as Real
}

/// The thinned edge map with its gradients, as the targets stage reads them.
struct EdgeLookup<'a> {
    map: &'a CurveBuffers,
    gradients: &'a Gradients,
    min_alignment: f32,
}

impl EdgeLookup<'_> {
    fn get(&self, x: i64, y: i64) -> bool {
        self.map.is_set(x, y)
    }

    /// +1 (brighter outside) or −1 (brighter inside) for an aligned edge pixel, 0 otherwise.
    fn polarity(&self, x: i64, y: i64, normal: (f32, f32)) -> i8 {
        if !self.get(x, y) {
            return 0;
        }
        self.polarity_of_edge(x, y, normal)
    }

    /// [`Self::polarity_of_edge`] against a conic's normal at the pixel.
    fn polarity_across(&self, conic: &Conic, p: &Point2) -> i8 {
        let g = conic.gradient(p);
        self.polarity_of_edge(p.x as i64, p.y as i64, (g.x as f32, g.y as f32))
    }

    /// [`Self::polarity`] of a pixel known to be an edge pixel (one `row_pixels` listed).
    #[inline]
    fn polarity_of_edge(&self, x: i64, y: i64, normal: (f32, f32)) -> i8 {
        let (gx, gy) = self.gradients.at(x, y);
        let dot = gx * normal.0 + gy * normal.1;
        let a = self.min_alignment;
        if dot * dot >= a * a * (gx * gx + gy * gy) * (normal.0 * normal.0 + normal.1 * normal.1) {
            if dot > 0.0 {
                1
            } else {
                -1
            }
        } else {
            0
        }
    }
}

/// `n` points of an ellipse at equal steps of its parameter, by rotating (cos t, sin t) one
/// step at a time instead of calling sin and cos for each.
fn ellipse_samples(e: &Ellipse, n: usize) -> impl Iterator<Item = Point2> + '_ {
    let (ds, dc) = (std::f64::consts::TAU / n as Real).sin_cos();
    let (s, c) = e.angle.sin_cos();
    (0..n).scan((1.0, 0.0), move |(ct, st), _| {
        let (x, y) = (e.a * *ct, e.b * *st);
        let p = Point2::new(e.cx + c * x - s * y, e.cy + s * x + c * y);
        (*ct, *st) = (*ct * dc - *st * ds, *st * dc + *ct * ds);
        Some(p)
    })
}

/// The conic's gradient at a point (the ellipse's normal there), in the lookup's precision.
fn conic_normal(conic: &Conic, p: &Point2) -> (f32, f32) {
    let g = conic.gradient(p);
    (g.x as f32, g.y as f32)
}

/// Finds ellipses in a gray image: the pistons paper's hierarchical detector (module docs).
///
/// # Errors
/// [`VisionError::InvalidOption`] for an option out of range, [`VisionError::TooLarge`] for an
/// image of more than [`DetectOptions::max_pixels`]; an image smaller than 3x3 has no edges and
/// gives an empty result.
pub fn detect_ellipses(image: &GrayImage, options: &DetectOptions) -> Result<Detections, VisionError> {
    EllipseDetector::new(*options)?.detect(image)
}

/// The detector with its working buffers: a camera loop that keeps one allocates (almost)
/// nothing after the first frame.
#[derive(Debug, Clone)]
pub struct EllipseDetector {
    options: DetectOptions,
    edges: EdgeBuffers,
    map: CurveBuffers,
    /// Edge pixels that kept ellipses support (row-major), all false between calls.
    claimed: Vec<bool>,
}

impl EllipseDetector {
    /// A detector with these options.
    ///
    /// # Errors
    /// [`VisionError::InvalidOption`] for an option out of range.
    pub fn new(options: DetectOptions) -> Result<Self, VisionError> {
        options.validate()?;
        Ok(Self { options, edges: EdgeBuffers::default(), map: CurveBuffers::default(), claimed: Vec::new() })
    }

    /// The options.
    pub fn options(&self) -> &DetectOptions {
        &self.options
    }

    /// Finds ellipses in a gray image; see [`detect_ellipses`].
    ///
    /// # Errors
    /// As [`detect_ellipses`].
    pub fn detect(&mut self, image: &GrayImage) -> Result<Detections, VisionError> {
        let options = &self.options;
        let pixels = image.width() as u64 * image.height() as u64;
        if pixels > options.max_pixels {
            return Err(VisionError::TooLarge {
                width: image.width(),
                height: image.height(),
                max_pixels: options.max_pixels,
            });
        }
        let mut out = Detections::default();
        if image.width() < 3 || image.height() < 3 {
            return Ok(out);
        }
        let (w, h) = (image.width() as usize, image.height() as usize);
        let t = Instant::now();
        edge_map_into(image, &options.edges, &mut self.edges)?;
        out.timings.edges = t.elapsed();
        let t = Instant::now();
        self.map.load_pixels(&self.edges.pixels, w, h);
        self.map.thin();
        out.timings.thinning = t.elapsed();
        let t = Instant::now();
        let curves = self.map.curves(&options.curves);
        out.timings.curves = t.elapsed();
        out.curves = curves.len();
        out.edge_pixels = self.map.count();
        let lookup = EdgeLookup {
            map: &self.map,
            gradients: &self.edges.gradients,
            min_alignment: options.min_alignment as f32,
        };

        // Stage 4: fit and describe every curve.
        let t = Instant::now();
        let diag = (image.width() as Real).hypot(image.height() as Real);
        let max_axis = options.max_axis_fraction * diag;
        // Until a target is kept the size test allows half a pixel: curves run through edge
        // pixels' centres, which sit up to half a pixel inside or outside a small dot's rim (a
        // dot of 3.2 px semi-minor axis fits 2.8 on its curve's pixels). The target's refit on
        // the edge pixels near it must then meet `min_axis` itself.
        let sized = |e: &Ellipse, slack: Real| {
            e.a.is_finite() && e.b >= options.min_axis - slack && e.a <= max_axis && e.b >= options.min_aspect * e.a
        };
        let plausible = |e: &Ellipse| sized(e, PIXEL_SLACK);
        let strict = |e: &Ellipse| sized(e, 0.0);
        let mut fitted: Vec<FittedCurve> = Vec::new();
        let min_piece = options.curves.min_length.max(8);
        for points in curves {
            elliptic_pieces(&points, min_piece, options.curve_residual, &plausible, &mut fitted);
        }
        fitted.sort_by_key(|c| std::cmp::Reverse(c.points.len()));
        out.elliptic_curves = fitted.len();
        out.timings.fitting = t.elapsed();

        // Stage 5: candidates.
        let t = Instant::now();
        let candidates = group_candidates(&fitted, options, &plausible);
        out.candidates = candidates.len();
        out.timings.grouping = t.elapsed();

        // Stage 6: targets.
        let t = Instant::now();
        let mut targets: Vec<(Detection, Vec<Point2>)> = Vec::new();
        for (ellipse, n_curves) in &candidates {
            let d = refine_target(ellipse, *n_curves, &lookup, options, &plausible);
            // The size test without slack, once a band's rims are where they belong (a ring's
            // hole of 3.2 px semi-minor axis is found at 2.7 beside its outer rim).
            targets.extend(d.filter(|(d, _)| strict(&d.ellipse)));
        }
        targets.sort_by(|a, b| b.0.score.total_cmp(&a.0.score));
        let mut kept: Vec<Detection> = Vec::new();
        // Edge pixels (in the image, as `pixels_near` finds them) that kept ellipses support.
        self.claimed.resize(w * h, false);
        let mut claimed_list: Vec<usize> = Vec::new();
        for (d, pixels) in targets {
            let duplicate = kept.iter().any(|k| {
                // The field lies within its semi-major axis of the centre: most kept ellipses
                // are rejected by that before the field's own test (a sine and cosine each).
                let (e, c) = (&k.ellipse, d.ellipse.center());
                if (c.x - e.cx).hypot(c.y - e.cy) > e.a * options.field {
                    return false;
                }
                // IoU is at most the smaller area over the larger: a ring's two rims (the hole a
                // fifth to a half of the outer rim's area) need no intersection (a numerical
                // integration) to be told apart.
                let (a1, a2) = (e.area(), d.ellipse.area());
                if a1.min(a2) < options.duplicate_iou * a1.max(a2) {
                    return false;
                }
                let field = Ellipse { a: e.a * options.field, b: e.b * options.field, ..*e };
                field.contains(&c) && e.iou(&d.ellipse) >= options.duplicate_iou
            });
            // Most of its edge pixels already another's: an arc of a kept rim closed into a
            // chance ellipse by the occluder's or the clutter's edges beside it.
            let keys = pixels.iter().map(|p| p.y as usize * w + p.x as usize);
            let taken = keys.clone().filter(|&k| self.claimed[k]).count();
            if !duplicate && (taken as Real) <= CLAIMED_SHARE * pixels.len() as Real {
                for k in keys {
                    if !self.claimed[k] {
                        self.claimed[k] = true;
                        claimed_list.push(k);
                    }
                }
                kept.push(d);
            }
        }
        for k in claimed_list {
            self.claimed[k] = false;
        }
        out.ellipses = kept;
        out.timings.targets = t.elapsed();
        Ok(out)
    }
}

/// Fits a curve; one that its ellipse does not follow (a rim running on into a silhouette
/// tangent to it, two rims meeting without a corner) is halved and each half tried again, down
/// to `min_len` pixels.
fn elliptic_pieces(
    points: &[Point2],
    min_len: usize,
    max_residual: Real,
    plausible: &dyn Fn(&Ellipse) -> bool,
    out: &mut Vec<FittedCurve>,
) {
    if points.len() < min_len.max(5) {
        return;
    }
    if let Ok(conic) = fit_conic_direct(points) {
        if let Ok(ellipse) = conic.to_ellipse() {
            // The size test first: it costs nothing, the residual a pass over the points.
            if plausible(&ellipse) {
                let residual = rms_residual(&conic, points);
                if residual <= max_residual {
                    let desc = CurveDescriptor::of(&ellipse, points);
                    out.push(FittedCurve { points: points.to_vec(), desc, residual });
                    return;
                }
            }
        }
    }
    if points.len() >= 2 * min_len {
        let (first, second) = points.split_at(points.len() / 2);
        elliptic_pieces(first, min_len, max_residual, plausible, out);
        elliptic_pieces(second, min_len, max_residual, plausible, out);
    }
}

/// The 3 x 3 neighbourhood of a pixel, nearest first.
const NEAREST_FIRST: [(i64, i64); 9] = [(0, 0), (1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (-1, 1), (1, -1), (-1, -1)];

/// How far, pixels, a curve's or a candidate's fit may fall short of the smallest semi-minor
/// axis before the target's refit decides.
const PIXEL_SLACK: Real = 0.5;

/// How far two curves' ends may lie apart to be tried as one rim, as a fraction of the shorter
/// curve's length (an occluder's gap in a rim is short beside the arcs it leaves).
const END_REACH: Real = 0.25;

/// The largest share of a target's edge pixels that ellipses kept before it (better scored) may
/// already support.
const CLAIMED_SHARE: Real = 0.5;

/// How much worse (RMS, pixels) a joint fit may follow the pixels than the separate fits.
const JOINT_SLACK: Real = 0.5;

/// Stage 5: groups of complementary curves (module docs) → (ellipse, number of curves).
fn group_candidates(
    curves: &[FittedCurve],
    o: &DetectOptions,
    plausible: &dyn Fn(&Ellipse) -> bool,
) -> Vec<(Ellipse, usize)> {
    let mut used = vec![false; curves.len()];
    let mut out = Vec::new();
    // Bounding boxes of the curves, for a quick rejection.
    let boxes: Vec<[Real; 4]> = curves
        .iter()
        .map(|c| {
            c.points.iter().fold([Real::MAX, Real::MAX, Real::MIN, Real::MIN], |b, p| {
                [b[0].min(p.x), b[1].min(p.y), b[2].max(p.x), b[3].max(p.y)]
            })
        })
        .collect();
    // Curves cut apart at a corner (the tips of a thin ellipse), at a junction, or by an
    // occluder a few pixels wide end near each other: such a pair may be one ellipse even when
    // neither fit alone says so (the direct fit of a quarter of a rim is far off). Near means
    // within `max(2 closeness, 3)` px, or within END_REACH of the shorter curve's length.
    let base_reach = (2.0 * o.closeness).max(3.0);
    let reach = |a: usize, b: usize| base_reach.max(END_REACH * a.min(b) as Real);
    let ends_meet = |members: &[usize], j: usize| {
        let cj = &curves[j].points;
        let ends_j = [cj[0], cj[cj.len() - 1]];
        members.iter().any(|&m| {
            let cm = &curves[m].points;
            let r = reach(cm.len(), cj.len());
            [cm[0], cm[cm.len() - 1]].iter().any(|p| ends_j.iter().any(|q| (p - q).norm() <= r))
        })
    };
    for seed in 0..curves.len() {
        if used[seed] {
            continue;
        }
        let mut members = vec![seed];
        let mut points = curves[seed].points.clone();
        let mut ellipse = curves[seed].desc.ellipse;
        let mut conic = ellipse.to_conic();
        let mut desc = curves[seed].desc.clone();
        let mut residual = curves[seed].residual;
        let mut extents = bounding_half_extents(&ellipse);
        // The bounding boxes' margin: as far as a member's end may reach.
        let margin = |longest: usize| (o.closeness + 2.0).max(END_REACH * longest as Real);
        let mut m = margin(curves[seed].points.len());
        for j in 0..curves.len() {
            if !o.grouping {
                break;
            }
            if j == seed || used[j] {
                continue;
            }
            // The group ellipse's bounding box, with the margin, must meet the curve's.
            let (ex, ey) = extents;
            let b = &boxes[j];
            if b[2] < ellipse.cx - ex - m
                || b[0] > ellipse.cx + ex + m
                || b[3] < ellipse.cy - ey - m
                || b[1] > ellipse.cy + ey + m
            {
                continue;
            }
            let cj = &curves[j];
            // 1. Close: on the group's ellipse, or a fit with a near centre and a similar size.
            let on_ellipse = mean_distance(&conic, &cj.points) <= o.closeness;
            let near = (cj.desc.ellipse.center() - ellipse.center()).norm() <= o.centre_closeness * ellipse.a
                && similar_size(&cj.desc.ellipse, &ellipse, o.eta);
            if !(on_ellipse || near || ends_meet(&members, j)) {
                continue;
            }
            // 2. Consistent: the joint fit follows every pixel.
            let mut joined = points.clone();
            joined.extend_from_slice(&cj.points);
            let Ok(c2) = fit_conic_direct(&joined) else { continue };
            let Ok(e2) = c2.to_ellipse() else { continue };
            // The joint fit must follow the pixels nearly as well as the better separate fit
            // did: two arcs of concentric rims a few pixels apart fit one ellipse within a
            // couple of pixels, but much worse than either fits its own.
            let alone = residual.min(cj.residual);
            let joint = rms_residual(&c2, &joined);
            if !plausible(&e2) || joint > o.curve_residual || joint > alone + JOINT_SLACK {
                continue;
            }
            // 3. Complementary, in the directions of the joint ellipse.
            let dj = CurveDescriptor::of(&e2, &cj.points);
            let dg = CurveDescriptor::of(&e2, &points);
            if directions_repeated(&dj, &dg) > o.beta {
                continue;
            }
            members.push(j);
            m = m.max(margin(cj.points.len()));
            points = joined;
            ellipse = e2;
            conic = c2;
            residual = joint;
            extents = bounding_half_extents(&ellipse);
            desc = CurveDescriptor::of(&ellipse, &points);
        }
        // Eq. 5.
        if desc.effective_directions() > o.gamma && desc.integrity >= o.min_integrity {
            for &m in &members {
                used[m] = true;
            }
            out.push((ellipse, members.len()));
        }
    }
    out
}

/// Share of a curve's extent that a group already covers (the complement of eq. 3's
/// μ(j−i)/μ(j)): 0 when the curve adds only new directions. Measured in the 64 bins of the
/// ellipse's parameter rather than the paper's eight directions, so that two arcs that merely
/// meet (they share the bin where one ends and the other starts) are not taken for repeats.
fn directions_repeated(curve: &CurveDescriptor, group: &CurveDescriptor) -> Real {
    let n = curve.bins.count_ones();
    if n == 0 {
        return 1.0;
    }
    (curve.bins & group.bins).count_ones() as Real / n as Real
}

/// Half the width and height of an ellipse's axis-aligned bounding box.
fn bounding_half_extents(e: &Ellipse) -> (Real, Real) {
    let (s, c) = e.angle.sin_cos();
    ((e.a * c).hypot(e.b * s), (e.a * s).hypot(e.b * c))
}

/// Stage 6 for one candidate: refit on the edge pixels near it, validate, score.
fn refine_target(
    candidate: &Ellipse,
    curves: usize,
    edges: &EdgeLookup,
    o: &DetectOptions,
    plausible: &dyn Fn(&Ellipse) -> bool,
) -> Option<(Detection, Vec<Point2>)> {
    let mut ellipse = *candidate;
    // A wide band first lets a candidate fitted to part of its rim (the direct fit of an arc
    // shrinks towards its chord) reach the rest of it; the narrow one then drops strays.
    for tol in [3.0, NARROW_BAND] {
        let conic = ellipse.to_conic();
        let mut pixels = pixels_near(&ellipse, &conic, edges, tol);
        if tol > NARROW_BAND {
            drop_a_concentric_rim_of_the_other_contrast(&mut pixels, &ellipse, &conic, edges);
        }
        if pixels.len() < 6 {
            return None;
        }
        let e = fit_ellipse_direct(&pixels).ok()?;
        if !plausible(&e) {
            return None;
        }
        ellipse = e;
    }
    // Validation.
    let conic = ellipse.to_conic();
    let n = (ellipse.perimeter().ceil() as usize).max(16);
    let (mut brighter_out, mut brighter_in) = (0usize, 0usize);
    for p in ellipse_samples(&ellipse, n) {
        let (x, y) = (p.x.round() as i64, p.y.round() as i64);
        let normal = conic_normal(&conic, &p);
        // The sample's own pixel first, then its 4- and its diagonal neighbours: a rim's edge
        // pixel is most often the nearest, and the search stops at the first.
        let sign =
            NEAREST_FIRST.iter().map(|&(dx, dy)| edges.polarity(x + dx, y + dy, normal)).find(|s| *s != 0).unwrap_or(0);
        match sign {
            1 => brighter_out += 1,
            -1 => brighter_in += 1,
            _ => {}
        }
    }
    let hit = brighter_out + brighter_in;
    let support = hit as Real / n as Real;
    let polarity = brighter_out.max(brighter_in) as Real / hit.max(1) as Real;
    let pixels = pixels_near(&ellipse, &conic, edges, NARROW_BAND);
    let residual = rms_residual(&conic, &pixels);
    if support < o.min_support || !(residual <= o.max_residual) || polarity < o.min_polarity {
        return None;
    }
    // Small, or grown from a small candidate by the refit.
    if ellipse.b.min(candidate.b) < o.small_axis
        && (support < o.small_support || polarity < o.small_polarity || !(residual <= o.small_residual))
    {
        return None;
    }
    // The smoothing moves a curved rim's edge inwards: the steepest point of a disc of radius
    // R blurred by a Gaussian of σ lies about σ²/(2R) inside it (0.35 px for a dot of 2.8 px,
    // 0.05 px at 20 px). The ellipse found is grown by that, as for a disc of its area.
    let grow = 1.0 + SMOOTHING_SIGMA * SMOOTHING_SIGMA / (2.0 * ellipse.a * ellipse.b);
    // And a rim beside a concentric one of the other contrast is moved back from it.
    let contrast = if brighter_out >= brighter_in { 1 } else { -1 };
    let (da, db) =
        if ellipse.b < BAND_SHIFT_AXIS { band_partner_shift(&ellipse, &conic, edges, contrast) } else { (0.0, 0.0) };
    let ellipse =
        Ellipse::new(ellipse.cx, ellipse.cy, (ellipse.a + da) * grow, (ellipse.b + db) * grow, ellipse.angle).ok()?;
    Some((
        Detection { ellipse, score: support / (1.0 + residual * residual), support, residual, polarity, curves },
        pixels,
    ))
}

/// Concentric rims of opposite contrast a few pixels apart — the two edges of a printed ring,
/// a bright band round a dark hole — are found too close together: smoothing two steps of
/// opposite sign `g` apart puts the steepest points `δ` further out each, where
/// `δ G(δ) = (g + δ) G(g + δ)` for the Gaussian `G` of the gradient's σ (0.53 px each at
/// g = 2 px, 0.23 px at 3 px, 0.01 px at 5 px), which alone costs a hole of 4 px semi-minor
/// axis IoU 0.8 with its rim. A target whose edge pixels of the other contrast, beyond the
/// narrow band and on one side within [`BAND_GAPS`], fit a concentric ellipse of their own
/// (six pixels or more, RMS within 1 px, centred within a tenth of the larger semi-minor
/// axis: a hole of 2 px has few pixels, and its fit's centre wanders) has such a partner,
/// found or not (a ring's hole under the least axis still has edges): the shift `(Δa, Δb)`
/// that moves it back, axis by axis, solved from the measured gap (`g + 2δ(g)`, which rises
/// from 2σ at g = 0); `(0, 0)` without a partner.
fn band_partner_shift(ellipse: &Ellipse, conic: &Conic, edges: &EdgeLookup, contrast: i8) -> (Real, Real) {
    let sigma = SMOOTHING_SIGMA;
    let reach = BAND_GAPS.1 * sigma + NARROW_BAND;
    let sign = |p: &Point2| edges.polarity_across(conic, p);
    // A partner lies within BAND_GAPS.1 σ (7 px) along the normal: the search need not reach
    // the 19 px that `pixels_near` allows for this band.
    let others: Vec<Point2> = pixels_near_within(ellipse, conic, edges, reach, BAND_GAPS.1 * sigma + 2.0)
        .into_iter()
        .filter(|p| conic.sampson_distance(p) > NARROW_BAND && sign(p) == -contrast)
        .collect();
    let mut best: Option<(Real, Real, Real)> = None;
    for inside in [true, false] {
        // The conic is negative inside the ellipse.
        let side: Vec<Point2> = others.iter().filter(|p| (conic.eval(p) <= 0.0) == inside).copied().collect();
        let Some((f, offset)) = own_rim(&side, ellipse) else { continue };
        if offset > 0.1 * f.b.max(ellipse.b) || (f.b < ellipse.b) != inside {
            continue;
        }
        // The partner's radii along this rim's axes (a near-circle's angle is arbitrary, so
        // its axes do not pair up with these by name).
        let radius = |phi: Real| {
            let (s, c) = (phi - f.angle).sin_cos();
            1.0 / ((c / f.a).powi(2) + (s / f.b).powi(2)).sqrt()
        };
        let (ga, gb) =
            ((radius(ellipse.angle) - ellipse.a).abs(), (radius(ellipse.angle + FRAC_PI_2) - ellipse.b).abs());
        // Pushed away from the partner: back towards it.
        let toward = if inside { -1.0 } else { 1.0 };
        let shift = (toward * band_edge_shift(ga, sigma), toward * band_edge_shift(gb, sigma));
        if best.is_none_or(|(g, _, _)| gb < g) {
            best = Some((gb, shift.0, shift.1));
        }
    }
    best.map_or((0.0, 0.0), |(_, da, db)| (da, db))
}

/// The measured gaps between a band's rims, in the smoothing's σ, that
/// [`band_partner_shift`] corrects: from where the correction is steady (2.2σ, a true
/// gap of 2 px) to where it is below a hundredth of a pixel (5σ).
const BAND_GAPS: (Real, Real) = (2.2, 5.0);

/// How far each of two opposite steps `measured` pixels apart after smoothing (σ) lies from
/// where it was before: `δ(g)` of [`band_partner_shift`] with `g + 2δ(g) = measured`;
/// 0 where the measured gap is outside [`BAND_GAPS`] (in σ).
fn band_edge_shift(measured: Real, sigma: Real) -> Real {
    if !(measured >= BAND_GAPS.0 * sigma && measured <= BAND_GAPS.1 * sigma) {
        return 0.0;
    }
    // x G(x), G unnormalised; with g = measured − 2δ the steps' equation is
    // δ G(δ) = (measured − δ) G(measured − δ), whose root other than measured / 2 lies in
    // (0, σ): negative at 0, and x G(x) is largest at σ.
    let xg = |x: Real| x * (-x * x / (2.0 * sigma * sigma)).exp();
    let (mut lo, mut hi) = (0.0, sigma);
    for _ in 0..32 {
        let mid = 0.5 * (lo + hi);
        if xg(mid) - xg(measured - mid) > 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Rims with a semi-minor axis under this, pixels, look for a partner of the other contrast
/// ([`band_partner_shift`]): its shift, at most half a pixel, changes a larger ellipse's area by
/// under a tenth and leaves its centre where it is, so larger rims skip the search.
const BAND_SHIFT_AXIS: Real = 12.0;

/// The band, pixels (Sampson distance), of a target's refit and validation.
const NARROW_BAND: Real = 1.5;

/// Of the wide band's pixels, drops those beyond [`NARROW_BAND`] that are a concentric rim of
/// the other contrast: the wide band lets a candidate fitted to part of its rim reach the rest,
/// but around a small rim it reaches a ring's other edge as well (2–4 px away, brighter on the
/// other side), and a fit pulled between the two follows neither. They are dropped only when
/// they are such a rim — the band's pixels of that contrast beyond the narrow band, at least
/// six, fitting an ellipse of their own (RMS within 1 px) centred within a quarter of the
/// candidate's semi-minor axis — so that clutter of both contrasts round a
/// chance blob still spoils its refit as before. Pixels within the narrow band keep either
/// contrast: a rim whose background turns from darker to brighter than the part has both.
fn drop_a_concentric_rim_of_the_other_contrast(
    pixels: &mut Vec<Point2>,
    ellipse: &Ellipse,
    conic: &Conic,
    edges: &EdgeLookup,
) {
    let sign = |p: &Point2| edges.polarity_across(conic, p);
    let near = |p: &Point2| conic.sampson_distance(p) <= NARROW_BAND;
    let balance: i64 = pixels.iter().filter(|p| near(p)).map(|p| i64::from(sign(p))).sum();
    if balance == 0 {
        return;
    }
    let other = -(balance.signum() as i8);
    let rim: Vec<Point2> = pixels.iter().filter(|p| !near(p) && sign(p) == other).copied().collect();
    if own_rim(&rim, ellipse).is_some_and(|(_, offset)| offset <= 0.25 * ellipse.b) {
        pixels.retain(|p| near(p) || sign(p) != other);
    }
}

/// The ellipse that `points` follow as a rim of their own — six or more, fitted to 1 px RMS —
/// and its centre's distance from `ellipse`'s; `None` when they do not.
fn own_rim(points: &[Point2], ellipse: &Ellipse) -> Option<(Ellipse, Real)> {
    if points.len() < 6 {
        return None;
    }
    let fit = fit_conic_direct(points).ok()?;
    let e = fit.to_ellipse().ok()?;
    (rms_residual(&fit, points) <= 1.0).then(|| (e, (e.cx - ellipse.cx).hypot(e.cy - ellipse.cy)))
}

/// Edge pixels within `tol` (Sampson distance) of an ellipse whose gradient runs across it,
/// in raster order. Each row of the ellipse's bounding box is searched only where the band can
/// reach: between the ellipses with the same centre and axes shrunk and grown by
/// `2 (tol + 1)` (a scaled ellipse's normal distance from the original is at least 0.67 of the
/// change for the aspect ratios the detector keeps, so the band lies well inside), which skips
/// the texture inside a rim.
fn pixels_near(ellipse: &Ellipse, conic: &Conic, edges: &EdgeLookup, tol: Real) -> Vec<Point2> {
    pixels_near_within(ellipse, conic, edges, tol, 2.0 * (tol + 1.0))
}

/// [`pixels_near`] searching only between the ellipses shrunk and grown by `grow`.
fn pixels_near_within(ellipse: &Ellipse, conic: &Conic, edges: &EdgeLookup, tol: Real, grow: Real) -> Vec<Point2> {
    let outer = Ellipse { a: ellipse.a + grow, b: ellipse.b + grow, ..*ellipse }.to_conic();
    let inner = (ellipse.b > grow).then(|| Ellipse { a: ellipse.a - grow, b: ellipse.b - grow, ..*ellipse }.to_conic());
    let (_, half_h) = bounding_half_extents(ellipse);
    let (y0, y1) = ((ellipse.cy - half_h - grow).floor() as i64, (ellipse.cy + half_h + grow).ceil() as i64);
    let mut out = Vec::new();
    // Sampson distance within `tol` (|value| ≤ tol |gradient|, squared), the gradient reused
    // as the normal the pixel's own gradient must follow.
    let tol2 = tol * tol;
    let take = |y: i64, x0: i64, x1: i64, out: &mut Vec<Point2>| {
        for x in edges.map.row_pixels(y, x0, x1) {
            let q = Point2::new(x as Real, y as Real);
            let g = conic.gradient(&q);
            let v = conic.eval(&q);
            if v * v <= tol2 * g.norm_squared() && edges.polarity_of_edge(x, y, (g.x as f32, g.y as f32)) != 0 {
                out.push(q);
            }
        }
    };
    for y in y0..=y1 {
        let Some((xo0, xo1)) = row_span(&outer, y as Real) else { continue };
        let (xo0, xo1) = (xo0.floor() as i64, xo1.ceil() as i64);
        match inner.as_ref().and_then(|c| row_span(c, y as Real)) {
            Some((xi0, xi1)) if xi0.ceil() < xi1.floor() => {
                take(y, xo0, xi0.ceil() as i64, &mut out);
                take(y, xi1.floor() as i64, xo1, &mut out);
            }
            _ => take(y, xo0, xo1, &mut out),
        }
    }
    out
}

/// Where the row `y` crosses an ellipse's conic: the x of the two crossings, smaller first.
fn row_span(conic: &Conic, y: Real) -> Option<(Real, Real)> {
    let [a, b, c, d, e, f] = conic.coeffs;
    // a x² + (b y + d) x + (c y² + e y + f) = 0.
    let (p, q) = (b * y + d, (c * y + e) * y + f);
    let disc = p * p - 4.0 * a * q;
    if !(disc > 0.0) || a == 0.0 {
        return None;
    }
    let r = disc.sqrt();
    let (x0, x1) = ((-p - r) / (2.0 * a), (-p + r) / (2.0 * a));
    Some((x0.min(x1), x0.max(x1)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::draw_filled;

    #[test]
    fn finds_separate_and_concentric_ellipses() {
        let mut img = GrayImage::from_pixel(320, 240, image::Luma([50]));
        let outer = Ellipse::new(100.0, 110.0, 60.0, 45.0, 0.3).unwrap();
        let inner = Ellipse::new(100.0, 110.0, 40.0, 30.0, 0.3).unwrap();
        let other = Ellipse::circle(240.0, 120.0, 35.0).unwrap();
        draw_filled(&mut img, &outer, 190);
        draw_filled(&mut img, &inner, 100);
        draw_filled(&mut img, &other, 160);
        let found = detect_ellipses(&img, &DetectOptions::default()).unwrap();
        assert_eq!(found.ellipses.len(), 3, "{:?}", found.ellipses);
        for truth in [outer, inner, other] {
            let best = found.ellipses.iter().map(|d| d.ellipse.iou(&truth)).fold(0.0, Real::max);
            assert!(best > 0.95, "{truth:?}: best IoU {best}");
        }
        assert!(found.ellipses.iter().all(|d| d.support > 0.9 && d.residual < 0.6), "{:?}", found.ellipses);
    }

    #[test]
    fn both_rims_of_small_oblique_rings_are_found() {
        // A row of printed rings seen obliquely: a bright band 3 px wide between a dark hole of
        // 3.5-4.5 px semi-minor axis and the dark board. Drawn at 4x and averaged down, then
        // blurred, as a lens would; the wide band around the hole's rim reaches the ring's outer
        // rim (opposite contrast), which is what lost the holes.
        let (w, h, s) = (240u32, 60u32, 4u32);
        let mut big = GrayImage::from_pixel(w * s, h * s, image::Luma([40]));
        let mut truth = Vec::new();
        for (k, b) in [3.5, 4.0, 4.5, 3.7, 4.2].into_iter().enumerate() {
            let (cx, cy, angle) = (24.0 + 45.0 * k as Real, 30.0 + (k % 2) as Real, 0.4 + 0.3 * k as Real);
            let (a_in, b_in) = (b / 0.55, b);
            let (a_out, b_out) = (a_in + 3.0 / 0.55, b_in + 3.0);
            let scaled = |a: Real, b: Real| {
                let c = |v: Real| (v + 0.5) * s as Real - 0.5;
                Ellipse::new(c(cx), c(cy), a * s as Real, b * s as Real, angle).unwrap()
            };
            draw_filled(&mut big, &scaled(a_out, b_out), 200);
            draw_filled(&mut big, &scaled(a_in, b_in), 40);
            truth.push(Ellipse::new(cx, cy, a_in, b_in, angle).unwrap());
            truth.push(Ellipse::new(cx, cy, a_out, b_out, angle).unwrap());
        }
        let small = image::imageops::resize(&big, w, h, image::imageops::FilterType::Triangle);
        let img = image::imageops::blur(&small, 0.8);
        let found = detect_ellipses(&img, &DetectOptions::default()).unwrap();
        for t in &truth {
            let best = found.ellipses.iter().map(|d| d.ellipse.iou(t)).fold(0.0, Real::max);
            assert!(best >= 0.8, "{t:?}: best IoU {best}; found {:?}", found.ellipses);
        }
        assert_eq!(found.ellipses.len(), truth.len(), "{:?}", found.ellipses);
    }

    #[test]
    fn a_bands_rims_move_back_to_where_the_steps_were() {
        // Two opposite unit steps g apart, smoothed by a Gaussian of σ: the profile's gradient
        // G(x) − G(x − g) peaks δ outside each step. Find the peak on a fine grid and check that
        // the shift recovered from the measured gap (g + 2δ) is δ.
        let sigma = SMOOTHING_SIGMA;
        let gauss = |x: Real| (-x * x / (2.0 * sigma * sigma)).exp();
        for g in [2.0, 2.5, 3.0, 4.0, 6.0] {
            let peak = (0..=40_000)
                .map(|k| -3.0 * sigma + k as Real * 1e-4 * sigma)
                .filter(|&x| x <= g / 2.0)
                .max_by(|&x, &y| (gauss(x) - gauss(x - g)).total_cmp(&(gauss(y) - gauss(y - g))))
                .unwrap();
            let delta = -peak;
            let measured = g + 2.0 * delta;
            let want = if measured >= BAND_GAPS.0 * sigma && measured <= BAND_GAPS.1 * sigma { delta } else { 0.0 };
            let got = band_edge_shift(measured, sigma);
            assert!((got - want).abs() < 2e-3, "g {g}: measured {measured}, shift {got}, want {want}");
        }
        // Beyond the corrected gaps nothing moves; at 3 px the steps lie 0.23 px further apart.
        assert_eq!(band_edge_shift(2.0 * sigma, sigma), 0.0);
        assert!((band_edge_shift(3.458, sigma) - 0.229).abs() < 2e-3);
    }

    #[test]
    fn a_half_hidden_ellipse_comes_from_two_arcs() {
        // A bar across the middle of an ellipse leaves two arcs on opposite sides.
        let mut img = GrayImage::from_pixel(300, 240, image::Luma([40]));
        let e = Ellipse::new(150.0, 120.0, 80.0, 60.0, -0.2).unwrap();
        draw_filled(&mut img, &e, 180);
        for y in 0..240 {
            for x in 140..165 {
                img.put_pixel(x, y, image::Luma([110]));
            }
        }
        let found = detect_ellipses(&img, &DetectOptions::default()).unwrap();
        let best = found.ellipses.iter().find(|d| d.ellipse.iou(&e) > 0.95);
        assert!(best.is_some(), "{:?}", found.ellipses);
    }

    #[test]
    fn an_image_over_the_size_limit_is_an_error() {
        let o = DetectOptions { max_pixels: 100, ..DetectOptions::default() };
        let err = detect_ellipses(&GrayImage::new(20, 20), &o).unwrap_err();
        assert!(matches!(err, VisionError::TooLarge { width: 20, height: 20, max_pixels: 100 }), "{err}");
        assert!(err.to_string().contains("20x20"));
    }

    #[test]
    fn blank_and_tiny_images_give_nothing() {
        let o = DetectOptions::default();
        assert!(detect_ellipses(&GrayImage::new(1, 1), &o).unwrap().ellipses.is_empty());
        assert!(detect_ellipses(&GrayImage::new(0, 0), &o).unwrap().ellipses.is_empty());
        assert!(detect_ellipses(&GrayImage::from_pixel(64, 48, image::Luma([128])), &o).unwrap().ellipses.is_empty());
        let bad = DetectOptions { eta: 2.0, ..o };
        assert!(matches!(detect_ellipses(&GrayImage::new(8, 8), &bad), Err(VisionError::InvalidOption { .. })));
    }
}
