//! Chessboard inner corners, to sub-pixel accuracy.
//!
//! 1. **Saddle points**: where four squares meet, the image is a saddle: the Hessian's
//!    determinant is strongly negative. The response `σ⁴ (Ixy² − Ixx Iyy)` is taken at two
//!    scales (σ 1.5 and 3 px, a third at 5 px on images over 1200 px), and its local maxima
//!    are candidates.
//! 2. **X-junction test**: on a ring about the candidate the intensity must alternate dark,
//!    light, dark, light (four crossings of the ring's mean, each arc wider than 25°), and be
//!    point-symmetric (opposite samples alike): T- and L-junctions, blobs and noise fail it.
//! 3. **Grid**: the candidates are grown into a lattice and matched to the board (see
//!    the `grid` module); the origin is the corner whose outer square is black, as in the board
//!    frame (a board with `cols + rows` even is symmetric under a half turn: its origin is
//!    then the one nearer the image's top-left).
//! 4. **Sub-pixel**: each corner moves to where the image gradients in a window about it are
//!    orthogonal to their offsets from it (Förstner's estimator, as OpenCV's `cornerSubPix`),
//!    iterated until it moves less than 0.001 px; the window is a quarter of the local square.

use binpick_core::Point2;
use image::GrayImage;

use crate::board::{Board, Pattern};
use crate::error::{CalibError, Result};
use crate::grid;
use crate::raster::Raster;

/// Finds a chessboard's inner corners, in board order.
///
/// # Errors
/// [`CalibError::PatternNotFound`] naming what was seen (how many corners, the largest grid).
pub fn detect_chessboard(image: &GrayImage, board: &Board) -> Result<Vec<Point2>> {
    let not_found =
        |why: String| CalibError::PatternNotFound { pattern: "chessboard", cols: board.cols, rows: board.rows, why };
    if board.pattern != Pattern::Chessboard {
        return Err(not_found("the board is not a chessboard".into()));
    }
    let raw = Raster::of(image);
    if raw.w < 16 || raw.h < 16 {
        return Err(not_found(format!("the image is only {}x{}", raw.w, raw.h)));
    }
    let light = raw.gaussian(1.0);
    let range = raw.quantile(0.99) - raw.quantile(0.01);
    if range < 20.0 {
        return Err(not_found(format!("the image has almost no contrast ({range:.0} grey levels)")));
    }
    let mut scales = vec![1.5, 3.0];
    if raw.w.max(raw.h) > 1200 {
        scales.push(5.0);
    }
    // Candidates with their response and ring contrast (the quality of an X-junction).
    let mut candidates: Vec<(Point2, f32)> = Vec::new();
    for &sigma in &scales {
        let s = raw.gaussian(sigma);
        let ring = (2.5 * sigma).max(4.0);
        for (p, r) in saddles(&s, sigma, ring) {
            if let Some(contrast) = x_junction(&light, &p, ring, range) {
                candidates.push((p, r.sqrt() * contrast));
            }
        }
    }
    // One candidate per corner: the strongest within 3 px.
    candidates.sort_by(|a, b| b.1.total_cmp(&a.1));
    let mut points: Vec<Point2> = Vec::new();
    let mut quality: Vec<f32> = Vec::new();
    for (p, q) in candidates {
        if points.iter().all(|o| (o - p).norm() > 3.0) {
            points.push(p);
            quality.push(q);
        }
        if points.len() >= 4000 {
            break;
        }
    }
    if std::env::var("BP_DEBUG_CORNERS").is_ok() {
        for p in &points {
            eprintln!("CAND {} {}", p.x, p.y);
        }
    }
    if points.len() < board.len() {
        return Err(not_found(format!("{} corner-like points, {} needed", points.len(), board.len())));
    }
    // Seeds strongest first: the board's corners are the image's strongest X-junctions.
    let order: Vec<usize> = (0..points.len()).collect();
    let (orders, largest) = grid::find_board(board, &points, &quality, &order, 40);
    if orders.is_empty() {
        return Err(not_found(format!(
            "{} corner-like points; the largest grid among them has {} of the {} corners",
            points.len(),
            largest,
            board.len()
        )));
    }
    let order = pick_origin(board, &orders, &points, &light);
    let mut corners: Vec<Point2> = order.iter().map(|&c| points[c]).collect();
    refine_corners(&raw, board, &mut corners);
    Ok(corners)
}

