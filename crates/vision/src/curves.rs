//! Stages 2–3 of the detector: one-pixel edges and branch-free ("neat") curves.
//!
//! Thinning is Zhang–Suen's, which makes the 2-pixel corners Canny leaves one pixel wide.
//! Curves are then traced through 8-connected edge pixels:
//! - a pixel with three or more separate runs of edge pixels around it (its crossing number; a
//!   junction) ends the curves that meet there and belongs to none of them, so every curve is
//!   branch-free;
//! - tracing starts at curve ends (one neighbour), then takes what is left (closed loops);
//! - a closed chain that follows its direct ellipse fit all round (RMS 0.75 px) stays whole: a
//!   small hole or a calibration dot turns by more than the corner limit everywhere;
//! - otherwise a curve is split where it turns sharply — the direction between points `k`
//!   pixels behind and ahead differs by more than [`CurveOptions::max_turn`] — and at
//!   inflections, where the signed turning, averaged over ±`k` points, changes sign with both
//!   sides beyond [`CurveOptions::inflection_turn`] (a curve of an ellipse bends one way only);
//! - curves shorter than [`CurveOptions::min_length_fraction`] of the image diagonal (and
//!   [`CurveOptions::min_length`] pixels) are dropped; the paper's fixed 100 px is 5.7 % of the
//!   diagonal of its 1264x1234 images, binpick's default 1.5 % keeps the arcs of small holes.

use binpick_core::{Point2, Real};
use image::GrayImage;

/// Options of [`neat_curves`] (the cell's `[detect.curves]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CurveOptions {
    /// Pixels behind and ahead used to measure a curve's direction (default 5).
    pub window: usize,
    /// Largest turn of direction within a window, radians (default 0.8 ≈ 46°: a circle of
    /// 12.5 px radius turns 0.8 over ±5 px; the corner where a straight edge meets a rim turns
    /// by its full angle).
    pub max_turn: Real,
    /// Turning over a window that counts as bending one way, radians (default 0.12).
    pub inflection_turn: Real,
    /// Shortest curve kept, as a fraction of the image diagonal (default 0.015).
    pub min_length_fraction: Real,
    /// Shortest curve kept, pixels, whatever the image size (default 12).
    pub min_length: usize,
}

impl Default for CurveOptions {
    fn default() -> Self {
        Self { window: 5, max_turn: 0.8, inflection_turn: 0.12, min_length_fraction: 0.015, min_length: 12 }
    }
}

const NEIGHBOURS: [(i64, i64); 8] = [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)];

/// Zhang–Suen thinning of a binary image (non-zero = set), in place.
pub fn thin(image: &mut GrayImage) {
    let (w, h) = (image.width() as usize, image.height() as usize);
    let mut b = CurveBuffers::default();
    b.load(image.as_raw(), w, h);
    b.thin();
    b.write_to(image.as_mut());
}

/// Branch-free curves of a one-pixel edge map (see the module docs), each an ordered list of
/// pixel centres. Closed curves do not repeat their first point.
pub fn neat_curves(edges: &GrayImage, options: &CurveOptions) -> Vec<Vec<Point2>> {
    let mut b = CurveBuffers::default();
    b.load(edges.as_raw(), edges.width() as usize, edges.height() as usize);
    b.curves(options)
}

/// An edge map in a frame one pixel wider on each side (so that neighbours need no bounds
/// checks) with the list of its set pixels in raster order (so that thinning and tracing visit
/// only them); reusable from frame to frame without allocating.
#[derive(Debug, Clone, Default)]
pub struct CurveBuffers {
    width: usize,
    height: usize,
    grid: Vec<u8>,
    set: Vec<usize>,
    /// `set[rows[y]..rows[y + 1]]` are row y's pixels.
    rows: Vec<usize>,
    remove: Vec<usize>,
    remove_tmp: Vec<usize>,
    free: Vec<bool>,
}

