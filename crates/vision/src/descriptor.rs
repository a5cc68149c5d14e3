//! The seven-parameter curve descriptor of the pistons paper (§2.1(b)) and the tests of §2.2
//! that decide whether two curves may belong to one ellipse.
//!
//! `CG = [x, y, a, b, φ, θ1, θ2]`: the curve's directly fitted ellipse plus the directions, seen
//! from the ellipse's centre, of the curve's first and last points. From them binpick keeps:
//! - **directions**: which of the eight 45° sectors around the centre the curve's points fall in
//!   (sector k spans [k·45°, (k+1)·45°) from +x towards +y, in the fitted ellipse's own frame so
//!   that the sectors do not depend on its tilt);
//! - **integrity**: the fraction of the ellipse's parameter range the curve covers (64 bins;
//!   the stretch between two neighbouring pixels of a chain counts as covered, so that a small
//!   rim, with fewer pixels than bins, covers what it spans).
//!
//! Where the paper is unclear: its complementarity measure (eq. 3) is read as the overlap of two
//! curves' direction sets, |Dᵢ ∩ Dⱼ| / |Dᵢ ∪ Dⱼ| — 0 for curves on disjoint sides of the ellipse,
//! 1 for curves on the same side — and two curves are complementary when it is at most β.
//! The size test (eqs. 1–2) compares a with a and b with b when the two fitted ellipses have
//! similar orientations, and crosswise otherwise (the same ellipse can be fitted as (a, b, φ) or
//! (b, a, φ + π/2)); binpick requires each ratio of the smaller to the larger to exceed η (one
//! threshold in (0, 1), where the paper's η0 < ratio < η1 brackets the same ratio both ways).

use binpick_core::{Ellipse, Point2, Real};

use crate::error::VisionError;
use crate::fit::fit_ellipse_direct;

/// Farthest apart, pixels, two successive points of a curve that are neighbours along one
/// chain (8-neighbours lie within √2; a joint group's curves meet end to start farther off).
const NEIGHBOUR_GAP: Real = 2.0;

/// A fitted curve with its orientation with respect to the ellipse centre.
#[derive(Debug, Clone, PartialEq)]
pub struct CurveDescriptor {
    /// The directly fitted ellipse.
    pub ellipse: Ellipse,
    /// Direction of the curve's first point from the centre, radians in [0, 2π), image frame.
    pub theta1: Real,
    /// Direction of the curve's last point from the centre, radians in [0, 2π), image frame.
    pub theta2: Real,
    /// The 45° sectors (in the ellipse's frame) that the curve's points fall in.
    pub directions: [bool; 8],
    /// Fraction of the ellipse's parameter range covered by the curve, in [0, 1].
    pub integrity: Real,
    /// Which of 64 equal bins of the ellipse's parameter range the curve covers (bit k: bin k).
    pub bins: u64,
}

fn angle_from(c: &Point2, p: &Point2) -> Real {
    (p.y - c.y).atan2(p.x - c.x).rem_euclid(std::f64::consts::TAU)
}

/// atan2(y, x) as a fraction of a full turn in [0, 1), to within 2e-6 of a turn (1.2e-5
/// rad): binning and turn tests need no more, and the library's atan2 cost a curve's
/// description more than everything else in it.
pub(crate) fn turn_fraction(y: Real, x: Real) -> Real {
    let (ax, ay) = (x.abs(), y.abs());
    if ax == 0.0 && ay == 0.0 {
        return 0.0;
    }
    // atan of the ratio in [0, 1] (a minimax polynomial), then the octant.
    let (r, swap) = if ay > ax { (ax / ay, true) } else { (ay / ax, false) };
    let r2 = r * r;
    let mut t = r * (0.999_866 + r2 * (-0.330_299_5 + r2 * (0.180_141 + r2 * (-0.085_133 + r2 * 0.020_835_1))));
    if swap {
        t = std::f64::consts::FRAC_PI_2 - t;
    }
    if x < 0.0 {
        t = std::f64::consts::PI - t;
    }
    if y < 0.0 {
        t = std::f64::consts::TAU - t;
    }
    (t / std::f64::consts::TAU).min(1.0 - 1e-12)
}

