//! Scoring localisation results against ground truth: ADD-S (the average distance from each
//! model point of one pose to the nearest model point of the other — BOP's measure for parts
//! with symmetries) and greedy matching of returned poses to true instances.

use std::f64::consts::{PI, TAU};

use binpick_core::{Point3, Pose, Real, Translation3, UnitQuaternion, UnitVector3, Vector3};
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

/// A part's symmetries as the BOP benchmark states them: discrete transforms (without the
/// identity) and continuous rotations about axes (unit axis, a point on it), model frame,
/// metres.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Symmetries {
    /// Discrete symmetries.
    pub discrete: Vec<Pose>,
    /// Continuous symmetries: (unit axis, point on the axis).
    pub continuous: Vec<(binpick_core::Vector3, binpick_core::Vector3)>,
}

impl Symmetries {
    /// Every symmetry transform the BOP toolkit's `get_symmetry_transformations` lists: the
    /// identity and the discrete ones, each combined with each continuous symmetry sampled every
    /// `2π / ⌈π / max_step⌉` radians (BOP: `max_step` 0.01, so a point on the diameter moves at
    /// most 1 % of it between samples). The zero step is included, so the identity is always
    /// there.
    pub fn transforms(&self, max_step: Real) -> Vec<Pose> {
        let mut disc = vec![Pose::identity()];
        disc.extend(self.discrete.iter().copied());
        if self.continuous.is_empty() {
            return disc;
        }
        let steps = (std::f64::consts::PI / max_step.max(1e-4)).ceil() as usize;
        let step = 2.0 * std::f64::consts::PI / steps as Real;
        let mut cont = Vec::new();
        for (axis, offset) in &self.continuous {
            let axis = binpick_core::UnitVector3::new_normalize(*axis);
            for i in 0..steps {
                let r = binpick_core::UnitQuaternion::from_axis_angle(&axis, i as Real * step);
                let t = offset - r * offset;
                cont.push(Pose::from_parts(binpick_core::Translation3::from(t), r));
            }
        }
        disc.iter().flat_map(|d| cont.iter().map(move |c| c * d)).collect()
    }
}

impl Symmetries {
    /// The symmetries a part's surface shows, as the BOP benchmark annotates them: turns about
    /// its principal axes through its surface centroid (every angle: continuous; else the finest
    /// `2π/k`, k ≤ 72) and half turns about axes across a turn-symmetric one (a gear flipped
    /// over through a tooth), or, without such an axis, half turns about the principal axes (a
    /// box). A transform counts when it moves a dense sample of the surface onto itself: at
    /// most 0.5 % of the points farther than 0.5 % of the diameter plus 1.5 sample spacings from
    /// the nearest sample, and none three times that. Axes within 3° of the mesh's
    /// own x, y or z are taken to be that axis (CAD parts are drawn along their axes).
    pub fn of_part(mesh: &binpick_core::Mesh, model: &Model) -> Symmetries {
        let Some((c, axes, area)) = inertia_axes(mesh) else { return Symmetries::default() };
        let Some(probe) = Probe::new(mesh, model, c, area) else { return Symmetries::default() };
        let mut out = Symmetries::default();
        // The first axis that is round (continuous) or turns onto itself at least 3 ways.
        let mut round: Option<(Vector3, Option<usize>)> = None;
        let mut half_turns = Vec::new();
        for a in &axes {
            if round.is_none() && [0.41, 1.37, 2.83, 4.51].iter().all(|&t| probe.fits(&probe.turn(a, t))) {
                round = Some((*a, None));
                continue;
            }
            // The finest k whose every multiple of 2π/k fits (a near miss at the first step
            // of a false k is caught a few steps on).
            let k_fits = |k: usize| (1..=k / 2).all(|j| probe.fits(&probe.turn(a, j as Real * TAU / k as Real)));
            match (3..=72usize).rev().find(|&k| k_fits(k)) {
                Some(k) if round.is_none() => round = Some((*a, Some(k))),
                _ => {
                    if probe.fits(&probe.turn(a, PI)) {
                        half_turns.push(probe.turn(a, PI));
                    }
                }
            }
        }
        match round {
            Some((a, k)) => {
                let flip = probe.flip_across(&a, k, &axes);
                match k {
                    None => {
                        out.continuous.push((a, c));
                        out.discrete.extend(flip);
                    }
                    Some(k) => {
                        let turns: Vec<Pose> = (0..k).map(|j| probe.turn(&a, j as Real * TAU / k as Real)).collect();
                        out.discrete.extend(turns.iter().skip(1).copied());
                        if let Some(f) = flip {
                            out.discrete.extend(turns.iter().map(|t| f * t));
                        }
                    }
                }
            }
            None => {
                // Half turns about two perpendicular axes make the third.
                if half_turns.len() == 2 {
                    half_turns.push(half_turns[0] * half_turns[1]);
                }
                out.discrete = half_turns;
            }
        }
        out
    }
}

