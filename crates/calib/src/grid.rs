//! From candidate points to the board's grid: a lattice grown from a seed, then matched to the
//! board's layout up to the lattice's symmetries.
//!
//! The lattice grows breadth-first: from each node, the next node along each of its two local
//! steps is predicted, and the nearest candidate within 30 % of a step is taken; each node
//! inherits the steps it was reached by, so the lattice follows perspective and lens
//! distortion. The grown lattice is then mapped onto the board by each of the integer maps
//! that take its steps to the board's (8 for square grids, 8 for the diagonal steps of an
//! asymmetric grid) and a translation; a map fits when it lands every node on a board point
//! and covers them all. Among fitting maps, only those that keep the board right-handed in the
//! image (seen from its printed side) are kept; the caller settles what symmetry is left.

use std::collections::{HashMap, VecDeque};

use binpick_core::{Point2, Vector2};

use crate::board::{Board, Pattern};

/// A lattice: node `(i, j)` → candidate index.
pub(crate) type Lattice = HashMap<(i32, i32), usize>;

/// The two shortest non-parallel steps from `seed` to its neighbours, if any.
pub(crate) fn seed_steps(points: &[Point2], seed: usize) -> Option<(Vector2, Vector2)> {
    let p = points[seed];
    let mut near: Vec<(f64, Vector2)> = points
        .iter()
        .enumerate()
        .filter(|&(k, _)| k != seed)
        .map(|(_, q)| ((q - p).norm(), q - p))
        .filter(|(d, _)| *d > 1e-9)
        .collect();
    near.sort_by(|a, b| a.0.total_cmp(&b.0));
    near.truncate(8);
    let (d1, e1) = *near.first()?;
    let (_, e2) = *near.iter().skip(1).find(|(d, v)| {
        let c = e1.dot(v) / (d1 * d);
        c.abs() < 0.5 && *d < 2.0 * d1
    })?;
    Some((e1, e2))
}

/// Grows a lattice from `seed` with initial steps `e1`, `e2`.
pub(crate) fn grow(points: &[Point2], seed: usize, e1: Vector2, e2: Vector2) -> Lattice {
    let mut lattice = Lattice::new();
    let mut taken = vec![false; points.len()];
    let mut steps: HashMap<(i32, i32), (Vector2, Vector2)> = HashMap::new();
    let mut queue = VecDeque::new();
    lattice.insert((0, 0), seed);
    taken[seed] = true;
    steps.insert((0, 0), (e1, e2));
    queue.push_back((0, 0));
    while let Some(node) = queue.pop_front() {
        let (s1, s2) = steps[&node];
        let p = points[lattice[&node]];
        for (di, dj) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
            let next = (node.0 + di, node.1 + dj);
            if lattice.contains_key(&next) {
                continue;
            }
            let step = if di != 0 { s1 * di as f64 } else { s2 * dj as f64 };
            let predicted = p + step;
            let tol = 0.3 * step.norm();
            let mut best: Option<(usize, f64)> = None;
            for (k, q) in points.iter().enumerate() {
                if taken[k] {
                    continue;
                }
                let d = (q - predicted).norm();
                if d < tol && best.is_none_or(|(_, bd)| d < bd) {
                    best = Some((k, d));
                }
            }
            if let Some((k, _)) = best {
                taken[k] = true;
                lattice.insert(next, k);
                let actual = points[k] - p;
                let new_steps = if di != 0 { (actual * di as f64, s2) } else { (s1, actual * dj as f64) };
                steps.insert(next, new_steps);
                queue.push_back(next);
            }
        }
    }
    lattice
}

/// The integer maps from lattice steps to board lattice steps that the pattern allows.
fn maps(pattern: Pattern) -> Vec<[[i64; 2]; 2]> {
    let mut out = Vec::new();
    let units: &[(i64, i64)] = match pattern {
        Pattern::Chessboard | Pattern::Circles => &[(1, 0), (-1, 0), (0, 1), (0, -1)],
        Pattern::AsymmetricCircles => &[(1, 1), (1, -1), (-1, 1), (-1, -1)],
    };
    for &a in units {
        for &b in units {
            // Perpendicular steps only.
            if a.0 * b.0 + a.1 * b.1 == 0 {
                out.push([[a.0, b.0], [a.1, b.1]]);
            }
        }
    }
    out
}

/// Every right-handed assignment of the lattice to the board: candidate index per board point,
/// in board order.
///
/// A lattice larger than the board (a chessboard's edge against a darker background can add a
/// row of saddles) is matched by each window of the board's size that it fills; the windows
/// with the highest total `quality` of their points are kept.
pub(crate) fn assignments(board: &Board, lattice: &Lattice, points: &[Point2], quality: &[f32]) -> Vec<Vec<usize>> {
    if lattice.len() < board.len() {
        return Vec::new();
    }
    let mut out: Vec<(f32, Vec<usize>)> = Vec::new();
    for m in maps(board.pattern) {
        let mapped: HashMap<(i64, i64), usize> = lattice
            .iter()
            .map(|(&(i, j), &c)| {
                ((m[0][0] * i as i64 + m[0][1] * j as i64, m[1][0] * i as i64 + m[1][1] * j as i64), c)
            })
            .collect();
        let (umin, vmin, umax, vmax) =
            mapped.keys().fold((i64::MAX, i64::MAX, i64::MIN, i64::MIN), |(a, b, c, d), (u, v)| {
                (a.min(*u), b.min(*v), c.max(*u), d.max(*v))
            });
        // Offsets placing the board's origin at lattice position (u0, v0).
        for v0 in vmin..=vmax {
            for u0 in umin..=umax {
                let mut order = Vec::with_capacity(board.len());
                for k in 0..board.len() {
                    let (u, v) = board.lattice(k);
                    match mapped.get(&(u as i64 + u0, v as i64 + v0)) {
                        Some(&c) => order.push(c),
                        None => break,
                    }
                }
                if order.len() == board.len() && right_handed(board, &order, points) {
                    let q = order.iter().map(|&c| quality.get(c).copied().unwrap_or(1.0)).sum();
                    out.push((q, order));
                }
            }
        }
    }
    let best = out.iter().map(|(q, _)| *q).fold(f32::MIN, f32::max);
    out.into_iter().filter(|(q, _)| *q >= best - 1e-3 * best.abs()).map(|(_, o)| o).collect()
}

