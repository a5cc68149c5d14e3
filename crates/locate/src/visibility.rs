//! Self-occlusion: which model samples the part itself hides from a view direction.
//!
//! A sample whose face turns towards the sensor is not seen when the part lies in between: a
//! bearing's balls behind its rings, a tube's inner wall, the flanks deep between a gear's
//! teeth, a flange's bore. Counting such samples as visible lowers the score of the true
//! pose of every part that is not convex (contacts over visible samples), until true poses
//! fail the quality bound. At build time each sample gets a bit per direction of a fixed set
//! of [`DIRECTIONS`] view directions (a Fibonacci lattice, about 11° apart): set when a ray
//! from the sample towards that direction leaves the part without hitting it (a bounding
//! volume hierarchy over the mesh's triangles, Möller–Trumbore tests). At run time a
//! hypothesis looks up its view direction in the part frame — the direction from the part's
//! centre to the sensor: a part seen from 20 diameters away spans under 3° — in a grid of
//! nearest directions, and tests a bit per sample.

use binpick_core::{Mesh, MeshBvh, Point3, Real, Vector3};
use rayon::prelude::*;

/// View directions of the table.
pub const DIRECTIONS: usize = 256;
/// Words of a sample's mask.
pub(crate) const WORDS: usize = DIRECTIONS / 64;
/// Rows (θ from +z) and columns (φ) of the nearest-direction grid.
const GRID_Z: usize = 128;
const GRID_PHI: usize = 256;

/// The view directions and the nearest-direction grid.
#[derive(Debug, Clone)]
pub(crate) struct Directions {
    pub(crate) dirs: Vec<Vector3>,
    grid: Vec<u16>,
}

impl Directions {
    pub(crate) fn new() -> Directions {
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        let dirs: Vec<Vector3> = (0..DIRECTIONS)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as Real + 0.5) / DIRECTIONS as Real;
                let r = (1.0 - z * z).sqrt();
                Vector3::new(r * (golden * i as Real).cos(), r * (golden * i as Real).sin(), z)
            })
            .collect();
        let mut grid = Vec::with_capacity(GRID_Z * GRID_PHI);
        for iz in 0..GRID_Z {
            for ip in 0..GRID_PHI {
                grid.push(Self::nearest_of(&dirs, &Self::cell_centre(iz, ip)) as u16);
            }
        }
        Directions { dirs, grid }
    }

    /// The lattice direction of greatest dot product with `d` (the highest index among
    /// equals). The lattice's z falls with its index, and a direction whose z differs from
    /// `d`'s by more than the best angle so far cannot be nearer (the angle between two unit
    /// vectors is at least the difference of their polar angles, and that at least the
    /// difference of their z), so the search widens from the index of `d`'s z until both
    /// sides are that far: a few dozen of the 256 instead of all (the grid's 32,768 cells took
    /// 28 ms at every start of a process).
    fn nearest_of(dirs: &[Vector3], d: &Vector3) -> usize {
        let n = dirs.len();
        let better = |a: usize, b: usize| {
            let (da, db) = (dirs[a].dot(d), dirs[b].dot(d));
            da > db || (da == db && a > b)
        };
        let start = (((1.0 - d.z) * n as Real / 2.0 - 0.5).round().max(0.0) as usize).min(n - 1);
        let mut best = start;
        let reach = |best: usize| dirs[best].dot(d).clamp(-1.0, 1.0).acos() + 1e-9;
        let (mut lo, mut hi) = (start, start);
        let mut r = reach(best);
        loop {
            let down = lo > 0 && (dirs[lo - 1].z - d.z).abs() <= r;
            let up = hi + 1 < n && (dirs[hi + 1].z - d.z).abs() <= r;
            if !down && !up {
                return best;
            }
            for (go, k) in [(down, lo.wrapping_sub(1)), (up, hi + 1)] {
                if go && better(k, best) {
                    best = k;
                    r = reach(best);
                }
            }
            lo -= usize::from(down);
            hi += usize::from(up);
        }
    }

    fn cell_centre(iz: usize, ip: usize) -> Vector3 {
        let theta = std::f64::consts::PI * (iz as Real + 0.5) / GRID_Z as Real;
        let phi = std::f64::consts::TAU * (ip as Real + 0.5) / GRID_PHI as Real;
        let (r, z) = (theta.sin(), theta.cos());
        Vector3::new(r * phi.cos(), r * phi.sin(), z)
    }

    /// The index of the table direction nearest to the unit vector `d` (to within a grid
    /// cell: about 1°, a tenth of the lattice's spacing).
    #[inline]
    pub(crate) fn nearest(&self, d: &Vector3) -> usize {
        let iz = ((d.z.clamp(-1.0, 1.0).acos() / std::f64::consts::PI * GRID_Z as Real) as usize).min(GRID_Z - 1);
        let phi = d.y.atan2(d.x).rem_euclid(std::f64::consts::TAU);
        let ip = ((phi / std::f64::consts::TAU * GRID_PHI as Real) as usize).min(GRID_PHI - 1);
        self.grid[iz * GRID_PHI + ip] as usize
    }
}