/// BOP's Maximum Symmetry-aware Surface Distance: `min over symmetries S of max over model
/// vertices x of |e(x) − g(S x)|`, metres.
pub fn mssd(vertices: &[binpick_core::Point3], symmetries: &[Pose], estimate: &Pose, truth: &Pose) -> Real {
    symmetries
        .iter()
        .map(|s| {
            let g = truth * s;
            vertices.iter().map(|x| (estimate * x - g * x).norm()).fold(0.0, Real::max)
        })
        .fold(Real::INFINITY, Real::min)
}

/// BOP's Maximum Symmetry-aware Projection Distance: as [`mssd`] with the distance taken
/// between the two points' projections into the image, pixels (`T_cam_model` poses). A point
/// behind the camera counts as infinitely far.
pub fn mspd(
    vertices: &[binpick_core::Point3],
    symmetries: &[Pose],
    camera: &binpick_core::CameraIntrinsics,
    estimate: &Pose,
    truth: &Pose,
) -> Real {
    let proj = |p: binpick_core::Point3| camera.project(&p);
    symmetries
        .iter()
        .map(|s| {
            let g = truth * s;
            vertices
                .iter()
                .map(|x| match (proj(estimate * x), proj(g * x)) {
                    (Some(a), Some(b)) => (a - b).norm(),
                    _ => Real::INFINITY,
                })
                .fold(0.0, Real::max)
        })
        .fold(Real::INFINITY, Real::min)
}

/// BOP's recall at one threshold: estimates taken in order of descending score, each matched to
/// the unmatched true instance with the smallest error if that is below `threshold`;
/// `errors[e][g]` is the error of estimate `e` against instance `g`. Returns the number of true
/// instances matched.
pub fn matched_at(errors: &[Vec<Real>], scores: &[Real], threshold: Real) -> usize {
    let mut order: Vec<usize> = (0..errors.len()).collect();
    order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]));
    let n = errors.first().map_or(0, Vec::len);
    let mut used = vec![false; n];
    let mut count = 0;
    for e in order {
        let best = (0..n).filter(|&g| !used[g]).min_by(|&a, &b| errors[e][a].total_cmp(&errors[e][b]));
        if let Some(g) = best {
            if errors[e][g] < threshold {
                used[g] = true;
                count += 1;
            }
        }
    }
    count
}

/// The BOP 2019 thresholds: MSSD at 0.05, 0.10, …, 0.50 of the diameter (metres).
pub fn mssd_thresholds(diameter: Real) -> Vec<Real> {
    (1..=10).map(|k| 0.05 * k as Real * diameter).collect()
}

/// The BOP 2019 thresholds: MSPD at 5, 10, …, 50 pixels scaled by `image width / 640`.
pub fn mspd_thresholds(image_width: u32) -> Vec<Real> {
    let r = image_width as Real / 640.0;
    (1..=10).map(|k| 5.0 * k as Real * r).collect()
}

/// The area-weighted centroid of a mesh's surface and its principal axes (snapped to a
/// frame axis within 3°), with the surface's area; `None` for a mesh without area.
fn inertia_axes(mesh: &binpick_core::Mesh) -> Option<(Vector3, Vec<Vector3>, Real)> {
    let (mut area, mut c) = (0.0, Vector3::zeros());
    for f in 0..mesh.faces().len() {
        let [a, b, d] = mesh.triangle(f);
        let w = mesh.face_area(f);
        area += w;
        c += w * (a.coords + b.coords + d.coords) / 3.0;
    }
    if area <= 0.0 {
        return None;
    }
    c /= area;
    let mut cov = binpick_core::Matrix3::zeros();
    for f in 0..mesh.faces().len() {
        // The exact second moment of a triangle: A/12 (Σ dᵢdᵢᵀ + s sᵀ), s = Σ dᵢ.
        let d = mesh.triangle(f).map(|p| p.coords - c);
        let sum = d[0] + d[1] + d[2];
        cov += mesh.face_area(f) / 12.0
            * (d.iter().map(|x| x * x.transpose()).sum::<binpick_core::Matrix3>() + sum * sum.transpose());
    }
    let eig = cov.symmetric_eigen();
    let snap = |a: Vector3| -> Vector3 {
        let a = a.normalize();
        binpick_core::nearest_axis(&a, 3f64.to_radians()).map_or(a, |e| e.abs())
    };
    Some((c, (0..3).map(|k| snap(eig.eigenvectors.column(k).into_owned())).collect(), area))
}