impl CurveBuffers {
    /// Loads a row-major edge map (non-zero = set) of `width` x `height`.
    pub fn load(&mut self, edges: &[u8], width: usize, height: usize) {
        self.reset(width, height);
        if width == 0 {
            return;
        }
        for (y, row) in edges.chunks_exact(width).take(height).enumerate() {
            for (x, &p) in row.iter().enumerate() {
                if p > 0 {
                    self.mark(y * width + x);
                }
            }
        }
        self.index_rows();
    }

    /// Loads an edge map given as its set pixels (row-major indices, increasing) of a
    /// `width` x `height` image.
    pub fn load_pixels(&mut self, pixels: &[usize], width: usize, height: usize) {
        self.reset(width, height);
        if width == 0 {
            return;
        }
        for &i in pixels {
            self.mark(i);
        }
        self.index_rows();
    }

    /// Where each row's pixels start in the (sorted) list of set pixels.
    fn index_rows(&mut self) {
        let pw = self.width + 2;
        self.rows.clear();
        let mut j = 0;
        for y in 0..=self.height {
            let bound = (y + 1) * pw;
            j += self.set[j..].partition_point(|&k| k < bound);
            self.rows.push(j);
        }
    }

    /// The x of the set pixels of row `y` from `x0` to `x1` (inclusive), in increasing order;
    /// nothing for a row outside the image.
    pub fn row_pixels(&self, y: i64, x0: i64, x1: i64) -> impl Iterator<Item = i64> + '_ {
        let (row, base) = if y >= 0 && (y as usize) < self.height {
            let y = y as usize;
            (&self.set[self.rows[y]..self.rows[y + 1]], ((y + 1) * (self.width + 2) + 1) as i64)
        } else {
            (&self.set[..0], 0)
        };
        let start = row.partition_point(|&k| (k as i64) < base + x0.max(0));
        row[start..].iter().map(move |&k| k as i64 - base).take_while(move |&x| x <= x1)
    }

    fn reset(&mut self, width: usize, height: usize) {
        self.width = width;
        self.height = height;
        self.grid.clear();
        self.grid.resize((width + 2) * (height + 2), 0);
        self.set.clear();
        self.rows.clear();
    }

    /// Sets the pixel of row-major index `i` (of the unpadded image).
    fn mark(&mut self, i: usize) {
        let k = (i / self.width + 1) * (self.width + 2) + i % self.width + 1;
        self.grid[k] = 1;
        self.set.push(k);
    }

    /// Whether pixel (x, y) is set.
    pub fn is_set(&self, x: i64, y: i64) -> bool {
        x >= 0
            && y >= 0
            && (x as usize) < self.width
            && (y as usize) < self.height
            && self.grid[(y as usize + 1) * (self.width + 2) + x as usize + 1] != 0
    }

    /// Number of set pixels.
    pub fn count(&self) -> usize {
        self.set.len()
    }

    /// Writes the map back, row-major, 255 on set pixels.
    pub fn write_to(&self, out: &mut [u8]) {
        out.fill(0);
        let pw = self.width + 2;
        for &k in &self.set {
            out[(k / pw - 1) * self.width + k % pw - 1] = 255;
        }
    }

    fn steps(&self) -> [isize; 8] {
        let pw = (self.width + 2) as isize;
        NEIGHBOURS.map(|(dx, dy)| dy as isize * pw + dx as isize)
    }

    /// Zhang–Suen thinning in place, by a table of the 256 neighbourhoods. The first two
    /// sub-iterations (one of each rule) visit every set pixel; after them a pixel's verdict
    /// under a rule can change only where a neighbour went since that rule last ran, so each
    /// sub-iteration visits just the neighbours of the pixels the last two removed.
    pub fn thin(&mut self) {
        let pw = (self.width + 2) as isize;
        // P2..P9 clockwise from north.
        let offsets: [isize; 8] = [-pw, -pw + 1, 1, pw + 1, pw, pw - 1, -1, -pw - 1];
        let tables = zhang_suen_tables();
        let mut visit: Vec<usize> = self.set.clone();
        let mut removed_before: Vec<usize> = Vec::new();
        let mut idle = 0;
        let mut pass = 0;
        // Stop after two sub-iterations in a row remove nothing.
        while idle < 2 {
            let table = &tables[pass % 2];
            self.remove.clear();
            for &k in &visit {
                if self.grid[k] == 0 {
                    continue;
                }
                let mut mask = 0usize;
                for (i, &o) in offsets.iter().enumerate() {
                    mask |= (self.grid[(k as isize + o) as usize] as usize) << i;
                }
                if table[mask] {
                    self.remove.push(k);
                }
            }
            for &k in &self.remove {
                self.grid[k] = 0;
            }
            idle = if self.remove.is_empty() { idle + 1 } else { 0 };
            // Next: every set pixel once under each sub-iteration's rule, then the set
            // neighbours of what this and the previous sub-iteration removed.
            visit.clear();
            if pass == 0 {
                let grid = &self.grid;
                visit.extend(self.set.iter().copied().filter(|&k| grid[k] != 0));
            }
            for &k in self.remove.iter().chain(&removed_before) {
                for &o in &offsets {
                    let n = (k as isize + o) as usize;
                    if self.grid[n] != 0 {
                        visit.push(n);
                    }
                }
            }
            crate::sort_indices(&mut visit, &mut self.remove_tmp, self.grid.len());
            visit.dedup();
            std::mem::swap(&mut removed_before, &mut self.remove);
            pass += 1;
        }
        let grid = &self.grid;
        self.set.retain(|&k| grid[k] != 0);
        self.index_rows();
    }

    /// The branch-free curves of the (thinned) map; see [`neat_curves`].
    pub fn curves(&mut self, options: &CurveOptions) -> Vec<Vec<Point2>> {
        let (w, h) = (self.width, self.height);
        if w == 0 || h == 0 {
            return Vec::new();
        }
        let pw = w + 2;
        let step = self.steps();
        let at = |k: usize, i: usize| (k as isize + step[i]) as usize;
        let on = &self.grid;
        // A junction has three or more separate runs of edge pixels around it (the crossing
        // number); an L-shaped step of a digital curve has two neighbours that touch, one run.
        // Usable pixels: set and not junctions.
        self.free.clear();
        self.free.resize(on.len(), false);
        let free = &mut self.free;
        for &k in &self.set {
            let runs = (0..8).filter(|&i| on[at(k, i)] == 0 && on[at(k, (i + 1) % 8)] != 0).count();
            free[k] = runs <= 2;
        }
        let mut chains: Vec<Vec<Point2>> = Vec::new();
        let point = |k: usize| Point2::new((k % pw - 1) as Real, (k / pw - 1) as Real);
        // Ends first, then loops.
        for pass in 0..2 {
            for &start in &self.set {
                if !free[start] || (pass == 0 && (0..8).filter(|&i| free[at(start, i)]).count() > 1) {
                    continue;
                }
                let mut p = point(start);
                let mut chain = vec![p];
                free[start] = false;
                let mut k = start;
                // Prefer 4-neighbours, so that a staircase is walked pixel by pixel. The
                // position follows the steps (no division per pixel).
                while let Some(i) = [0usize, 2, 4, 6, 1, 3, 5, 7].into_iter().find(|&i| free[at(k, i)]) {
                    k = at(k, i);
                    free[k] = false;
                    let (dx, dy) = NEIGHBOURS[i];
                    p = Point2::new(p.x + dx as Real, p.y + dy as Real);
                    chain.push(p);
                }
                chains.push(chain);
            }
        }
        let diag = ((w * w + h * h) as Real).sqrt();
        let min_len = (options.min_length_fraction * diag).max(options.min_length as Real) as usize;
        let mut out = Vec::new();
        for chain in chains {
            // A chain shorter than the shortest curve kept gives no curve: not even its
            // corners are worth finding.
            if chain.len() >= min_len {
                split(chain, options, min_len, &mut out);
            }
        }
        out
    }
}

