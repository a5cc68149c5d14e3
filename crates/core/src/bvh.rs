//! Ray queries against a triangle mesh: a bounding volume hierarchy (median splits along the
//! widest axis, four triangles a leaf) with Möller–Trumbore triangle tests.
//!
//! Used for a model's self-occlusion masks and wall thickness (`binpick-locate`).

use crate::{Mesh, Point3, Real, Vector3};

/// A bounding volume hierarchy over a mesh's triangles (those of non-zero area).
#[derive(Debug, Clone)]
pub struct MeshBvh {
    nodes: Vec<Node>,
    tris: Vec<[Point3; 3]>,
}

#[derive(Debug, Clone, Copy)]
struct Node {
    lo: Vector3,
    hi: Vector3,
    /// A leaf's first triangle, or an inner node's left child.
    start: u32,
    /// A leaf's triangles; 0 for an inner node.
    count: u32,
    /// An inner node's right child.
    right: u32,
}

const LEAF_TRIS: usize = 4;

/// What a cast looks for.
#[derive(Clone, Copy, PartialEq)]
enum Want {
    Any,
    Nearest,
}

impl MeshBvh {
    /// The hierarchy of `mesh`.
    pub fn new(mesh: &Mesh) -> MeshBvh {
        let mut tris: Vec<[Point3; 3]> =
            (0..mesh.faces().len()).filter(|&f| mesh.face_area(f) > 0.0).map(|f| mesh.triangle(f)).collect();
        let mut nodes = Vec::with_capacity(2 * tris.len() / LEAF_TRIS + 1);
        if !tris.is_empty() {
            let n = tris.len();
            build(&mut tris, 0, n, &mut nodes);
        }
        MeshBvh { nodes, tris }
    }

    /// Whether the ray `o + t d`, t > 0, hits a triangle.
    pub fn any_hit(&self, o: &Point3, d: &Vector3) -> bool {
        self.cast(o, d, Want::Any).is_some()
    }

    /// The ray parameter of the nearest hit along `o + t d`, t > 0 (a distance when `d` is a
    /// unit vector).
    pub fn first_hit(&self, o: &Point3, d: &Vector3) -> Option<Real> {
        self.cast(o, d, Want::Nearest)
    }

    fn cast(&self, o: &Point3, d: &Vector3, want: Want) -> Option<Real> {
        if self.nodes.is_empty() {
            return None;
        }
        let inv = Vector3::new(1.0 / d.x, 1.0 / d.y, 1.0 / d.z);
        let mut best = Real::INFINITY;
        let mut stack = [0u32; 64];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let node = &self.nodes[stack[top] as usize];
            let Some((t0, _)) = slab(o, &inv, &node.lo, &node.hi) else { continue };
            // A box wholly beyond the nearest hit cannot improve it.
            if want == Want::Nearest && t0 > best {
                continue;
            }
            if node.count > 0 {
                let (a, b) = (node.start as usize, (node.start + node.count) as usize);
                for t in &self.tris[a..b] {
                    if let Some(h) = ray_triangle_t(o, d, t) {
                        match want {
                            Want::Any => return Some(h),
                            Want::Nearest => best = best.min(h),
                        }
                    }
                }
            } else if top + 2 <= stack.len() {
                stack[top] = node.start;
                stack[top + 1] = node.right;
                top += 2;
            }
        }
        best.is_finite().then_some(best)
    }
}

fn build(tris: &mut [[Point3; 3]], offset: usize, n: usize, nodes: &mut Vec<Node>) -> u32 {
    let (mut lo, mut hi) = (Vector3::repeat(Real::INFINITY), Vector3::repeat(Real::NEG_INFINITY));
    for t in tris.iter() {
        for p in t {
            lo = lo.inf(&p.coords);
            hi = hi.sup(&p.coords);
        }
    }
    let id = nodes.len() as u32;
    nodes.push(Node { lo, hi, start: offset as u32, count: n as u32, right: 0 });
    if n > LEAF_TRIS {
        let e = hi - lo;
        let axis = if e.x >= e.y && e.x >= e.z {
            0
        } else if e.y >= e.z {
            1
        } else {
            2
        };
        let mid = n / 2;
        let key = |t: &[Point3; 3]| t[0][axis] + t[1][axis] + t[2][axis];
        tris.select_nth_unstable_by(mid, |a, b| key(a).total_cmp(&key(b)));
        let (l, r) = tris.split_at_mut(mid);
        let left = build(l, offset, mid, nodes);
        let right = build(r, offset + mid, n - mid, nodes);
        nodes[id as usize] = Node { lo, hi, start: left, count: 0, right };
    }
    id
}

/// The ray's parameter interval inside the box (origin `o`, inverse direction `inv`), t ≥ 0.
#[inline(always)]
fn slab(o: &Point3, inv: &Vector3, lo: &Vector3, hi: &Vector3) -> Option<(Real, Real)> {
    let (mut t0, mut t1) = (0.0 as Real, Real::INFINITY);
    for k in 0..3 {
        let (a, b) = ((lo[k] - o[k]) * inv[k], (hi[k] - o[k]) * inv[k]);
        let (a, b) = if a < b { (a, b) } else { (b, a) };
        // NaN (a zero direction component on the slab's plane) leaves the bounds as they are.
        if a > t0 {
            t0 = a;
        }
        if b < t1 {
            t1 = b;
        }
    }
    (t0 <= t1).then_some((t0, t1))
}

/// Möller–Trumbore: the ray parameter of the hit, when t > 0.
#[inline(always)]
fn ray_triangle_t(o: &Point3, d: &Vector3, t: &[Point3; 3]) -> Option<Real> {
    let (e1, e2) = (t[1] - t[0], t[2] - t[0]);
    let p = d.cross(&e2);
    let det = e1.dot(&p);
    if det.abs() < 1e-300 {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - t[0];
    let u = s.dot(&p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(&e1);
    let v = d.dot(&q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let h = e2.dot(&q) * inv;
    (h > 0.0).then_some(h)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ray_through_a_box_enters_at_its_face() {
        let cube = Mesh::cuboid(Vector3::new(0.01, 0.02, 0.03));
        let bvh = MeshBvh::new(&cube);
        let o = Point3::new(0.001, -0.002, -1.0);
        let t0 = bvh.first_hit(&o, &Vector3::z()).unwrap();
        assert!((t0 - 0.97).abs() < 1e-12, "{t0}");
        assert!(bvh.any_hit(&o, &Vector3::z()));
        // Past the box, and from inside it (only the far face lies ahead).
        assert!(!bvh.any_hit(&Point3::new(0.02, 0.0, -1.0), &Vector3::z()));
        let a = bvh.first_hit(&Point3::origin(), &Vector3::x()).unwrap();
        assert!((a - 0.01).abs() < 1e-12);
    }
}