/// Tests whether a motion maps a part's surface onto itself: a dense sample of the surface
/// (about 40k points), its tree, and the tolerance.
struct Probe {
    tree: kiddo::ImmutableKdTree<Real, 3>,
    coarse: Vec<Point3>,
    every: Vec<Point3>,
    tol: Real,
    centre: Vector3,
}

impl Probe {
    fn new(mesh: &binpick_core::Mesh, model: &Model, centre: Vector3, area: Real) -> Option<Probe> {
        let dense = mesh.sample_surface(40_000, 7).ok()?;
        let pts: Vec<Point3> = dense.points().to_vec();
        let spacing = (area / pts.len() as Real).sqrt();
        Some(Probe {
            tree: crate::model::tree_of(&pts),
            coarse: pts.iter().step_by((pts.len() / 400).max(1)).copied().collect(),
            every: pts.iter().step_by(4).copied().collect(),
            tol: 0.005 * model.diameter + 1.5 * spacing,
            centre,
        })
    }

    /// Random samples leave gaps: a true symmetry may put a few points a little farther than
    /// `tol` from the nearest sample, none beyond 3 `tol`; a false one moves many.
    fn fits_on(&self, set: &[Point3], pose: &Pose) -> bool {
        let allowed = set.len() / 200 + 1;
        let mut far = 0;
        for p in set {
            let q = pose * p;
            let d = self.tree.nearest_one::<SquaredEuclidean>(&[q.x, q.y, q.z]).distance.sqrt();
            if d > 3.0 * self.tol {
                return false;
            }
            if d > self.tol {
                far += 1;
                if far > allowed {
                    return false;
                }
            }
        }
        true
    }

    fn fits(&self, pose: &Pose) -> bool {
        self.fits_on(&self.coarse, pose) && self.fits_on(&self.every, pose)
    }

    /// The turn by `angle` about `axis` through the centroid.
    fn turn(&self, axis: &Vector3, angle: Real) -> Pose {
        let r = UnitQuaternion::from_axis_angle(&UnitVector3::new_normalize(*axis), angle);
        Pose::from_parts(Translation3::from(self.centre - r * self.centre), r)
    }

    /// A flip about an axis across the round axis `a` (of `k` turns, or continuous): the
    /// angles of one period searched, and the middle of the range that fits taken.
    fn flip_across(&self, a: &Vector3, k: Option<usize>, axes: &[Vector3]) -> Option<Pose> {
        let o = axes.iter().map(|b| b - a * a.dot(b)).max_by(|x, y| x.norm().total_cmp(&y.norm()));
        let u = o.unwrap_or(Vector3::x()).normalize();
        let v = a.cross(&u);
        let period = PI / k.unwrap_or(1) as Real;
        let steps = 360;
        let flip_at = |phi: Real| self.turn(&(u * phi.cos() + v * phi.sin()), PI);
        let ok: Vec<usize> = (0..steps).filter(|&i| self.fits(&flip_at(i as Real * period / steps as Real))).collect();
        if ok.is_empty() {
            return None;
        }
        // The fitting angles form one run, possibly wrapping past the period's end.
        let wraps = ok[0] == 0 && *ok.last().unwrap_or(&0) == steps - 1 && ok.len() < steps;
        let mid = if wraps {
            let gap = ok.windows(2).find(|w| w[1] != w[0] + 1).map_or(0, |w| w[0]);
            let lo = ok.iter().copied().find(|&i| i > gap).unwrap_or(0) as Real;
            let hi = (gap + steps) as Real;
            ((lo + hi) / 2.0) % steps as Real
        } else {
            (ok[0] + ok[ok.len() - 1]) as Real / 2.0
        };
        Some(flip_at(mid * period / steps as Real))
    }
}