/// Local maxima of the saddle response over 2% of the largest.
fn saddles(s: &Raster, sigma: f64, margin: f64) -> Vec<(Point2, f32)> {
    let (w, h) = (s.w, s.h);
    let mut resp = Raster::zeros(w, h);
    let norm = (sigma * sigma) as f32;
    let mut max = 0.0f32;
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let c = s.at(x, y);
            let ixx = s.at(x + 1, y) - 2.0 * c + s.at(x - 1, y);
            let iyy = s.at(x, y + 1) - 2.0 * c + s.at(x, y - 1);
            let ixy = 0.25 * (s.at(x + 1, y + 1) - s.at(x - 1, y + 1) - s.at(x + 1, y - 1) + s.at(x - 1, y - 1));
            let r = (ixy * ixy - ixx * iyy) * norm * norm;
            if r > 0.0 {
                resp.v[y * w + x] = r;
                max = max.max(r);
            }
        }
    }
    let thr = 0.02 * max;
    let m = margin.ceil() as usize + 1;
    let mut out = Vec::new();
    if w <= 2 * m || h <= 2 * m {
        return out;
    }
    for y in m..h - m {
        for x in m..w - m {
            let r = resp.at(x, y);
            if r <= thr {
                continue;
            }
            let mut is_max = true;
            'n: for dy in -2i64..=2 {
                for dx in -2i64..=2 {
                    if (dx, dy) != (0, 0) {
                        let q = resp.clamped(x as i64 + dx, y as i64 + dy);
                        if q > r || (q == r && (dy, dx) < (0, 0)) {
                            is_max = false;
                            break 'n;
                        }
                    }
                }
            }
            if is_max {
                // Quadratic peak offset, for a better start of the sub-pixel step.
                let fx = |d: i64| resp.clamped(x as i64 + d, y as i64);
                let fy = |d: i64| resp.clamped(x as i64, y as i64 + d);
                let ox = peak(fx(-1), r, fx(1));
                let oy = peak(fy(-1), r, fy(1));
                out.push((Point2::new(x as f64 + ox, y as f64 + oy), r));
            }
        }
    }
    out
}

fn peak(a: f32, b: f32, c: f32) -> f64 {
    let d = a - 2.0 * b + c;
    if d.abs() < 1e-12 {
        0.0
    } else {
        (0.5 * (a - c) / d).clamp(-0.5, 0.5) as f64
    }
}

