//! Voxel grids: thinning clouds to a spacing, and a fast hash for integer cell keys.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use binpick_core::{Point3, Real, Vector3};

/// A multiply-shift hasher for the 64-bit cell keys of voxel maps (the std SipHash is 5×
/// slower and its DoS resistance buys nothing here).
#[derive(Default, Clone, Copy)]
pub struct CellHasher(u64);

impl Hasher for CellHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ b as u64).wrapping_mul(0x100_0000_01b3);
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (v ^ (v >> 29)).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    }
}

/// A hash map keyed by voxel cells.
pub type CellMap<V> = HashMap<u64, V, BuildHasherDefault<CellHasher>>;

/// The cell of a point in a grid of cells of size `1 / inv` (21 bits per axis, wrapping far
/// away: clouds that span more than two million cells share keys, which only merges voxels).
#[inline]
pub fn cell_key(p: &Point3, inv: Real) -> u64 {
    let k = |v: Real| ((v * inv).floor() as i64 as u64) & 0x1f_ffff;
    k(p.x) | (k(p.y) << 21) | (k(p.z) << 42)
}

/// Indices of a subset of `points` with one point per voxel of edge `size`: the point nearest
/// its voxel's centre (so that sharp edges keep their exact normals). In input order.
pub fn thin_nearest(points: &[Point3], size: Real) -> Vec<usize> {
    let inv = 1.0 / size;
    let mut best: CellMap<(usize, Real)> = CellMap::default();
    for (i, p) in points.iter().enumerate() {
        let c = Point3::new(
            ((p.x * inv).floor() + 0.5) * size,
            ((p.y * inv).floor() + 0.5) * size,
            ((p.z * inv).floor() + 0.5) * size,
        );
        let d = (p - c).norm_squared();
        let e = best.entry(cell_key(p, inv)).or_insert((i, d));
        if d < e.1 {
            *e = (i, d);
        }
    }
    let mut idx: Vec<usize> = best.into_values().map(|(i, _)| i).collect();
    idx.sort_unstable();
    idx
}

/// A cloud thinned to one point per voxel of edge `size`: the mean of the voxel's points and
/// the normalised sum of their normals (averaging also cuts sensor noise), with the index of
/// the input point nearest the mean. Voxels whose normals cancel are dropped. Output is in the
/// order of each voxel's first point.
pub fn thin_mean(points: &[Point3], normals: &[Vector3], size: Real) -> (Vec<Point3>, Vec<Vector3>, Vec<usize>) {
    let mut acc = MeanThinning::new(size);
    for (p, n) in points.iter().zip(normals) {
        acc.add(p, n);
    }
    let (p, n, first) = acc.finish();
    // The representative input point of each voxel: nearest its mean.
    let inv = 1.0 / size;
    let mut slot: CellMap<u32> = CellMap::default();
    for (k, q) in p.iter().enumerate() {
        slot.insert(cell_key(q, inv), k as u32);
    }
    let mut rep: Vec<(usize, Real)> = first.iter().map(|&i| (i, Real::INFINITY)).collect();
    for (i, q) in points.iter().enumerate() {
        if let Some(&k) = slot.get(&cell_key(q, inv)) {
            let d = (q - p[k as usize]).norm_squared();
            if d < rep[k as usize].1 {
                rep[k as usize] = (i, d);
            }
        }
    }
    (p, n, rep.into_iter().map(|r| r.0).collect())
}

/// Streaming voxel-mean thinning (see [`thin_mean`]).
#[derive(Debug, Clone)]
pub struct MeanThinning {
    inv: Real,
    slot: CellMap<u32>,
    sum_p: Vec<Vector3>,
    sum_n: Vec<Vector3>,
    count: Vec<u32>,
    first: Vec<usize>,
    /// Each voxel's key, for [`MeanThinning::append`].
    keys: Vec<u64>,
    seen: usize,
    last: (u64, u32),
}

impl MeanThinning {
    /// An empty accumulator for voxels of edge `size`.
    pub fn new(size: Real) -> Self {
        Self {
            inv: 1.0 / size,
            slot: CellMap::default(),
            sum_p: Vec::new(),
            sum_n: Vec::new(),
            count: Vec::new(),
            first: Vec::new(),
            keys: Vec::new(),
            seen: 0,
            last: (u64::MAX, 0),
        }
    }

