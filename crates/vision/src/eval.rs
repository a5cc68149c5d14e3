//! Scoring a detector against ground truth: the field's usual matching of ellipses.
//!
//! A detection matches a true ellipse when the IoU of the filled ellipses is at least
//! `min_iou` (0.8 by convention). Matching is greedy: all (truth, detection) pairs at or above
//! the threshold, highest IoU first, each truth and each detection used once. True ellipses
//! marked "don't care" (for instance more than 30 % occluded) count neither way: a detection
//! matching one is not a false positive, and missing one is not a false negative.

use binpick_core::{Ellipse, Real};

/// Counts of a matching, with precision, recall and F.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MatchCounts {
    /// Detections matched to a true ellipse that counts.
    pub true_positives: usize,
    /// Detections matched to nothing (nor to a "don't care" ellipse).
    pub false_positives: usize,
    /// True ellipses that count and were not matched.
    pub false_negatives: usize,
}

impl MatchCounts {
    /// TP / (TP + FP); 1 when nothing was detected.
    pub fn precision(&self) -> Real {
        let d = self.true_positives + self.false_positives;
        if d == 0 {
            1.0
        } else {
            self.true_positives as Real / d as Real
        }
    }

    /// TP / (TP + FN); 1 when there was nothing to find.
    pub fn recall(&self) -> Real {
        let d = self.true_positives + self.false_negatives;
        if d == 0 {
            1.0
        } else {
            self.true_positives as Real / d as Real
        }
    }

    /// F = 2PR / (P + R).
    pub fn f_score(&self) -> Real {
        let (p, r) = (self.precision(), self.recall());
        if p + r == 0.0 {
            0.0
        } else {
            2.0 * p * r / (p + r)
        }
    }
}

impl std::ops::AddAssign for MatchCounts {
    fn add_assign(&mut self, o: Self) {
        self.true_positives += o.true_positives;
        self.false_positives += o.false_positives;
        self.false_negatives += o.false_negatives;
    }
}

/// Greedy matching (module docs). `truth` pairs each true ellipse with whether it counts
/// (`false`: "don't care").
pub fn match_ellipses(truth: &[(Ellipse, bool)], detected: &[Ellipse], min_iou: Real) -> MatchCounts {
    let mut pairs = Vec::new();
    for (i, (t, _)) in truth.iter().enumerate() {
        for (j, d) in detected.iter().enumerate() {
            // Cheap rejection: IoU ≥ 0.5 needs the centres within the larger semi-major axis.
            if (t.center() - d.center()).norm() > t.a.max(d.a) {
                continue;
            }
            let iou = t.iou(d);
            if iou >= min_iou {
                pairs.push((iou, i, j));
            }
        }
    }
    pairs.sort_by(|a, b| b.0.total_cmp(&a.0));
    let (mut t_used, mut d_used) = (vec![false; truth.len()], vec![false; detected.len()]);
    let mut counts = MatchCounts::default();
    for (_, i, j) in pairs {
        if t_used[i] || d_used[j] {
            continue;
        }
        t_used[i] = true;
        d_used[j] = true;
        if truth[i].1 {
            counts.true_positives += 1;
        }
    }
    counts.false_positives = d_used.iter().filter(|u| !**u).count();
    counts.false_negatives = truth.iter().zip(&t_used).filter(|((_, counts), used)| *counts && !**used).count();
    counts
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn greedy_matching_counts() {
        let a = Ellipse::circle(0.0, 0.0, 10.0).unwrap();
        let b = Ellipse::circle(50.0, 0.0, 10.0).unwrap();
        let c = Ellipse::circle(100.0, 0.0, 10.0).unwrap();
        let near_a = Ellipse::circle(0.5, 0.0, 10.0).unwrap();
        let far = Ellipse::circle(200.0, 0.0, 10.0).unwrap();
        // a found twice (one is a false positive), b missed, c don't care and found.
        let m = match_ellipses(&[(a, true), (b, true), (c, false)], &[near_a, a, c, far], 0.8);
        assert_eq!(m, MatchCounts { true_positives: 1, false_positives: 2, false_negatives: 1 });
        // The don't-care match counts neither way: P = 1/3, R = 1/2, F = 0.4.
        assert!((m.precision() - 1.0 / 3.0).abs() < 1e-12);
        assert!((m.recall() - 0.5).abs() < 1e-12);
        assert!((m.f_score() - 0.4).abs() < 1e-12);
        assert_eq!(match_ellipses(&[], &[], 0.8).f_score(), 1.0);
    }
}