/// For each sub-iteration of Zhang–Suen, whether a set pixel with neighbourhood mask m (bit i
/// = P(i+2), clockwise from north) is removed.
fn zhang_suen_tables() -> [[bool; 256]; 2] {
    let mut t = [[false; 256]; 2];
    for (pass, table) in t.iter_mut().enumerate() {
        for (m, entry) in table.iter_mut().enumerate() {
            let p: [u8; 8] = std::array::from_fn(|i| ((m >> i) & 1) as u8);
            let b: u8 = p.iter().sum();
            let a = (0..8).filter(|&i| p[i] == 0 && p[(i + 1) % 8] == 1).count();
            let (c1, c2) = if pass == 0 {
                (p[0] * p[2] * p[4], p[2] * p[4] * p[6])
            } else {
                (p[0] * p[2] * p[6], p[0] * p[4] * p[6])
            };
            *entry = (2..=6).contains(&b) && a == 1 && c1 == 0 && c2 == 0;
        }
    }
    t
}

/// Largest RMS distance, pixels, of a closed chain's pixels to its direct fit for the chain
/// to be kept whole.
const CLOSED_RESIDUAL: Real = 0.75;

/// Whether a chain closes on itself (its ends are neighbours) and follows its direct ellipse
/// fit all round: a small hole's rim, whose constant turning the corner test would otherwise
/// cut to pieces (a circle of 6 px radius turns 0.8 rad every 5 px). A closed chain that is
/// not one ellipse — a rounded square, a rim with a shadow's corner — is split as usual.
fn closed_ellipse(chain: &[Point2]) -> bool {
    let (first, last) = (chain[0], chain[chain.len() - 1]);
    if (first.x - last.x).abs() > 1.0 || (first.y - last.y).abs() > 1.0 {
        return false;
    }
    let Ok(conic) = crate::fit::fit_conic_direct(chain) else {
        return false;
    };
    if conic.to_ellipse().is_err() {
        return false;
    }
    crate::fit::rms_residual(&conic, chain) <= CLOSED_RESIDUAL
}