impl CurveDescriptor {
    /// Fits a curve and describes it.
    ///
    /// # Errors
    /// The fit's errors.
    pub fn new(curve: &[Point2]) -> Result<Self, VisionError> {
        let ellipse = fit_ellipse_direct(curve)?;
        Ok(Self::of(&ellipse, curve))
    }

    /// Describes a curve against a given ellipse.
    pub fn of(ellipse: &Ellipse, curve: &[Point2]) -> Self {
        let c = ellipse.center();
        let (sin, cos) = ellipse.angle.sin_cos();
        let (ia, ib) = (1.0 / ellipse.a, 1.0 / ellipse.b);
        let mut directions = [false; 8];
        let mut bins = 0u64;
        let mut previous: Option<(Point2, Real)> = None;
        for p in curve {
            // The point's parameter t (as Ellipse::parameter_of), as a fraction of a turn.
            let (dx, dy) = (p.x - c.x, p.y - c.y);
            let turn = turn_fraction((-sin * dx + cos * dy) * ib, (cos * dx + sin * dy) * ia);
            directions[((turn * 8.0) as usize).min(7)] = true;
            bins |= 1 << ((turn * 64.0) as usize).min(63);
            // The stretch between two neighbouring pixels of a chain is covered too: a small
            // ellipse's rim has fewer pixels than there are bins (a dot of 3 px radius has about
            // 20), and counting only the pixels' own bins would cap its integrity at 20/64.
            if let Some((_, last)) = previous.filter(|(q, _)| (p - q).norm_squared() <= NEIGHBOUR_GAP * NEIGHBOUR_GAP) {
                let step = (turn - last + 0.5).rem_euclid(1.0) - 0.5;
                if step.abs() < 0.25 {
                    let (from, to) = if step >= 0.0 { (last, last + step) } else { (turn, turn - step) };
                    let mut k = (from * 64.0).floor() as i64;
                    while (k as Real) < to * 64.0 {
                        let bin = k.rem_euclid(64) as usize;
                        bins |= 1 << bin;
                        directions[bin / 8] = true;
                        k += 1;
                    }
                }
            }
            previous = Some((*p, turn));
        }
        let (first, last) = (curve.first().copied().unwrap_or(c), curve.last().copied().unwrap_or(c));
        Self {
            ellipse: *ellipse,
            theta1: angle_from(&c, &first),
            theta2: angle_from(&c, &last),
            directions,
            integrity: bins.count_ones() as Real / 64.0,
            bins,
        }
    }

    /// Number of sectors the curve covers.
    pub fn effective_directions(&self) -> usize {
        self.directions.iter().filter(|d| **d).count()
    }
}

/// Overlap of two curves' direction sets, |Dᵢ ∩ Dⱼ| / |Dᵢ ∪ Dⱼ| (0 when either is empty).
pub fn direction_overlap(a: &CurveDescriptor, b: &CurveDescriptor) -> Real {
    let inter = (0..8).filter(|&k| a.directions[k] && b.directions[k]).count();
    let union = (0..8).filter(|&k| a.directions[k] || b.directions[k]).count();
    if union == 0 {
        0.0
    } else {
        inter as Real / union as Real
    }
}