/// The table's directions (built once).
pub(crate) fn directions() -> &'static Directions {
    static DIRS: std::sync::OnceLock<Directions> = std::sync::OnceLock::new();
    DIRS.get_or_init(Directions::new)
}

/// Whether direction `k` of a sample's mask is unobstructed.
#[inline(always)]
pub(crate) fn open(mask: &[u64; WORDS], k: usize) -> bool {
    mask[k >> 6] >> (k & 63) & 1 == 1
}

/// The model's ray queries: the mesh's bounding volume hierarchy, built once per model for
/// both the occlusion masks and the wall thickness, with rays lifted off their sample's face.
pub(crate) struct Bvh {
    bvh: MeshBvh,
    /// How far a ray starts off its sample's face, so that the face is not its own
    /// occluder: 1e-5 of the part's diameter.
    lift: Real,
}

impl Bvh {
    /// The hierarchy of `mesh`, whose diameter is `diameter`.
    pub(crate) fn new(mesh: &Mesh, diameter: Real) -> Bvh {
        Bvh { bvh: MeshBvh::new(mesh), lift: 1e-5 * diameter.max(Real::MIN_POSITIVE) }
    }

    /// The masks of `points` (outward `normals`): bit `k` set when the ray towards direction
    /// `k` leaves the part. Directions behind the sample's face are left clear (the face
    /// test already hides them).
    pub(crate) fn masks(&self, points: &[Point3], normals: &[Vector3], dirs: &Directions) -> Vec<[u64; WORDS]> {
        points
            .par_iter()
            .zip(normals)
            .map(|(p, n)| {
                let mut m = [0u64; WORDS];
                let o = p + n * self.lift;
                for (k, d) in dirs.dirs.iter().enumerate() {
                    if d.dot(n) > 0.0 && !self.bvh.any_hit(&o, d) {
                        m[k >> 6] |= 1 << (k & 63);
                    }
                }
                m
            })
            .collect()
    }