/// The X-junction test on a ring of `radius` about `p` (see the module docs): the ring's
/// contrast when it passes.
fn x_junction(img: &Raster, p: &Point2, radius: f64, range: f32) -> Option<f32> {
    const N: usize = 32;
    let v: Vec<f32> = (0..N)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / N as f64;
            img.sample(p.x + radius * a.cos(), p.y + radius * a.sin())
        })
        .collect();
    let (lo, hi) = v.iter().fold((f32::MAX, f32::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    let contrast = hi - lo;
    if contrast < (0.15 * range).max(10.0) {
        return None;
    }
    let mean = v.iter().sum::<f32>() / N as f32;
    // Point symmetry.
    let asym = (0..N / 2).map(|k| (v[k] - v[k + N / 2]).abs()).sum::<f32>() / (N / 2) as f32;
    if asym > 0.25 * contrast {
        return None;
    }
    // Four sign changes, with hysteresis of 10 % of the contrast.
    let band = 0.1 * contrast;
    let signs: Vec<i8> = v
        .iter()
        .map(|&x| {
            if x > mean + band {
                1
            } else if x < mean - band {
                -1
            } else {
                0
            }
        })
        .filter(|&s| s != 0)
        .collect();
    if signs.len() < N / 2 {
        return None;
    }
    let changes = (0..signs.len()).filter(|&k| signs[k] != signs[(k + 1) % signs.len()]).count();
    if changes != 4 {
        return None;
    }
    // Each arc wider than 25° (more than two samples of 11.25°).
    let full: Vec<i8> = v.iter().map(|&x| if x > mean { 1 } else { -1 }).collect();
    let start = (0..N).find(|&k| full[k] != full[(k + N - 1) % N]).unwrap_or(0);
    let mut run = 0;
    let mut runs = Vec::new();
    for k in 0..N {
        let i = (start + k) % N;
        if k > 0 && full[i] != full[(i + N - 1) % N] {
            runs.push(run);
            run = 0;
        }
        run += 1;
    }
    runs.push(run);
    if !(runs.len() == 4 && runs.iter().all(|&r| r > 2)) {
        return None;
    }
    // Opposite arcs alike: the two dark squares, and the two light ones, within a quarter of
    // the contrast (a board's edge against a darker background is a saddle too, but its
    // "dark" arcs are ink and background).
    let mut means = Vec::with_capacity(4);
    let mut k = start;
    for &r in &runs {
        let m = (0..r).map(|t| v[(k + t) % N]).sum::<f32>() / r as f32;
        means.push(m);
        k = (k + r) % N;
    }
    ((means[0] - means[2]).abs() < 0.25 * contrast && (means[1] - means[3]).abs() < 0.25 * contrast).then_some(contrast)
}

/// The ordering whose first corner has a black outer square (nearest the top-left on ties).
fn pick_origin(board: &Board, orders: &[Vec<usize>], points: &[Point2], img: &Raster) -> Vec<usize> {
    let score = |o: &Vec<usize>| {
        let p0 = points[o[0]];
        let dx = points[o[1]] - p0;
        let dy = points[o[board.cols]] - p0;
        let outer = p0 - 0.5 * (dx + dy);
        let side = p0 + 0.5 * (dx - dy);
        // Dark outer square: positive.
        let dark = img.sample(side.x, side.y) - img.sample(outer.x, outer.y);
        (dark > 0.0, -(p0.x + p0.y))
    };
    let mut best = &orders[0];
    let mut best_score = score(best);
    for o in &orders[1..] {
        let s = score(o);
        if s.0 && !best_score.0 || (s.0 == best_score.0 && s.1 > best_score.1) {
            best = o;
            best_score = s;
        }
    }
    best.clone()
}

/// Förstner/`cornerSubPix` refinement of each corner (see the module docs).
fn refine_corners(raw: &Raster, board: &Board, corners: &mut [Point2]) {
    let (gx, gy) = raw.gradients();
    let n = corners.len();
    let original = corners.to_vec();
    for k in 0..n {
        // The local square: the nearest grid neighbour's distance.
        let (i, j) = (k % board.cols, k / board.cols);
        let mut d = f64::INFINITY;
        for (di, dj) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
            let (ni, nj) = (i as i64 + di, j as i64 + dj);
            if ni >= 0 && nj >= 0 && (ni as usize) < board.cols && (nj as usize) < board.rows {
                d = d.min((original[nj as usize * board.cols + ni as usize] - original[k]).norm());
            }
        }
        let half = (0.25 * d).round().clamp(3.0, 12.0) as i64;
        let sigma_w = half as f64 * 0.6;
        let mut q = original[k];
        for _ in 0..30 {
            let (mut a11, mut a12, mut a22, mut b1, mut b2) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for dy in -half..=half {
                for dx in -half..=half {
                    let (x, y) = (q.x + dx as f64, q.y + dy as f64);
                    let wgt = (-((dx * dx + dy * dy) as f64) / (2.0 * sigma_w * sigma_w)).exp();
                    let (u, v) = (gx.sample(x, y) as f64, gy.sample(x, y) as f64);
                    let (guu, guv, gvv) = (u * u * wgt, u * v * wgt, v * v * wgt);
                    a11 += guu;
                    a12 += guv;
                    a22 += gvv;
                    b1 += guu * x + guv * y;
                    b2 += guv * x + gvv * y;
                }
            }
            let det = a11 * a22 - a12 * a12;
            if !(det.abs() > 1e-9) {
                break;
            }
            let nx = (a22 * b1 - a12 * b2) / det;
            let ny = (a11 * b2 - a12 * b1) / det;
            let moved = ((nx - q.x).powi(2) + (ny - q.y).powi(2)).sqrt();
            q = Point2::new(nx, ny);
            if moved < 1e-3 {
                break;
            }
        }
        // A corner that wandered off by more than the window is left where it was found.
        if (q - original[k]).norm() < half as f64 && q.x.is_finite() && q.y.is_finite() {
            corners[k] = q;
        }
    }
}