    /// Adds a point with its normal.
    #[inline]
    pub fn add(&mut self, p: &Point3, n: &Vector3) {
        let key = cell_key(p, self.inv);
        // Neighbouring pixels mostly share a voxel: skip the hash for a repeat.
        let s = if key == self.last.0 {
            self.last.1 as usize
        } else {
            let next = self.sum_p.len() as u32;
            let s = *self.slot.entry(key).or_insert(next);
            self.last = (key, s);
            s as usize
        };
        if s == self.sum_p.len() {
            self.sum_p.push(Vector3::zeros());
            self.sum_n.push(Vector3::zeros());
            self.count.push(0);
            self.first.push(self.seen);
            self.keys.push(key);
        }
        self.sum_p[s] += p.coords;
        self.sum_n[s] += n;
        self.count[s] += 1;
        self.seen += 1;
    }

    /// Adds the sums of `other`, whose points were added after this one's (a later band of
    /// the same data): the voxels keep the order of their first points, and each voxel's sums
    /// are this one's plus `other`'s.
    pub fn append(&mut self, other: MeanThinning) {
        for s in 0..other.sum_p.len() {
            let key = other.keys[s];
            let next = self.sum_p.len() as u32;
            let t = *self.slot.entry(key).or_insert(next) as usize;
            if t == self.sum_p.len() {
                self.sum_p.push(Vector3::zeros());
                self.sum_n.push(Vector3::zeros());
                self.count.push(0);
                self.first.push(self.seen + other.first[s]);
                self.keys.push(key);
            }
            self.sum_p[t] += other.sum_p[s];
            self.sum_n[t] += other.sum_n[s];
            self.count[t] += other.count[s];
        }
        self.seen += other.seen;
        self.last = (u64::MAX, 0);
    }

    /// The voxel means, their normals and the index (in order of addition) of each voxel's
    /// first point.
    pub fn finish(self) -> (Vec<Point3>, Vec<Vector3>, Vec<usize>) {
        let mut out_p = Vec::with_capacity(self.sum_p.len());
        let mut out_n = Vec::with_capacity(self.sum_p.len());
        let mut out_i = Vec::with_capacity(self.sum_p.len());
        for s in 0..self.sum_p.len() {
            if let Some(n) = self.sum_n[s].try_normalize(1e-9 * self.count[s] as Real) {
                out_p.push(Point3::from(self.sum_p[s] / self.count[s] as Real));
                out_n.push(n);
                out_i.push(self.first[s]);
            }
        }
        (out_p, out_n, out_i)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thinning_in_parts_appended_is_thinning_at_once() {
        let pts: Vec<Point3> = (0..2000)
            .map(|i| Point3::new((i % 37) as Real * 0.0007, (i / 37) as Real * 0.0009, 0.001 * (i % 5) as Real))
            .collect();
        let normals: Vec<Vector3> = (0..2000).map(|i| Vector3::new(0.01 * (i % 7) as Real, 0.0, 1.0)).collect();
        let mut whole = MeanThinning::new(0.0025);
        for (p, n) in pts.iter().zip(&normals) {
            whole.add(p, n);
        }
        let mut joined = MeanThinning::new(0.0025);
        for part in [0..333, 333..1000, 1000..1001, 1001..2000] {
            let mut t = MeanThinning::new(0.0025);
            for k in part {
                t.add(&pts[k], &normals[k]);
            }
            joined.append(t);
        }
        let (a, b) = (whole.finish(), joined.finish());
        assert_eq!(a.0.len(), b.0.len());
        assert_eq!(a.2, b.2, "the same voxels in the same order, first points alike");
        for (p, q) in a.0.iter().zip(&b.0) {
            assert!((p - q).norm() < 1e-15);
        }
        for (m, n) in a.1.iter().zip(&b.1) {
            assert!((m - n).norm() < 1e-12);
        }
    }

    #[test]
    fn thinning_keeps_one_point_per_voxel() {
        let pts: Vec<Point3> =
            (0..1000).map(|i| Point3::new((i % 10) as Real * 0.001, (i / 10 % 10) as Real * 0.001, 0.0)).collect();
        let idx = thin_nearest(&pts, 0.0021);
        // 10 x 10 distinct points, 2.1 mm voxels: 5 x 5 voxels.
        assert_eq!(idx.len(), 25);
        let normals = vec![Vector3::z(); pts.len()];
        let (p, n, rep) = thin_mean(&pts, &normals, 0.0021);
        assert_eq!(p.len(), 25);
        assert!(n.iter().all(|n| (n - Vector3::z()).norm() < 1e-12));
        assert!(rep.iter().all(|&i| (pts[i] - p[0]).norm() < 1.0));
    }
}
