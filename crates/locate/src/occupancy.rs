//! A dense bit grid of the cells that hold scan data: the contact test of hypothesis scoring
//! in one array read per model point.

use binpick_core::{Point3, Real};

/// Occupied cells of a box-shaped region.
#[derive(Debug, Clone)]
pub struct Occupancy {
    origin: Point3,
    inv: Real,
    cell: Real,
    dims: [usize; 3],
    bits: Vec<u64>,
}

/// At most this many cells (64 MiB of bits): a scan spread wider gets coarser cells.
const MAX_CELLS: usize = 1 << 29;

impl Occupancy {
    /// An empty grid over the bounding box of `points` (grown by `pad`) with cells of edge
    /// `cell` (coarsened if the box would need too many).
    pub fn new(points: &[Point3], cell: Real, pad: Real) -> Occupancy {
        let Some(b) = binpick_core::Aabb::from_points(points.iter()) else {
            return Occupancy { origin: Point3::origin(), inv: 1.0 / cell, cell, dims: [1, 1, 1], bits: vec![0] };
        };
        let origin = b.min - binpick_core::Vector3::repeat(pad);
        let ext = b.extent() + binpick_core::Vector3::repeat(2.0 * pad);
        let mut cell = cell;
        loop {
            let d = [0, 1, 2].map(|k| (ext[k] / cell).ceil() as usize + 1);
            if d[0].saturating_mul(d[1]).saturating_mul(d[2]) <= MAX_CELLS {
                let n = d[0] * d[1] * d[2];
                return Occupancy { origin, inv: 1.0 / cell, cell, dims: d, bits: vec![0; n.div_ceil(64)] };
            }
            cell *= 1.5;
        }
    }

    /// The cell edge, metres.
    pub fn cell(&self) -> Real {
        self.cell
    }

    #[inline]
    fn index(&self, p: &Point3) -> Option<usize> {
        let f = (p - self.origin) * self.inv;
        if !(f.x >= 0.0 && f.y >= 0.0 && f.z >= 0.0) {
            return None;
        }
        let (i, j, k) = (f.x as usize, f.y as usize, f.z as usize);
        if i >= self.dims[0] || j >= self.dims[1] || k >= self.dims[2] {
            return None;
        }
        Some((k * self.dims[1] + j) * self.dims[0] + i)
    }

    /// Marks the cell of `p` (outside the grid: ignored).
    #[inline]
    pub fn set(&mut self, p: &Point3) {
        if let Some(i) = self.index(p) {
            self.bits[i >> 6] |= 1 << (i & 63);
        }
    }

    /// Whether the cell of `p` holds scan data.
    #[inline]
    pub fn get(&self, p: &Point3) -> bool {
        self.index(p).is_some_and(|i| self.bits[i >> 6] & (1 << (i & 63)) != 0)
    }

    /// Clears the cell of `p` and its 26 neighbours.
    pub fn clear_around(&mut self, p: &Point3) {
        let f = (p - self.origin) * self.inv;
        let (ci, cj, ck) = (f.x.floor() as i64, f.y.floor() as i64, f.z.floor() as i64);
        for dk in -1..=1 {
            for dj in -1..=1 {
                for di in -1..=1 {
                    let (i, j, k) = (ci + di, cj + dj, ck + dk);
                    if i < 0 || j < 0 || k < 0 {
                        continue;
                    }
                    let (i, j, k) = (i as usize, j as usize, k as usize);
                    if i >= self.dims[0] || j >= self.dims[1] || k >= self.dims[2] {
                        continue;
                    }
                    let idx = (k * self.dims[1] + j) * self.dims[0] + i;
                    self.bits[idx >> 6] &= !(1 << (idx & 63));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_get_clear() {
        let pts = [Point3::new(0.0, 0.0, 0.0), Point3::new(0.1, 0.1, 0.1)];
        let mut o = Occupancy::new(&pts, 0.01, 0.01);
        o.set(&Point3::new(0.05, 0.05, 0.05));
        assert!(o.get(&Point3::new(0.0501, 0.0502, 0.0503)));
        assert!(!o.get(&Point3::new(0.07, 0.05, 0.05)));
        assert!(!o.get(&Point3::new(-1.0, 0.05, 0.05)));
        o.clear_around(&Point3::new(0.059, 0.05, 0.05));
        assert!(!o.get(&Point3::new(0.05, 0.05, 0.05)));
    }
}
