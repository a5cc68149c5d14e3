//! Calibration boards: their patterns, grids and the positions of their points.
//!
//! Conventions (OpenCV's, so that grids and point orders carry over): the board frame has x
//! along the grid's columns, y along its rows and z into the board, so that a board seen from
//! its printed side has z pointing away from the camera; the first point is at the origin.
//! - **Chessboard** `cols x rows` counts the *inner* corners, where four squares meet; the
//!   board has `(cols + 1) x (rows + 1)` squares and the square just outside the first corner
//!   (`x, y ∈ [−s, 0]`) is black.
//! - **Circles** `cols x rows`: dark dots at `(i s, j s)`.
//! - **Asymmetric circles** `cols x rows` (OpenCV's `CALIB_CB_ASYMMETRIC_GRID`): row `j` holds
//!   `cols` dots at `((2 i + j mod 2) s, j s)`; neighbouring dots are `s √2` apart along the
//!   diagonals.
//!
//! Points are ordered row by row (`index = j cols + i`).

use binpick_core::{Point2, Point3, Real};

use crate::error::{CalibError, Result};

/// The printed pattern of a board.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Pattern {
    /// Black and white squares; the points are the inner corners.
    Chessboard,
    /// Dark dots on a square grid.
    Circles,
    /// Dark dots on OpenCV's asymmetric grid (alternate rows shifted by half a period).
    AsymmetricCircles,
}

impl Pattern {
    /// The pattern's name on the command line (`chessboard`, `circles`, `asymmetric-circles`).
    pub fn name(self) -> &'static str {
        match self {
            Pattern::Chessboard => "chessboard",
            Pattern::Circles => "circles",
            Pattern::AsymmetricCircles => "asymmetric-circles",
        }
    }

    /// Parses [`Self::name`].
    ///
    /// # Errors
    /// [`CalibError::Unparsable`] naming the accepted names.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "chessboard" => Ok(Pattern::Chessboard),
            "circles" => Ok(Pattern::Circles),
            "asymmetric-circles" | "acircles" => Ok(Pattern::AsymmetricCircles),
            _ => Err(CalibError::Unparsable {
                what: "pattern",
                text: s.into(),
                why: "expected chessboard, circles or asymmetric-circles".into(),
            }),
        }
    }

    /// Whether the board's points are dot centres (which need the perspective-bias correction).
    pub fn is_circles(self) -> bool {
        !matches!(self, Pattern::Chessboard)
    }
}

/// A calibration board.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Board {
    /// The pattern.
    pub pattern: Pattern,
    /// Points per row.
    pub cols: usize,
    /// Rows of points.
    pub rows: usize,
    /// The grid's period, metres: the square's side, or the dots' spacing (see the module docs).
    pub spacing: Real,
    /// The dots' radius, metres (circle patterns); `None` when unknown, in which case the
    /// calibration measures it from the images.
    pub radius: Option<Real>,
}

impl Board {
    /// A board, validated.
    ///
    /// # Errors
    /// [`CalibError::InvalidParameter`] for a grid under 2 (3 for chessboards) points a side or
    /// over 1000 points, a spacing that is not finite and > 0, or a radius not under half the
    /// dots' spacing.
    pub fn new(pattern: Pattern, cols: usize, rows: usize, spacing: Real, radius: Option<Real>) -> Result<Self> {
        let min = if pattern == Pattern::Chessboard { 3 } else { 2 };
        for (name, v) in [("cols", cols), ("rows", rows)] {
            if v < min {
                return Err(CalibError::InvalidParameter {
                    name,
                    value: v as f64,
                    reason: "the grid needs at least 3 points a side (2 for circle grids)",
                });
            }
        }
        if cols * rows > 1000 {
            return Err(CalibError::InvalidParameter {
                name: "grid",
                value: (cols * rows) as f64,
                reason: "more than 1000 points",
            });
        }
        if !(spacing.is_finite() && spacing > 0.0) {
            return Err(CalibError::InvalidParameter {
                name: "spacing",
                value: spacing,
                reason: "must be finite and > 0",
            });
        }
        if let Some(r) = radius {
            let nearest =
                if pattern == Pattern::AsymmetricCircles { spacing * std::f64::consts::SQRT_2 } else { spacing };
            if !(r.is_finite() && r > 0.0 && r < 0.5 * nearest) {
                return Err(CalibError::InvalidParameter {
                    name: "radius",
                    value: r,
                    reason: "must be > 0 and under half the distance between neighbouring dots",
                });
            }
        }
        Ok(Self { pattern, cols, rows, spacing, radius })
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.cols * self.rows
    }

    /// Whether the board has no points (never, for a validated board).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The lattice coordinates `(u, v)` of point `index` in units of the spacing: the point is
    /// at `(u s, v s, 0)` in the board frame.
    pub fn lattice(&self, index: usize) -> (i32, i32) {
        let (i, j) = ((index % self.cols) as i32, (index / self.cols) as i32);
        match self.pattern {
            Pattern::Chessboard | Pattern::Circles => (i, j),
            Pattern::AsymmetricCircles => (2 * i + j % 2, j),
        }
    }

    /// The points in the board frame, metres, row by row.
    pub fn object_points(&self) -> Vec<Point3> {
        (0..self.len())
            .map(|k| {
                let (u, v) = self.lattice(k);
                Point3::new(u as Real * self.spacing, v as Real * self.spacing, 0.0)
            })
            .collect()
    }

    /// The points' plane coordinates (x, y), metres.
    pub fn plane_points(&self) -> Vec<Point2> {
        self.object_points().iter().map(|p| Point2::new(p.x, p.y)).collect()
    }