#[cfg(test)]
mod bop_tests {
    use super::*;
    use binpick_core::{CameraIntrinsics, Point3, Translation3, UnitQuaternion, Vector3};

    fn box_vertices(a: Real, b: Real, c: Real) -> Vec<Point3> {
        let mut v = Vec::new();
        for x in [-a, a] {
            for y in [-b, b] {
                for z in [-c, c] {
                    v.push(Point3::new(x, y, z));
                }
            }
        }
        v
    }

    fn gt() -> Pose {
        Pose::from_parts(Translation3::new(0.02, -0.01, 0.7), UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1))
    }

    #[test]
    fn a_pose_turned_about_a_symmetry_scores_zero_and_an_offset_scores_itself() {
        let v = box_vertices(0.03, 0.02, 0.01);
        // The box's half turn about z is a discrete symmetry.
        let half = Pose::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI),
        );
        let sym = Symmetries { discrete: vec![half], continuous: vec![] }.transforms(0.01);
        assert_eq!(sym.len(), 2);
        let turned = gt() * half;
        assert!(mssd(&v, &sym, &turned, &gt()) < 1e-12);
        assert!(mssd(&v, &[Pose::identity()], &turned, &gt()) > 0.05, "without the symmetry it is wrong");
        // A translation of 3 mm scores 3 mm.
        let moved = Pose::from_parts(Translation3::new(0.003, 0.0, 0.0), UnitQuaternion::identity()) * gt();
        assert!((mssd(&v, &sym, &moved, &gt()) - 0.003).abs() < 1e-12);
        // A rotation by θ about the box's x axis moves its farthest vertex by 2 r sin(θ/2).
        let th: Real = 0.1;
        let tilt =
            gt() * Pose::from_parts(Translation3::identity(), UnitQuaternion::from_axis_angle(&Vector3::x_axis(), th));
        let r = (0.02f64.powi(2) + 0.01f64.powi(2)).sqrt();
        assert!((mssd(&v, &sym, &tilt, &gt()) - 2.0 * r * (th / 2.0).sin()).abs() < 1e-12);
        // MSPD of the 3 mm shift along x at 0.7 m through f = 600 px: about 600 * 0.003 / z.
        let cam = CameraIntrinsics::new(600.0, 600.0, 320.0, 240.0, 640, 480).unwrap();
        let px = mspd(&v, &sym, &cam, &moved, &gt());
        assert!((px - 600.0 * 0.003 / 0.7).abs() < 0.2, "{px}");
    }

    #[test]
    fn a_continuous_symmetry_about_an_offset_axis_forgives_any_turn() {
        // A disc whose axis is z through (0.01, 0, 0) in the model frame.
        let offset = Vector3::new(0.01, 0.0, 0.0);
        let v: Vec<Point3> = (0..36)
            .map(|k| {
                let a = k as Real * 10f64.to_radians();
                Point3::new(0.01 + 0.02 * a.cos(), 0.02 * a.sin(), 0.004 * (k % 2) as Real)
            })
            .collect();
        let syms = Symmetries { discrete: vec![], continuous: vec![(Vector3::z(), offset)] };
        let t = syms.transforms(0.01);
        assert_eq!(t.len(), 315);
        // Turned by 1 rad about the offset axis: the error is at most the sampling's 1 % of a step.
        let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1.0);
        let turn = Pose::from_parts(Translation3::from(offset - r * offset), r);
        let e = mssd(&v, &t, &(gt() * turn), &gt());
        assert!(e < 0.02 * 2.0 * std::f64::consts::PI / 315.0, "{e}");
    }

    #[test]
    fn matching_takes_estimates_by_score() {
        // Two estimates both nearest instance 0; the better-scored one wins it.
        let errors = vec![vec![0.001, 0.05], vec![0.002, 0.003]];
        assert_eq!(matched_at(&errors, &[0.9, 0.5], 0.01), 2);
        assert_eq!(matched_at(&errors, &[0.5, 0.9], 0.01), 1, "estimate 1 takes instance 0, estimate 0 has none left");
        assert_eq!(mssd_thresholds(0.1).len(), 10);
        assert!((mspd_thresholds(1280)[0] - 10.0).abs() < 1e-12);
    }
}
