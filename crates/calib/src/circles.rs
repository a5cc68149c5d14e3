//! Circle-grid dots: dark blobs, their image ellipses fitted to sub-pixel edge points, and the
//! grid among them.
//!
//! 1. **Blobs**: pixels darker than their neighbourhood's mean (a box an eighth of the image
//!    across) by a tenth of the image's contrast, joined 8-connected; a blob is kept when its
//!    area fills the ellipse of its second moments (0.8–1.2) and it does not touch the border.
//! 2. **Ellipse**: each boundary pixel is moved along the gradient to where the image crosses
//!    the level halfway between the dot's ink and the paper around it (a blurred edge's
//!    mid-level crossing is the edge; a gradient peak's parabola would bias it by the sampling
//!    phase: 0.035 px against 0.012 px RMS on rendered boards), and binpick's direct ellipse fit
//!    (`binpick_vision::fit`) runs on those points; the dot's centre is the ellipse's centre (the calibration removes its
//!    perspective bias, see [`crate::intrinsics`]).
//! 3. **Size**: dots far from the median size (under 0.4x, over 2.5x) are dropped.
//! 4. **Grid**: as for chessboards (the `grid` module); for a symmetric grid, whose half turn is a
//!    symmetry, the origin nearer the image's top-left is taken.

use binpick_core::{Ellipse, Point2};
use binpick_vision::fit::fit_ellipse_direct;
use image::GrayImage;

use crate::board::{Board, Pattern};
use crate::error::{CalibError, Result};
use crate::grid;
use crate::raster::Raster;

/// A detected dot grid: centres and ellipses, in board order.
#[derive(Debug, Clone, PartialEq)]
pub struct DotGrid {
    /// The ellipses' centres, pixels.
    pub centres: Vec<Point2>,
    /// The dots' image ellipses.
    pub ellipses: Vec<Ellipse>,
}

/// Finds a circle grid's dots, in board order.
///
/// # Errors
/// [`CalibError::PatternNotFound`] naming how many dots were seen and the largest grid.
pub fn detect_circles(image: &GrayImage, board: &Board) -> Result<DotGrid> {
    let not_found = |why: String| CalibError::PatternNotFound {
        pattern: board.pattern.name(),
        cols: board.cols,
        rows: board.rows,
        why,
    };
    if board.pattern == Pattern::Chessboard {
        return Err(not_found("the board is a chessboard".into()));
    }
    let raw = Raster::of(image);
    if raw.w < 16 || raw.h < 16 {
        return Err(not_found(format!("the image is only {}x{}", raw.w, raw.h)));
    }
    let range = raw.quantile(0.99) - raw.quantile(0.01);
    if range < 20.0 {
        return Err(not_found(format!("the image has almost no contrast ({range:.0} grey levels)")));
    }
    let smooth = raw.gaussian(1.0);
    let mean = smooth.box_mean((raw.w.min(raw.h) / 16).max(7));
    let delta = 0.1 * range;
    let mask: Vec<bool> = smooth.v.iter().zip(&mean.v).map(|(v, m)| *v < m - delta).collect();
    let blobs = components(&mask, raw.w, raw.h);
    let (gx, gy) = smooth.gradients();
    let mut dots: Vec<Ellipse> = Vec::new();
    for blob in blobs {
        if let Some(e) = dot_ellipse(&blob, &mask, raw.w, raw.h, &raw, &smooth, &gx, &gy) {
            dots.push(e);
        }
    }
    if dots.len() < board.len() {
        return Err(not_found(format!("{} dot-like blobs, {} needed", dots.len(), board.len())));
    }
    let mut sizes: Vec<f64> = dots.iter().map(|e| (e.a * e.b).sqrt()).collect();
    sizes.sort_by(f64::total_cmp);
    let median = sizes[sizes.len() / 2];
    dots.retain(|e| {
        let s = (e.a * e.b).sqrt();
        s > 0.4 * median && s < 2.5 * median
    });
    let centres: Vec<Point2> = dots.iter().map(|e| e.center()).collect();
    let (orders, largest) = grid::find_board(board, &centres, &[], &grid::seeds(&centres, centres.len()), 20);
    if orders.is_empty() {
        return Err(not_found(format!(
            "{} dot-like blobs; the largest grid among them has {} of the {} dots",
            centres.len(),
            largest,
            board.len()
        )));
    }
    let order = orders
        .iter()
        .min_by(|a, b| {
            let (pa, pb) = (centres[a[0]], centres[b[0]]);
            (pa.x + pa.y).total_cmp(&(pb.x + pb.y))
        })
        .cloned()
        .unwrap_or_default();
    Ok(DotGrid {
        centres: order.iter().map(|&k| centres[k]).collect(),
        ellipses: order.iter().map(|&k| dots[k]).collect(),
    })
}