    /// The board's printed extent in the board frame, metres: `(x0, y0, x1, y1)`, including
    /// the outer squares of a chessboard and a dot's radius plus one spacing of margin.
    pub fn extent(&self) -> (Real, Real, Real, Real) {
        let s = self.spacing;
        let (mut x1, mut y1) = (0.0_f64, 0.0_f64);
        for k in 0..self.len() {
            let (u, v) = self.lattice(k);
            x1 = x1.max(u as Real * s);
            y1 = y1.max(v as Real * s);
        }
        (-s, -s, x1 + s, y1 + s)
    }

    /// The reflectance of the printed board at plane point `(x, y)` (board frame, metres):
    /// 0 for black ink, 1 for white paper; `None` off the board (its white margin included).
    ///
    /// The margin is one spacing wide around the pattern's extent (what detectors need to see
    /// the outer squares' edges).
    pub fn reflectance(&self, x: Real, y: Real) -> Option<Real> {
        let s = self.spacing;
        let (x0, y0, x1, y1) = self.extent();
        if x < x0 - s || y < y0 - s || x > x1 + s || y > y1 + s {
            return None;
        }
        match self.pattern {
            Pattern::Chessboard => {
                if x < x0 || y < y0 || x > x1 || y > y1 {
                    return Some(1.0);
                }
                let (a, b) = ((x / s).floor() as i64, (y / s).floor() as i64);
                Some(if (a + b).rem_euclid(2) == 0 { 0.0 } else { 1.0 })
            }
            Pattern::Circles | Pattern::AsymmetricCircles => {
                let r = self.dot_radius();
                // The nearest dot: round to the lattice, then check the parity of the
                // asymmetric grid's rows.
                let (u, v) = ((x / s).round() as i64, (y / s).round() as i64);
                let mut best = Real::INFINITY;
                for dv in -1..=1 {
                    for du in -1..=1 {
                        let (uu, vv) = (u + du, v + dv);
                        if !self.has_point(uu, vv) {
                            continue;
                        }
                        let d = ((x - uu as Real * s).powi(2) + (y - vv as Real * s).powi(2)).sqrt();
                        best = best.min(d);
                    }
                }
                Some(if best <= r { 0.0 } else { 1.0 })
            }
        }
    }

    /// The dots' radius: the given one, or a quarter of the nearest-neighbour distance.
    pub fn dot_radius(&self) -> Real {
        self.radius.unwrap_or(match self.pattern {
            Pattern::AsymmetricCircles => 0.25 * self.spacing * std::f64::consts::SQRT_2,
            _ => 0.25 * self.spacing,
        })
    }

    /// Whether lattice position `(u, v)` holds a point of the board.
    pub fn has_point(&self, u: i64, v: i64) -> bool {
        if v < 0 || v >= self.rows as i64 || u < 0 {
            return false;
        }
        match self.pattern {
            Pattern::Chessboard | Pattern::Circles => u < self.cols as i64,
            Pattern::AsymmetricCircles => (u - v % 2) % 2 == 0 && (u - v % 2) / 2 < self.cols as i64 && u >= v % 2,
        }
    }
}

/// Parses a grid `CxR` (e.g. `9x6`).
///
/// # Errors
/// [`CalibError::Unparsable`] when the text is not two positive integers joined by `x`.
pub fn parse_grid(s: &str) -> Result<(usize, usize)> {
    let bad = |why: String| CalibError::Unparsable { what: "grid", text: s.into(), why };
    let (c, r) = s.split_once(['x', 'X']).ok_or_else(|| bad("expected COLSxROWS, e.g. 9x6".into()))?;
    let c: usize = c.trim().parse().map_err(|_| bad(format!("`{c}` is not a count")))?;
    let r: usize = r.trim().parse().map_err(|_| bad(format!("`{r}` is not a count")))?;
    if c == 0 || r == 0 {
        return Err(bad("counts must be > 0".into()));
    }
    Ok((c, r))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn asymmetric_grid_is_opencvs() {
        let b = Board::new(Pattern::AsymmetricCircles, 4, 11, 0.02, None).unwrap();
        let p = b.object_points();
        assert_eq!(p.len(), 44);
        // OpenCV: (2 j + i % 2) s, i s for row i, column j.
        assert!((p[0].x - 0.0).abs() < 1e-12 && (p[4].x - 0.02).abs() < 1e-12 && (p[4].y - 0.02).abs() < 1e-12);
        assert!((p[5].x - 0.06).abs() < 1e-12);
        for k in 0..b.len() {
            let (u, v) = b.lattice(k);
            assert!(b.has_point(u as i64, v as i64), "{k}");
        }
        assert!(!b.has_point(1, 0) && !b.has_point(0, 1) && !b.has_point(8, 0) && b.has_point(7, 1));
    }

    #[test]
    fn chessboard_colours() {
        let b = Board::new(Pattern::Chessboard, 9, 6, 0.025, None).unwrap();
        assert_eq!(b.reflectance(-0.01, -0.01), Some(0.0));
        assert_eq!(b.reflectance(0.01, -0.01), Some(1.0));
        assert_eq!(b.reflectance(0.01, 0.01), Some(0.0));
        assert_eq!(b.reflectance(-0.03, 0.01), Some(1.0), "margin");
        assert_eq!(b.reflectance(-0.06, 0.01), None);
    }

    #[test]
    fn bad_boards() {
        assert!(Board::new(Pattern::Chessboard, 2, 6, 0.02, None).is_err());
        assert!(Board::new(Pattern::Circles, 4, 4, f64::NAN, None).is_err());
        assert!(Board::new(Pattern::Circles, 4, 4, 0.02, Some(0.011)).is_err());
        assert!(parse_grid("9x6") == Ok((9, 6)) && parse_grid("9*6").is_err() && parse_grid("0x3").is_err());
    }
}