    /// The part's wall thickness: the median, over `points` (spread evenly over the surface),
    /// of the distance from a point through the part along its inward normal to the surface
    /// on the other side — a plate's or a sheet-metal part's thickness, a tube's wall, a solid
    /// part's thickness across its largest faces. `None` when no ray finds the other side (an
    /// open surface).
    pub(crate) fn wall_thickness(&self, points: &[Point3], normals: &[Vector3]) -> Option<Real> {
        let lift = self.lift;
        let mut d: Vec<Real> = points
            .par_iter()
            .zip(normals)
            .filter_map(|(p, n)| self.bvh.first_hit(&(p - n * lift), &-n).map(|t| t + lift))
            .collect();
        if d.is_empty() {
            return None;
        }
        let mid = d.len() / 2;
        let (_, m, _) = d.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
        Some(*m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_nearest_direction_grid_is_the_brute_force_one() {
        let d = directions();
        for iz in 0..GRID_Z {
            for ip in 0..GRID_PHI {
                let c = Directions::cell_centre(iz, ip);
                let brute = (0..DIRECTIONS).max_by(|&a, &b| d.dirs[a].dot(&c).total_cmp(&d.dirs[b].dot(&c))).unwrap();
                assert_eq!(d.grid[iz * GRID_PHI + ip] as usize, brute, "cell ({iz}, {ip})");
            }
        }
    }

    #[test]
    fn wall_thickness_of_a_plate_and_a_block() {
        let plate = Mesh::cuboid(Vector3::new(0.05, 0.04, 0.001));
        let s = plate.sample_surface(4000, 1).unwrap();
        let w = Bvh::new(&plate, plate.diameter()).wall_thickness(s.points(), s.normals()).unwrap();
        assert!((w - 0.002).abs() < 1e-6, "{w}");
        // A 40 x 30 x 20 mm block: most of its area lies across its two thinner sizes.
        let block = Mesh::cuboid(Vector3::new(0.02, 0.015, 0.01));
        let s = block.sample_surface(4000, 1).unwrap();
        let w = Bvh::new(&block, block.diameter()).wall_thickness(s.points(), s.normals()).unwrap();
        assert!((w - 0.02).abs() < 1e-6 || (w - 0.03).abs() < 1e-6, "{w}");
    }

    #[test]
    fn nearest_direction_is_the_closest_lattice_point() {
        let dirs = Directions::new();
        for i in 0..500 {
            let z = -1.0 + 2.0 * (i as Real + 0.3) / 500.0;
            let phi = i as Real * 2.39996;
            let r = (1.0 - z * z).sqrt();
            let d = Vector3::new(r * phi.cos(), r * phi.sin(), z);
            let k = dirs.nearest(&d);
            let best = dirs.dirs.iter().map(|x| x.dot(&d)).fold(Real::NEG_INFINITY, Real::max);
            // Within the grid's cell of the best: under 2°.
            let (got, want) = (dirs.dirs[k].dot(&d).min(1.0).acos(), best.min(1.0).acos());
            assert!(got - want < 2f64.to_radians(), "{i}: {:.2}° vs {:.2}°", got.to_degrees(), want.to_degrees());
        }
    }

    #[test]
    fn a_cube_hides_nothing_and_a_channel_hides_its_low_views() {
        let dirs = Directions::new();
        let cube = Mesh::cuboid(Vector3::repeat(0.01));
        // The centre of the top face sees every direction above it.
        let m = Bvh::new(&cube, cube.diameter()).masks(&[Point3::new(0.0, 0.0, 0.01)], &[Vector3::z()], &dirs);
        for (k, d) in dirs.dirs.iter().enumerate() {
            assert_eq!(open(&m[0], k), d.z > 0.0, "{k}");
        }
        // A channel: a floor plate and two walls along y. From the middle of the floor, the
        // walls hide the directions towards them below about 65° of elevation; steep ones and
        // those along the channel stay open.
        let at = |x: Real, z: Real| {
            binpick_core::Pose::from_parts(
                binpick_core::Translation3::new(x, 0.0, z),
                binpick_core::UnitQuaternion::identity(),
            )
        };
        let parts = [
            Mesh::cuboid(Vector3::new(0.05, 0.05, 0.005)),
            Mesh::cuboid(Vector3::new(0.005, 0.05, 0.03)).transformed(&at(0.03, 0.03)),
            Mesh::cuboid(Vector3::new(0.005, 0.05, 0.03)).transformed(&at(-0.03, 0.03)),
        ];
        let (mut v, mut f) = (Vec::new(), Vec::new());
        for m in &parts {
            let base = v.len() as u32;
            v.extend_from_slice(m.vertices());
            f.extend(m.faces().iter().map(|t| t.map(|k| k + base)));
        }
        let channel = Mesh::new(v, f).unwrap();
        let m = Bvh::new(&channel, channel.diameter()).masks(&[Point3::new(0.0, 0.0, 0.005)], &[Vector3::z()], &dirs);
        let mut checked = 0;
        for (k, d) in dirs.dirs.iter().enumerate() {
            let elevation = d.z.asin().to_degrees();
            if d.x.abs() > 0.9 && elevation > 0.0 {
                assert!(!open(&m[0], k), "{k}: towards a wall at {elevation:.0}°");
                checked += 1;
            }
            if d.z > 0.95 || (d.y.abs() > 0.9 && elevation > 1.0) {
                assert!(open(&m[0], k), "{k}: at {elevation:.0}° along {d:?}");
                checked += 1;
            }
        }
        assert!(checked > 20, "{checked}");
    }
}