/// Whether two fitted ellipses are alike in size (eqs. 1–2; module docs): every compared ratio
/// of axes, smaller over larger, is above `eta`.
pub fn similar_size(a: &Ellipse, b: &Ellipse, eta: Real) -> bool {
    let ratio = |x: Real, y: Real| x.min(y) / x.max(y);
    let d = (a.angle - b.angle).rem_euclid(std::f64::consts::PI);
    let crossed = d > std::f64::consts::FRAC_PI_4 && d < 3.0 * std::f64::consts::FRAC_PI_4;
    // A near-circle's orientation means nothing: compare both ways and keep the better.
    let straight = ratio(a.a, b.a) > eta && ratio(a.b, b.b) > eta;
    let cross = ratio(a.a, b.b) > eta && ratio(a.b, b.a) > eta;
    let round = a.b / a.a > 0.95 || b.b / b.a > 0.95;
    if round {
        straight || cross
    } else if crossed {
        cross
    } else {
        straight
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arc(e: &Ellipse, t0: Real, t1: Real, n: usize) -> Vec<Point2> {
        (0..n).map(|k| e.point_at(t0 + (t1 - t0) * k as Real / (n - 1) as Real)).collect()
    }

    #[test]
    fn arcs_on_opposite_sides_are_complementary() {
        let e = Ellipse::new(300.0, 200.0, 80.0, 50.0, 0.4).unwrap();
        let pi = std::f64::consts::PI;
        let top = CurveDescriptor::new(&arc(&e, 0.1, pi - 0.1, 60)).unwrap();
        let bottom = CurveDescriptor::new(&arc(&e, pi + 0.1, 2.0 * pi - 0.1, 60)).unwrap();
        assert!((top.integrity - 0.5).abs() < 0.06, "{}", top.integrity);
        assert_eq!(top.effective_directions(), 4);
        assert_eq!(direction_overlap(&top, &bottom), 0.0);
        assert_eq!(direction_overlap(&top, &top), 1.0);
        let full = CurveDescriptor::new(&arc(&e, 0.0, 2.0 * pi * 0.999, 200)).unwrap();
        assert!(full.integrity > 0.98);
        // θ1 and θ2 are the directions of the ends from the centre.
        let p0 = e.point_at(0.1);
        assert!((top.theta1 - (p0.y - 200.0).atan2(p0.x - 300.0).rem_euclid(2.0 * pi)).abs() < 1e-6);
    }

    #[test]
    fn a_small_rims_integrity_counts_the_stretches_between_its_pixels() {
        // The rim of a dot of 3.2 px radius, as an 8-connected chain of 20 pixels: fewer pixels
        // than the 64 bins, yet it closes on itself.
        let e = Ellipse::new(50.0, 40.0, 3.2, 3.2, 0.0).unwrap();
        let pi = std::f64::consts::PI;
        let rim: Vec<Point2> =
            arc(&e, 0.0, 2.0 * pi * 0.95, 20).iter().map(|p| Point2::new(p.x.round(), p.y.round())).collect();
        let d = CurveDescriptor::of(&e, &rim);
        assert!(d.integrity > 0.9, "{}", d.integrity);
        assert_eq!(d.effective_directions(), 8);
        // Half of it covers half, and two arcs far apart do not fill the gap between them.
        let half = CurveDescriptor::of(&e, &rim[..10]);
        assert!((half.integrity - 0.5).abs() < 0.08, "{}", half.integrity);
        let ends: Vec<Point2> = [&rim[..3], &rim[10..13]].concat();
        let two = CurveDescriptor::of(&e, &ends);
        assert!(two.integrity < 0.3, "{}", two.integrity);
    }

    #[test]
    fn turn_fraction_is_atan2() {
        for k in 0..3600 {
            let t = k as Real * 0.1f64.to_radians() + 1e-4;
            for r in [0.3, 1.0, 250.0] {
                let want = t.rem_euclid(std::f64::consts::TAU) / std::f64::consts::TAU;
                let got = turn_fraction(r * t.sin(), r * t.cos());
                let d = (got - want).abs();
                assert!(d.min(1.0 - d) < 2e-6, "t {t}: {got} vs {want}");
            }
        }
        assert_eq!(turn_fraction(0.0, 0.0), 0.0);
    }

    #[test]
    fn size_similarity_handles_swapped_axes() {
        let a = Ellipse::new(0.0, 0.0, 50.0, 30.0, 0.1).unwrap();
        assert!(similar_size(&a, &Ellipse::new(0.0, 0.0, 52.0, 29.0, 0.15).unwrap(), 0.85));
        // The same ellipse fitted as (b, a, φ + π/2) is normalised by Ellipse::new, and a
        // genuinely crossed one with matching axes still matches crosswise.
        assert!(similar_size(
            &a,
            &Ellipse::new(0.0, 0.0, 30.0, 50.0, 0.1 + std::f64::consts::FRAC_PI_2).unwrap(),
            0.85
        ));
        assert!(!similar_size(&a, &Ellipse::new(0.0, 0.0, 80.0, 30.0, 0.1).unwrap(), 0.85));
    }
}