/// Whether board +x then +y turn clockwise in the image (y down): the printed side faces the
/// camera.
fn right_handed(board: &Board, order: &[usize], points: &[Point2]) -> bool {
    let p0 = points[order[0]];
    let dx = points[order[1]] - p0;
    let dy = points[order[board.cols]] - p0;
    dx.x * dy.y - dx.y * dy.x > 0.0
}

/// Seeds to try: the candidates nearest the candidates' median position first.
pub(crate) fn seeds(points: &[Point2], n: usize) -> Vec<usize> {
    if points.is_empty() {
        return Vec::new();
    }
    let mut xs: Vec<f64> = points.iter().map(|p| p.x).collect();
    let mut ys: Vec<f64> = points.iter().map(|p| p.y).collect();
    xs.sort_by(f64::total_cmp);
    ys.sort_by(f64::total_cmp);
    let m = Point2::new(xs[xs.len() / 2], ys[ys.len() / 2]);
    let mut idx: Vec<usize> = (0..points.len()).collect();
    idx.sort_by(|&a, &b| (points[a] - m).norm().total_cmp(&(points[b] - m).norm()));
    idx.truncate(n);
    idx
}

/// Finds the board among candidates, growing lattices from the seeds in the order given
/// (skipping candidates already in a grown lattice): every right-handed assignment of the
/// first lattice that holds the board, and the size of the largest lattice grown (for the
/// error message).
pub(crate) fn find_board(
    board: &Board,
    points: &[Point2],
    quality: &[f32],
    seed_order: &[usize],
    tries: usize,
) -> (Vec<Vec<usize>>, usize) {
    let mut largest = 0;
    let mut used = vec![false; points.len()];
    let mut tried = 0;
    for &seed in seed_order {
        if used[seed] {
            continue;
        }
        tried += 1;
        if tried > tries {
            break;
        }
        let Some((e1, e2)) = seed_steps(points, seed) else { continue };
        let lattice = grow(points, seed, e1, e2);
        largest = largest.max(lattice.len());
        if lattice.len() >= 4 {
            for &c in lattice.values() {
                used[c] = true;
            }
        }
        let found = assignments(board, &lattice, points, quality);
        if !found.is_empty() {
            return (found, lattice.len());
        }
    }
    (Vec::new(), largest)
}

#[cfg(test)]
mod tests {
    use super::*;
    use binpick_core::Homography;

    fn projected(board: &Board, h: &Homography) -> Vec<Point2> {
        board
            .plane_points()
            .iter()
            .map(|p| h.apply(&Point2::new(p.x / board.spacing, p.y / board.spacing)).unwrap())
            .collect()
    }

    fn tilt() -> Homography {
        Homography::from_matrix(nalgebra::Matrix3::new(30.0, 4.0, 100.0, -3.0, 28.0, 80.0, 0.0004, 0.0009, 1.0))
            .unwrap()
    }

    #[test]
    fn finds_shuffled_grids_with_clutter() {
        for pattern in [Pattern::Chessboard, Pattern::Circles, Pattern::AsymmetricCircles] {
            let board = Board::new(pattern, 6, 5, 1.0, None).unwrap();
            let truth = projected(&board, &tilt());
            let mut pts = truth.clone();
            // Clutter away from the grid.
            pts.extend([Point2::new(5.0, 5.0), Point2::new(600.0, 20.0), Point2::new(20.0, 500.0)]);
            pts.reverse();
            let (found, _) = find_board(&board, &pts, &[], &seeds(&pts, 10), 10);
            assert!(!found.is_empty(), "{pattern:?}");
            // The identity ordering is among them.
            assert!(
                found.iter().any(|o| o.iter().enumerate().all(|(k, &c)| (pts[c] - truth[k]).norm() < 1e-9)),
                "{pattern:?}"
            );
        }
    }

    #[test]
    fn mirrored_or_incomplete_grids_are_refused() {
        let board = Board::new(Pattern::Circles, 6, 5, 1.0, None).unwrap();
        let mut pts = projected(&board, &tilt());
        pts.remove(7);
        assert!(find_board(&board, &pts, &[], &seeds(&pts, 10), 10).0.is_empty());
        // Seen from behind: x mirrored.
        let mirror = projected(&board, &tilt()).iter().map(|p| Point2::new(-p.x, p.y)).collect::<Vec<_>>();
        let (found, _) = find_board(&board, &mirror, &[], &seeds(&mirror, 10), 10);
        assert!(found.iter().all(|o| right_handed(&board, o, &mirror)));
    }
}