/// Splits a chain of at least `min_len` points at sharp turns and inflections, unless it is a
/// closed ellipse. The pieces of at least `min_len` points go to `out`.
fn split(chain: Vec<Point2>, o: &CurveOptions, min_len: usize, out: &mut Vec<Vec<Point2>>) {
    let k = o.window.max(1);
    if chain.len() < 2 * k + 2 || closed_ellipse(&chain) {
        out.push(chain);
        return;
    }
    // Signed turn at each interior point: the angle from the direction behind to the one
    // ahead, in (−π, π].
    let turn: Vec<Real> = (0..chain.len())
        .map(|i| {
            if i < k || i + k >= chain.len() {
                0.0
            } else {
                let (b, a) = (chain[i] - chain[i - k], chain[i + k] - chain[i]);
                let t = crate::descriptor::turn_fraction(b.x * a.y - b.y * a.x, b.dot(&a)) * std::f64::consts::TAU;
                if t > std::f64::consts::PI {
                    t - std::f64::consts::TAU
                } else {
                    t
                }
            }
        })
        .collect();
    // The turn averaged over ±k points, for the inflection test: single-pixel steps make the
    // raw turn flicker in sign where the curve is nearly straight.
    let smooth: Vec<Real> = (0..chain.len())
        .map(|i| {
            let (lo, hi) = (i.saturating_sub(k).max(k), (i + k).min(chain.len() - 1 - k));
            if lo > hi {
                0.0
            } else {
                turn[lo..=hi].iter().sum::<Real>() / (hi - lo + 1) as Real
            }
        })
        .collect();
    let mut cuts = Vec::new();
    let mut last_sign = 0.0;
    let mut i = k;
    while i + k < chain.len() {
        let t = turn[i];
        if t.abs() > o.max_turn {
            // Cut at the sharpest point of this turn.
            let mut j = i;
            while j + 1 + k < chain.len() && turn[j + 1].abs() > turn[j].abs() {
                j += 1;
            }
            cuts.push(j);
            // Resume where the smoothed turn no longer sees the corner, whose sign says nothing
            // about the bending of the next piece.
            last_sign = 0.0;
            i = j + 2 * k + 1;
            continue;
        }
        if smooth[i].abs() > o.inflection_turn {
            let s = smooth[i].signum();
            if last_sign != 0.0 && s != last_sign {
                cuts.push(i);
            }
            last_sign = s;
        }
        i += 1;
    }
    if cuts.is_empty() {
        out.push(chain);
        return;
    }
    let mut start = 0;
    for c in cuts.into_iter().chain([chain.len()]) {
        if c >= start + min_len.max(1) {
            out.push(chain[start..c].to_vec());
        }
        start = c + 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::draw_filled;
    use binpick_core::Ellipse;

    /// Zhang–Suen as the paper writes it: whole-image sub-iterations until nothing changes.
    fn reference_thin(img: &mut GrayImage) {
        let (w, h) = (img.width() as i64, img.height() as i64);
        let at = |img: &GrayImage, x: i64, y: i64| -> u8 {
            (x >= 0 && y >= 0 && x < w && y < h && img.get_pixel(x as u32, y as u32)[0] > 0) as u8
        };
        loop {
            let mut changed = false;
            for pass in 0..2 {
                let mut remove = Vec::new();
                for y in 0..h {
                    for x in 0..w {
                        if at(img, x, y) == 0 {
                            continue;
                        }
                        let p = [
                            at(img, x, y - 1),
                            at(img, x + 1, y - 1),
                            at(img, x + 1, y),
                            at(img, x + 1, y + 1),
                            at(img, x, y + 1),
                            at(img, x - 1, y + 1),
                            at(img, x - 1, y),
                            at(img, x - 1, y - 1),
                        ];
                        let b: u8 = p.iter().sum();
                        let a = (0..8).filter(|&i| p[i] == 0 && p[(i + 1) % 8] == 1).count();
                        let (c1, c2) = if pass == 0 {
                            (p[0] * p[2] * p[4], p[2] * p[4] * p[6])
                        } else {
                            (p[0] * p[2] * p[6], p[0] * p[4] * p[6])
                        };
                        if (2..=6).contains(&b) && a == 1 && c1 == 0 && c2 == 0 {
                            remove.push((x as u32, y as u32));
                        }
                    }
                }
                changed |= !remove.is_empty();
                for (x, y) in remove {
                    img.put_pixel(x, y, image::Luma([0]));
                }
            }
            if !changed {
                break;
            }
        }
    }

    #[test]
    fn thinning_matches_the_whole_image_algorithm() {
        // Thick blobs, crossing rims and noise: every kind of neighbourhood.
        let mut state = 99u32;
        let img = GrayImage::from_fn(160, 120, |x, y| {
            state = state.wrapping_mul(1664525).wrapping_add(1013904223);
            let (dx, dy) = (x as f64 - 70.0, y as f64 - 60.0);
            let r = (dx * dx + dy * dy).sqrt();
            let ring = (r - 40.0).abs() < 3.0 || ((x as f64 - 110.0).hypot(dy) - 25.0).abs() < 2.0;
            let blob = x > 10 && x < 30 && y > 80 && y < 110;
            image::Luma([if ring || blob || (state >> 28) == 0 { 255 } else { 0 }])
        });
        let (mut ours, mut theirs) = (img.clone(), img);
        thin(&mut ours);
        reference_thin(&mut theirs);
        assert_eq!(ours, theirs);
    }

    #[test]
    fn thinning_makes_one_pixel_lines() {
        let mut img = GrayImage::new(20, 9);
        for x in 2..18 {
            for y in 3..6 {
                img.put_pixel(x, y, image::Luma([255]));
            }
        }
        thin(&mut img);
        for x in 4..16 {
            let n = (0..9).filter(|&y| img.get_pixel(x, y)[0] > 0).count();
            assert_eq!(n, 1, "column {x}");
        }
    }

    #[test]
    fn an_ellipse_edge_is_one_curve_on_the_ellipse() {
        let mut img = GrayImage::from_pixel(200, 160, image::Luma([40]));
        let e = Ellipse::new(100.0, 80.0, 60.0, 35.0, 0.5).unwrap();
        draw_filled(&mut img, &e, 200);
        let mut edges = crate::edges::edge_map(&img, &Default::default()).unwrap();
        thin(&mut edges);
        let curves = neat_curves(&edges, &CurveOptions::default());
        let total: usize = curves.iter().map(|c| c.len()).sum();
        assert!(total as f64 > 0.8 * e.perimeter(), "{total} px of {}", e.perimeter());
        for c in &curves {
            for p in c {
                assert!(e.sampson_distance(p) < 1.5, "{p} is {} px off", e.sampson_distance(p));
            }
        }
        assert!(curves.len() <= 3, "{} curves", curves.len());
    }

    #[test]
    fn crossing_circles_split_at_the_crossings() {
        let mut img = GrayImage::from_pixel(240, 160, image::Luma([30]));
        let a = Ellipse::circle(90.0, 80.0, 50.0).unwrap();
        let b = Ellipse::circle(150.0, 80.0, 50.0).unwrap();
        draw_filled(&mut img, &a, 120);
        draw_filled(&mut img, &b, 220);
        let mut edges = crate::edges::edge_map(&img, &Default::default()).unwrap();
        thin(&mut edges);
        let curves = neat_curves(&edges, &CurveOptions::default());
        // Every curve lies on one circle: none runs from one to the other through a crossing.
        let (mut len_a, mut len_b) = (0, 0);
        for c in &curves {
            let on_a = c.iter().all(|p| a.sampson_distance(p) < 2.0);
            let on_b = c.iter().all(|p| b.sampson_distance(p) < 2.0);
            assert!(on_a || on_b, "a curve of {} px mixes the circles", c.len());
            if on_a {
                len_a += c.len();
            } else {
                len_b += c.len();
            }
        }
        // b is drawn on top and shows whole; a shows the two thirds outside b.
        assert!(len_b as f64 > 0.8 * b.perimeter(), "b: {len_b} px");
        assert!(len_a as f64 > 0.5 * a.perimeter() * 2.0 / 3.0, "a: {len_a} px");
    }

    #[test]
    fn a_wave_splits_at_its_inflections() {
        // y = 40 + 15 sin(x / 15): inflections every 47 px.
        let mut img = GrayImage::new(200, 80);
        for x in 0..200u32 {
            let y = 40.0 + 15.0 * (x as f64 / 15.0).sin();
            img.put_pixel(x, y.round() as u32, image::Luma([255]));
            let y2 = 40.0 + 15.0 * ((x as f64 + 0.5) / 15.0).sin();
            img.put_pixel(x, y2.round() as u32, image::Luma([255]));
        }
        thin(&mut img);
        let curves = neat_curves(&img, &CurveOptions::default());
        assert!(curves.len() >= 3, "{} curves", curves.len());
        for c in &curves {
            // Each piece bends one way: its points stay on one side of its chord.
            let (a, b) = (c[0], c[c.len() - 1]);
            let side = |p: &Point2| (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x);
            let pos = c.iter().filter(|p| side(p) > 1.5 * (b - a).norm()).count();
            let neg = c.iter().filter(|p| side(p) < -1.5 * (b - a).norm()).count();
            assert!(pos == 0 || neg == 0, "curve of {} px bends both ways", c.len());
        }
    }

    #[test]
    fn row_pixels_lists_a_rows_set_pixels_in_a_range() {
        let mut state = 5u32;
        let img = GrayImage::from_fn(37, 23, |_, _| {
            state = state.wrapping_mul(1664525).wrapping_add(1013904223);
            image::Luma([if (state >> 29) == 0 { 255 } else { 0 }])
        });
        let mut b = CurveBuffers::default();
        b.load(img.as_raw(), 37, 23);
        for y in -2..26i64 {
            for (x0, x1) in [(-5, 40), (0, 36), (3, 17), (20, 19), (36, 36)] {
                let ours: Vec<i64> = b.row_pixels(y, x0, x1).collect();
                let theirs: Vec<i64> = (x0..=x1).filter(|&x| b.is_set(x, y)).collect();
                assert_eq!(ours, theirs, "row {y}, {x0}..={x1}");
            }
        }
        b.thin();
        for y in 0..23 {
            let ours: Vec<i64> = b.row_pixels(y, 0, 36).collect();
            let theirs: Vec<i64> = (0..37).filter(|&x| b.is_set(x, y)).collect();
            assert_eq!(ours, theirs, "thinned row {y}");
        }
    }
}