/// 8-connected components of a mask ([`binpick_vision::blob::components`]), as pixel lists;
/// blobs touching the border, under 8 pixels or over a fiftieth of the image are dropped.
fn components(mask: &[bool], w: usize, h: usize) -> Vec<Vec<(usize, usize)>> {
    let max_area = w * h / 50;
    binpick_vision::blob::components(mask, w, h)
        .into_iter()
        .filter(|b| (8..=max_area).contains(&b.len()))
        .map(|b| b.into_iter().map(|i| (i % w, i / w)).collect::<Vec<_>>())
        .filter(|b| !b.iter().any(|&(x, y)| x == 0 || y == 0 || x + 1 == w || y + 1 == h))
        .collect()
}

/// The ellipse of a dot blob, or `None` when the blob is not dot-shaped.
#[allow(clippy::too_many_arguments)]
fn dot_ellipse(
    blob: &[(usize, usize)],
    mask: &[bool],
    w: usize,
    h: usize,
    raw: &Raster,
    smooth: &Raster,
    gx: &Raster,
    gy: &Raster,
) -> Option<Ellipse> {
    // Second moments: the blob must fill its moment ellipse.
    let n = blob.len() as f64;
    let (mx, my) = blob.iter().fold((0.0, 0.0), |(a, b), &(x, y)| (a + x as f64, b + y as f64));
    let (mx, my) = (mx / n, my / n);
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for &(x, y) in blob {
        let (dx, dy) = (x as f64 - mx, y as f64 - my);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    let (sxx, sxy, syy) = (sxx / n, sxy / n, syy / n);
    let tr = sxx + syy;
    let det = sxx * syy - sxy * sxy;
    let disc = (tr * tr / 4.0 - det).max(0.0).sqrt();
    let (l1, l2) = (tr / 2.0 + disc, tr / 2.0 - disc);
    if !(l2 > 0.0) {
        return None;
    }
    let (a, b) = (2.0 * l1.sqrt(), 2.0 * l2.sqrt());
    let fill = n / (std::f64::consts::PI * a * b);
    if !(0.8..=1.2).contains(&fill) || b / a < 0.15 {
        return None;
    }
    // The dot's dark level and the paper's about it, from the smoothed image: the blob's
    // darker pixels, and the median on a circle outside the blob (radius 1.35 a + 2 px: clear
    // of the dot's blurred edge, inside its neighbours' reach).
    let inside =
        |x: i64, y: i64| x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h && mask[y as usize * w + x as usize];
    let mut dark: Vec<f32> = blob.iter().map(|&(x, y)| smooth.at(x, y)).collect();
    dark.sort_by(f32::total_cmp);
    let dark = dark[dark.len() / 4];
    let rho = 1.35 * a + 2.0;
    let mut light: Vec<f32> = (0..48)
        .filter_map(|k| {
            let t = k as f64 * std::f64::consts::TAU / 48.0;
            let (px, py) = (mx + rho * t.cos(), my + rho * t.sin());
            (px >= 0.0 && py >= 0.0 && px < w as f64 - 1.0 && py < h as f64 - 1.0).then(|| smooth.sample(px, py))
        })
        .collect();
    if light.len() < 12 {
        return None;
    }
    light.sort_by(f32::total_cmp);
    let light = light[light.len() / 2];
    let level = 0.5 * (dark + light);
    if !(light - dark > 10.0) {
        return None;
    }
    // Each boundary pixel moved along the gradient to where the raw image crosses the level
    // halfway between ink and paper: linear between samples a quarter pixel apart, which has
    // no bias from the peak's shape (a blurred edge's mid-level crossing is the edge).
    let mut edge = Vec::new();
    for &(x, y) in blob {
        let (xi, yi) = (x as i64, y as i64);
        if inside(xi - 1, yi) && inside(xi + 1, yi) && inside(xi, yi - 1) && inside(xi, yi + 1) {
            continue;
        }
        let (u, v) = (gx.at(x, y) as f64, gy.at(x, y) as f64);
        let g = (u * u + v * v).sqrt();
        if g < 1e-3 {
            continue;
        }
        // The gradient points from ink to paper.
        let (u, v) = (u / g, v / g);
        let at = |t: f64| raw.sample(x as f64 + t * u, y as f64 + t * v);
        let mut prev = at(-3.0);
        let mut found = None;
        for k in 1..=24 {
            let t = -3.0 + k as f64 * 0.25;
            let cur = at(t);
            if prev < level && cur >= level {
                let f = ((level - prev) / (cur - prev)) as f64;
                found = Some(t - 0.25 + 0.25 * f);
                break;
            }
            prev = cur;
        }
        if let Some(t) = found {
            edge.push(Point2::new(x as f64 + t * u, y as f64 + t * v));
        }
    }
    if edge.len() < 6 {
        return None;
    }
    let e = fit_ellipse_direct(&edge).ok()?;
    // The fit must agree with the blob.
    let shift = ((e.cx - mx).powi(2) + (e.cy - my).powi(2)).sqrt();
    if !(shift < 0.5 * b + 1.0) || !(e.a < 2.0 * a + 2.0) {
        return None;
    }
    Some(e)
}
