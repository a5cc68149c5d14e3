//! Scoring localisation results against ground truth: ADD-S (the average distance from each
//! model point of one pose to the nearest model point of the other — BOP's measure for parts
//! with symmetries) and greedy matching of returned poses to true instances.

use binpick_core::{Pose, Real};
use kiddo::SquaredEuclidean;

use crate::model::Model;

/// ADD-S between two poses of the model, metres.
pub fn add_s(model: &Model, estimate: &Pose, truth: &Pose) -> Real {
    let rel = truth.inverse() * estimate;
    let sum: Real = model
        .points
        .iter()
        .map(|p| {
            let q = rel * p;
            model.tree.nearest_one::<SquaredEuclidean>(&[q.x, q.y, q.z]).distance.sqrt()
        })
        .sum();
    sum / model.points.len() as Real
}

/// The outcome of matching returned poses to true instances.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseMatches {
    /// For each returned pose, the true instance it matched (ADD-S below the threshold).
    pub matched: Vec<Option<usize>>,
    /// ADD-S of each match, metres.
    pub add_s: Vec<Option<Real>>,
}

/// Greedy matching, returned poses in order: each takes the unused true instance with the
/// smallest ADD-S if that is below `threshold` (BOP: 0.1 × diameter).
pub fn match_poses(model: &Model, returned: &[Pose], truth: &[Pose], threshold: Real) -> PoseMatches {
    let mut used = vec![false; truth.len()];
    let mut matched = Vec::with_capacity(returned.len());
    let mut dist = Vec::with_capacity(returned.len());
    for r in returned {
        let centre = r * model.centre;
        let best = truth
            .iter()
            .enumerate()
            .filter(|(k, t)| !used[*k] && ((*t * model.centre) - centre).norm() < model.diameter)
            .map(|(k, t)| (k, add_s(model, r, t)))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        match best {
            Some((k, d)) if d < threshold => {
                used[k] = true;
                matched.push(Some(k));
                dist.push(Some(d));
            }
            _ => {
                matched.push(None);
                dist.push(None);
            }
        }
    }
    PoseMatches { matched, add_s: dist }
}
