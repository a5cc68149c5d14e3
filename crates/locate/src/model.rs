//! The model: a CAD part sampled into oriented points, and its dipole relation table.
//!
//! Section II.A of the bin-picking paper: the model's relation table holds dipoles indexed by
//! their four quantised invariants. binpick fills it with *every* ordered pair of model
//! samples at build time — the limit that the paper's alternating fill approaches as the model
//! table "stays constant … well filled" — so that at run time each scan dipole meets all
//! similar model dipoles at once, and the table can be cached on disk ([`Model::to_bytes`]).
//!
//! Choices where the paper is silent:
//! - samples are spaced `sampling × diameter` apart (voxel thinning of a dense area-weighted
//!   sample, keeping the sample nearest each voxel's centre, so normals at sharp edges stay
//!   exact); the distance cells are one spacing wide, the angle cells `angle_step`;
//! - no mesh is refused for its size or layout: the spacing adapts so that the samples number
//!   [`MIN_SAMPLES`] to [`MAX_SAMPLES`], crease samples are spread to a budget
//!   ([`crate::edges::CREASE_BUDGET`]), and coincident vertices are welded before creases are
//!   sought (an exporter that writes three vertices per face has the same creases);
//! - pairs shorter than `min_pair × diameter` carry little information about the pose and are
//!   left out, as are pairs whose normals point away from each other by more than ~135°: a
//!   single-view scan never sees both (opposite faces of a plate);
//! - the table is dense (cell → range of pairs), so a lookup is two array reads.

use binpick_core::{CalibratedBin, Mesh, Point3, Real, Vector3};
use kiddo::ImmutableKdTree;
use rayon::prelude::*;

use crate::error::{LocateError, Result};
use crate::features::{dipole_invariants, tripole_canonical, DipoleGrid, TripoleGrid};
use crate::voxel::thin_nearest;

/// How a model is built.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelOptions {
    /// Sample spacing as a fraction of the part's diameter, widened or narrowed where that
    /// would give more than [`MAX_SAMPLES`] or fewer than [`MIN_SAMPLES`] samples
    /// ([`Model::spacing`] is the one used).
    pub sampling: Real,
    /// Width of an angle cell of the relation table, radians.
    pub angle_step: Real,
    /// Shortest pair in the table, as a fraction of the diameter.
    pub min_pair: Real,
    /// Seed of the surface sampling.
    pub seed: u64,
}

impl Default for ModelOptions {
    /// Spacing 4 % of the diameter (a 70 mm gear: 2.8 mm, ~1,400 samples), 12° angle cells,
    /// pairs from 10 % of the diameter.
    fn default() -> Self {
        Self { sampling: 0.04, angle_step: 12f64.to_radians(), min_pair: 0.1, seed: 0 }
    }
}

impl ModelOptions {
    /// Checks the options.
    ///
    /// # Errors
    /// [`LocateError::InvalidParameter`] naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        if !(self.sampling.is_finite() && (0.005..=0.5).contains(&self.sampling)) {
            return Err(LocateError::param(
                "sampling",
                self.sampling,
                "must be in [0.005, 0.5] (fraction of the diameter)",
            ));
        }
        if !(self.angle_step.is_finite() && (1f64.to_radians()..=1.6).contains(&self.angle_step)) {
            return Err(LocateError::param("angle_step", self.angle_step, "must be in [1°, ~90°] (radians)"));
        }
        if !(self.min_pair.is_finite() && (0.0..0.9).contains(&self.min_pair)) {
            return Err(LocateError::param("min_pair", self.min_pair, "must be in [0, 0.9)"));
        }
        Ok(())
    }
}

/// Normals of a pair this far from antiparallel (cosine) are never seen together.
const COVISIBLE_COS: Real = -0.7;
/// At most this many samples (the table grows with the square): a part with more surface
/// than that at the asked spacing is sampled more coarsely.
pub const MAX_SAMPLES: usize = 6000;
/// At least this many samples: a slender part (a pin, a thin bracket) is sampled more
/// finely than the asked spacing, or its few samples would not describe it.
pub const MIN_SAMPLES: usize = 200;
/// A cache file may hold at most this many crease samples.
const MAX_EDGE_SAMPLES: usize = 200_000;
/// The smallest and largest parts binpick models, metres across.
pub const PART_SIZE: std::ops::RangeInclusive<Real> = 0.001..=3.0;

/// Checks a part's size (its diameter, metres) against [`PART_SIZE`], with a hint about the
/// mesh's unit: CAD files are often in millimetres, which read as metres make a 40 mm part
/// 40 m across.
///
/// # Errors
/// [`LocateError::Model`] saying what is wrong and how to fix it.
pub fn check_part_size(diameter: Real) -> Result<()> {
    if !diameter.is_finite() || diameter <= 0.0 {
        return Err(LocateError::Model(format!("the mesh is degenerate (diameter {diameter:e} m)")));
    }
    if diameter > *PART_SIZE.end() {
        return Err(LocateError::Model(format!(
            "the part is {diameter:.4} m across: binpick takes meshes in metres, and this looks like {} \
             (give the mesh unit: --mesh-unit {}, or mesh_unit in cell.toml)",
            if diameter > 3000.0 { "micrometres" } else { "millimetres" },
            if diameter > 3000.0 { "0.000001" } else { "0.001" },
        )));
    }
    if diameter < *PART_SIZE.start() {
        return Err(LocateError::Model(format!(
            "the part is {:.4} mm across, under 1 mm: binpick takes meshes in metres; a mesh in other units \
             needs its unit (--mesh-unit, or mesh_unit in cell.toml)",
            diameter * 1e3
        )));
    }
    Ok(())
}

/// A part ready for localisation.
#[derive(Clone)]
pub struct Model {
    pub(crate) options: ModelOptions,
    pub(crate) fingerprint: u64,
    pub(crate) diameter: Real,
    pub(crate) spacing: Real,
    pub(crate) centre: Point3,
    pub(crate) points: Vec<Point3>,
    pub(crate) normals: Vec<Vector3>,
    pub(crate) grid: DipoleGrid,
    pub(crate) starts: Vec<u32>,
    pub(crate) pairs: Vec<[u32; 2]>,
    pub(crate) tree: ImmutableKdTree<Real, 3>,
    /// The samples' centroid and principal axes: a part turned half a turn about one of them
    /// shows much the same faces, so the search tries those turns.
    pub(crate) centroid: Point3,
    pub(crate) turn_axes: Vec<Vector3>,
    /// The part's wall thickness ([`crate::visibility::Bvh::wall_thickness`]), metres.
    pub(crate) wall: Real,
    /// Crease-edge samples and the normals of their two faces ([`crate::edges`]).
    pub(crate) edge_points: Vec<Point3>,
    pub(crate) edge_sides: Vec<crate::edges::CreaseSide>,
    /// Tripoles (section III.C): crease samples thinned to the spacing, and a table of random
    /// triangles among them indexed by their sorted side lengths.
    pub(crate) tri_points: Vec<Point3>,
    pub(crate) tri_grid: TripoleGrid,
    pub(crate) tri_starts: Vec<u32>,
    pub(crate) tri_triples: Vec<[u32; 3]>,
    /// Every other sample in a seeded random order (ICP's coarse passes).
    pub(crate) half_points: Vec<Point3>,
    pub(crate) half_normals: Vec<Vector3>,
    /// Per sample, the view directions from which the part itself does not hide it
    /// ([`crate::visibility`]).
    pub(crate) masks: Vec<[u64; crate::visibility::WORDS]>,
}

impl std::fmt::Debug for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Model")
            .field("diameter", &self.diameter)
            .field("spacing", &self.spacing)
            .field("samples", &self.points.len())
            .field("pairs", &self.pairs.len())
            .finish()
    }
}

impl Model {
    /// The derived parts: search trees, the ICP subset, principal axes.
    #[allow(clippy::too_many_arguments)]
    fn assemble(
        options: ModelOptions,
        fingerprint: u64,
        diameter: Real,
        spacing: Real,
        centre: Point3,
        points: Vec<Point3>,
        normals: Vec<Vector3>,
        grid: DipoleGrid,
        starts: Vec<u32>,
        pairs: Vec<[u32; 2]>,
        edges: (Vec<Point3>, Vec<crate::edges::CreaseSide>),
        masks: Vec<[u64; crate::visibility::WORDS]>,
        wall: Real,
    ) -> Model {
        let tree = tree_of(&points);
        let (half_points, half_normals) = half_of(&points, &normals, options.seed);
        // Tripoles on the sharp creases only: the depth edges of a scan of planar faces.
        let sharp: Vec<Point3> = edges.0.iter().zip(&edges.1).filter(|(_, s)| s.is_sharp()).map(|(p, _)| *p).collect();
        let tri_points: Vec<Point3> = crate::voxel::thin_nearest(&sharp, spacing).iter().map(|&i| sharp[i]).collect();
        let tri_grid = TripoleGrid { step: spacing, cells: (diameter / spacing).floor() as u32 + 1 };
        let (tri_starts, tri_triples) =
            build_tripoles(&tri_points, &tri_grid, options.min_pair * diameter, options.seed);
        let centroid = Point3::from(points.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / points.len() as Real);
        let mut cov = binpick_core::Matrix3::zeros();
        for p in &points {
            let d = p - centroid;
            cov += d * d.transpose();
        }
        let eig = cov.symmetric_eigen();
        let axes = [0, 1, 2].map(|k| eig.eigenvectors.column(k).into_owned());
        // Turns under which the part maps onto itself (a gear about its axis) change nothing.
        let turn_axes: Vec<Vector3> = axes
            .into_iter()
            .filter(|a| {
                let r = binpick_core::UnitQuaternion::from_scaled_axis(a * std::f64::consts::PI);
                let moved = points.iter().map(|p| centroid + r * (p - centroid));
                let d: Real = moved
                    .map(|q| tree.nearest_one::<kiddo::SquaredEuclidean>(&[q.x, q.y, q.z]).distance.sqrt())
                    .sum::<Real>()
                    / points.len() as Real;
                d > 0.25 * spacing
            })
            .collect();
        Model {
            options,
            fingerprint,
            diameter,
            spacing,
            centre,
            points,
            normals,
            grid,
            starts,
            pairs,
            tree,
            centroid,
            wall,
            turn_axes,
            edge_points: edges.0,
            tri_points,
            tri_grid,
            tri_starts,
            tri_triples,
            edge_sides: edges.1,
            half_points,
            half_normals,
            masks,
        }
    }

    /// Samples the mesh and builds the relation table.
    ///
    /// # Errors
    /// [`LocateError::Model`] for a mesh without area or extent, and bad options.
    pub fn build(mesh: &Mesh, options: &ModelOptions) -> Result<Model> {
        options.validate()?;
        if mesh.is_empty() {
            return Err(LocateError::Model("the mesh has no triangles".into()));
        }
        let area = mesh.area();
        let diameter = mesh.diameter();
        if !(area > 0.0 && diameter > 0.0 && area.is_finite() && diameter.is_finite()) {
            return Err(LocateError::Model(format!(
                "the mesh is degenerate (area {area:e} m², diameter {diameter:e} m)"
            )));
        }
        check_part_size(diameter)?;
        let (spacing, points, normals) = sample_to_budget(mesh, area, options.sampling * diameter, options.seed)?;
        let centre = mesh.bounds().map(|b| b.center()).unwrap_or_else(Point3::origin);
        let grid = DipoleGrid::new(spacing, diameter, options.angle_step);
        let (starts, pairs) = build_table(&points, &normals, &grid, options.min_pair * diameter);
        // Creases exist only between faces that share their vertices.
        let welded = mesh.welded(WELD_TOLERANCE * diameter);
        let edges = crate::edges::crease_samples(
            &welded,
            spacing / 3.0,
            crate::edges::CREASE_BUDGET,
            crate::edges::CONTOUR_COS,
        );
        let bvh = crate::visibility::Bvh::new(mesh, diameter);
        let masks = bvh.masks(&points, &normals, crate::visibility::directions());
        // On an even sample of the surface (the thinned samples under-represent a thin
        // part's faces: both fall into one voxel). An open surface (no other side): the
        // spacing.
        let even = mesh.sample_surface(2000, options.seed ^ 0x3a11)?;
        let wall = bvh.wall_thickness(even.points(), even.normals()).unwrap_or(spacing);
        Ok(Model::assemble(
            *options,
            mesh.fingerprint(),
            diameter,
            spacing,
            centre,
            points,
            normals,
            grid,
            starts,
            pairs,
            edges,
            masks,
            wall,
        ))
    }

    /// The part's diameter (largest distance between two vertices), metres.
    pub fn diameter(&self) -> Real {
        self.diameter
    }

    /// The sample spacing, metres.
    pub fn spacing(&self) -> Real {
        self.spacing
    }

    /// The model samples (part frame).
    pub fn points(&self) -> &[Point3] {
        &self.points
    }

    /// The samples' outward unit normals.
    pub fn normals(&self) -> &[Vector3] {
        &self.normals
    }

    /// The centre of the part's bounding box (part frame).
    pub fn centre(&self) -> Point3 {
        self.centre
    }

    /// Number of dipoles in the relation table.
    pub fn pair_count(&self) -> usize {
        self.pairs.len()
    }

    /// The options it was built with.
    pub fn options(&self) -> &ModelOptions {
        &self.options
    }

    /// The fingerprint of the mesh it was built from ([`Mesh::fingerprint`]).
    pub fn fingerprint(&self) -> u64 {
        self.fingerprint
    }

    /// Number of tripoles in the tripole table.
    pub fn tripole_count(&self) -> usize {
        self.tri_triples.len()
    }

    /// The part's wall thickness: the median distance through the part from its surface
    /// along the inward normal (a plate's thickness, a tube's wall), metres.
    pub fn wall(&self) -> Real {
        self.wall
    }

    /// `bin` for locating this part: its margin at most half the part's wall thickness, so
    /// that a thin part lying flat (a washer, a snap ring, a sheet-metal bracket) is not
    /// taken for the floor.
    pub fn bin_for_part(&self, bin: &CalibratedBin) -> CalibratedBin {
        CalibratedBin { margin: bin.margin.min(self.wall / 2.0), ..*bin }
    }

    /// Number of crease samples (edge alignment and check).
    pub fn crease_count(&self) -> usize {
        self.edge_points.len()
    }

    /// The sensor's position in the part frame for `T_cam_part` = `pose`, and the index of
    /// the nearest view direction of the self-occlusion masks.
    #[inline]
    pub(crate) fn view_of(&self, pose: &binpick_core::Pose) -> (Vector3, usize) {
        let cam = pose.rotation.inverse() * -pose.translation.vector;
        let d = (cam - self.centroid.coords).try_normalize(1e-12).unwrap_or_else(Vector3::z);
        (cam, crate::visibility::directions().nearest(&d))
    }

    /// Whether sample `i` is unobstructed by the part from view direction `k`.
    #[inline(always)]
    pub(crate) fn unhidden(&self, i: usize, k: usize) -> bool {
        crate::visibility::open(&self.masks[i], k)
    }

    /// The model tripoles in a table cell (vertices in canonical order).
    #[inline]
    pub(crate) fn cell_triples(&self, cell: u32) -> &[[u32; 3]] {
        let (a, b) = (self.tri_starts[cell as usize] as usize, self.tri_starts[cell as usize + 1] as usize);
        &self.tri_triples[a..b]
    }

    /// The model dipoles in a table cell.
    #[inline]
    pub(crate) fn cell_pairs(&self, cell: u32) -> &[[u32; 2]] {
        let (a, b) = (self.starts[cell as usize] as usize, self.starts[cell as usize + 1] as usize);
        &self.pairs[a..b]
    }
}

/// Vertices closer than this fraction of the diameter are one vertex (1 µm on a 1 m part:
/// far below any CAD feature, far above an exporter's rounding).
const WELD_TOLERANCE: Real = 1e-6;

/// Surface samples `spacing` apart, the spacing widened or narrowed until their number lies
/// within [`MIN_SAMPLES`]..=[`MAX_SAMPLES`]: the spacing used and the samples.
fn sample_to_budget(
    mesh: &Mesh,
    area: Real,
    mut spacing: Real,
    seed: u64,
) -> Result<(Real, Vec<Point3>, Vec<Vector3>)> {
    for _ in 0..8 {
        // Twenty dense samples per final sample, then one per voxel.
        let expected = (area / (spacing * spacing)).ceil().min(1e7) as usize;
        let dense = mesh.sample_surface((20 * expected).clamp(2000, 2_000_000), seed)?;
        let keep = thin_nearest(dense.points(), spacing);
        let n = keep.len();
        // The count falls with the square of the spacing; aim inside the bounds.
        let scale = if n > MAX_SAMPLES {
            (n as Real / (0.95 * MAX_SAMPLES as Real)).sqrt()
        } else if n < MIN_SAMPLES {
            (n.max(1) as Real / (1.1 * MIN_SAMPLES as Real)).sqrt()
        } else {
            let points = keep.iter().map(|&i| dense.points()[i]).collect();
            let normals = keep.iter().map(|&i| dense.normals()[i]).collect();
            return Ok((spacing, points, normals));
        };
        spacing *= scale;
    }
    Err(LocateError::Model(format!(
        "no sample spacing gives {MIN_SAMPLES} to {MAX_SAMPLES} surface samples (last tried {:.3} mm)",
        spacing * 1e3
    )))
}

/// Every other point of a seeded random permutation.
fn half_of(points: &[Point3], normals: &[Vector3], seed: u64) -> (Vec<Point3>, Vec<Vector3>) {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x4a1f);
    let mut idx: Vec<usize> = (0..points.len()).collect();
    for i in (1..idx.len()).rev() {
        idx.swap(i, rng.random_range(0..=i));
    }
    let keep: Vec<usize> = idx.into_iter().step_by(2).collect();
    (keep.iter().map(|&i| points[i]).collect(), keep.iter().map(|&i| normals[i]).collect())
}

pub(crate) fn tree_of(points: &[Point3]) -> ImmutableKdTree<Real, 3> {
    let arr: Vec<[Real; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
    ImmutableKdTree::new_from_slice(&arr)
}

/// The dense relation table: `starts[c]..starts[c + 1]` are the pairs of cell `c`.
fn build_table(points: &[Point3], normals: &[Vector3], grid: &DipoleGrid, min_d: Real) -> (Vec<u32>, Vec<[u32; 2]>) {
    let n = points.len();
    let cells: Vec<Vec<(u32, u32)>> = (0..n)
        .into_par_iter()
        .map(|i| {
            let mut out = Vec::with_capacity(n);
            for j in 0..n {
                if i == j || normals[i].dot(&normals[j]) < COVISIBLE_COS {
                    continue;
                }
                let Some(f) = dipole_invariants(&points[i], &normals[i], &points[j], &normals[j]) else { continue };
                if f.d < min_d {
                    continue;
                }
                if let Some(c) = grid.cell(&f) {
                    out.push((c, j as u32));
                }
            }
            out
        })
        .collect();
    bucket_by_cell(
        grid.len(),
        cells.iter().enumerate().flat_map(|(i, row)| row.iter().map(move |&(c, j)| (c, [i as u32, j]))),
    )
}

/// A dense table from (cell, entry) pairs: `starts[c]..starts[c + 1]` index cell `c`'s
/// entries, which keep the order they came in (a counting sort in two passes).
fn bucket_by_cell<T: Copy + Default>(
    cells: usize,
    entries: impl Iterator<Item = (u32, T)> + Clone,
) -> (Vec<u32>, Vec<T>) {
    let mut starts = vec![0u32; cells + 1];
    for (c, _) in entries.clone() {
        starts[c as usize + 1] += 1;
    }
    for c in 0..cells {
        starts[c + 1] += starts[c];
    }
    let mut fill = starts.clone();
    let mut out = vec![T::default(); starts[cells] as usize];
    for (c, t) in entries {
        out[fill[c as usize] as usize] = t;
        fill[c as usize] += 1;
    }
    (starts, out)
}

/// Random triangles among the crease points: this many per point, at most.
const TRIPOLES_PER_POINT: usize = 3000;

/// The tripole table: random triangles (seeded) of crease points with every side at least
/// `min_d`, vertices in canonical order, indexed by their sorted sides.
fn build_tripoles(points: &[Point3], grid: &TripoleGrid, min_d: Real, seed: u64) -> (Vec<u32>, Vec<[u32; 3]>) {
    use rand::{RngExt, SeedableRng};
    let n = points.len();
    let mut cells: Vec<(u32, [u32; 3])> = Vec::new();
    if n >= 3 {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x7219);
        let want = (n * TRIPOLES_PER_POINT).min(n * (n - 1) * (n - 2) / 6);
        let mut tries = 0;
        while cells.len() < want && tries < 4 * want {
            tries += 1;
            let idx = [rng.random_range(0..n), rng.random_range(0..n), rng.random_range(0..n)];
            if idx[0] == idx[1] || idx[1] == idx[2] || idx[0] == idx[2] {
                continue;
            }
            let tri = [points[idx[0]], points[idx[1]], points[idx[2]]];
            let Some((q, sides)) = tripole_canonical(tri) else { continue };
            if sides[2] < min_d {
                continue;
            }
            let Some(c) = grid.cell(&sides) else { continue };
            // The canonical order of the vertices, as indices.
            let order = q.map(|p| idx[tri.iter().position(|t| *t == p).unwrap_or(0)] as u32);
            cells.push((c, order));
        }
    }
    bucket_by_cell(grid.len(), cells.into_iter())
}

// ---- the cache file ----

const MAGIC: &[u8; 8] = b"BPMODEL\n";
/// Version of the `.bpm` format; a file of another version is rejected (rebuild it). Version
/// 3 checksums words, not bytes.
pub const FORMAT_VERSION: u32 = 3;

/// The file's checksum: FNV-1a's step on little-endian 64-bit words in four interleaved lanes
/// (then the remaining bytes, and the lanes folded together). A byte at a time, a 50 MB
/// table (a bearing's 5.5 million dipoles) took most of a second's tenth to check on every
/// load; the lanes' multiplications do not wait on one another.
fn checksum(bytes: &[u8]) -> u64 {
    const PRIME: u64 = 0x100_0000_01b3;
    let mut lanes = [0xcbf2_9ce4_8422_2325u64; 4];
    let mut blocks = bytes.chunks_exact(32);
    for block in &mut blocks {
        for (lane, w) in lanes.iter_mut().zip(block.chunks_exact(8)) {
            let word = u64::from_le_bytes([w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7]]);
            *lane = (*lane ^ word).wrapping_mul(PRIME);
        }
    }
    let mut h = lanes[0];
    for &b in blocks.remainder() {
        h = (h ^ b as u64).wrapping_mul(PRIME);
    }
    for &lane in &lanes[1..] {
        h = (h ^ lane).wrapping_mul(PRIME);
    }
    h
}

impl Model {
    /// The model as a `.bpm` cache file: magic, format version, the mesh fingerprint, the
    /// options, samples and relation table, crease samples, the samples' self-occlusion
    /// masks, little-endian, and a trailing checksum.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = Vec::with_capacity(64 + self.points.len() * 48 + self.starts.len() * 4 + self.pairs.len() * 8);
        b.extend_from_slice(MAGIC);
        b.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        b.extend_from_slice(&self.fingerprint.to_le_bytes());
        let o = &self.options;
        for v in [o.sampling, o.angle_step, o.min_pair] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.extend_from_slice(&o.seed.to_le_bytes());
        for v in [self.diameter, self.spacing, self.centre.x, self.centre.y, self.centre.z] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.extend_from_slice(&(self.points.len() as u32).to_le_bytes());
        for (p, n) in self.points.iter().zip(&self.normals) {
            for v in p.coords.iter().chain(n.iter()) {
                b.extend_from_slice(&v.to_le_bytes());
            }
        }
        let g = &self.grid;
        b.extend_from_slice(&g.d_step.to_le_bytes());
        b.extend_from_slice(&g.angle_step.to_le_bytes());
        for v in [g.d_cells, g.a_cells, g.delta_cells] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.extend_from_slice(&(self.pairs.len() as u32).to_le_bytes());
        // Cell counts (u32 each) rather than cumulative starts: same size, checked on load.
        for c in 0..g.len() {
            b.extend_from_slice(&(self.starts[c + 1] - self.starts[c]).to_le_bytes());
        }
        for p in &self.pairs {
            b.extend_from_slice(&p[0].to_le_bytes());
            b.extend_from_slice(&p[1].to_le_bytes());
        }
        b.extend_from_slice(&(self.edge_points.len() as u32).to_le_bytes());
        for (p, side) in self.edge_points.iter().zip(&self.edge_sides) {
            let [n1, n2] = &side.normals;
            let [i1, i2] = &side.inward;
            for v in p.coords.iter().chain(n1.iter()).chain(n2.iter()).chain(i1.iter()).chain(i2.iter()) {
                b.extend_from_slice(&v.to_le_bytes());
            }
        }
        for m in &self.masks {
            for w in m {
                b.extend_from_slice(&w.to_le_bytes());
            }
        }
        b.extend_from_slice(&self.wall.to_le_bytes());
        let sum = checksum(&b);
        b.extend_from_slice(&sum.to_le_bytes());
        b
    }

    /// Reads a `.bpm` cache file. With `expected_fingerprint`, a cache of another mesh is
    /// rejected as stale.
    ///
    /// # Errors
    /// [`LocateError::Cache`] saying what is wrong: not a model file, another format version,
    /// corrupt or truncated, or stale.
    pub fn from_bytes(bytes: &[u8], expected_fingerprint: Option<u64>) -> Result<Model> {
        let bad = |s: &str| LocateError::Cache(s.to_string());
        if bytes.len() < 8 || &bytes[..8] != MAGIC {
            return Err(bad("not a binpick model file (build one with `binpick model build`)"));
        }
        if bytes.len() < 20 {
            return Err(bad("truncated"));
        }
        let (body, tail) = bytes.split_at(bytes.len() - 8);
        let mut r = Reader { b: body, at: 8 };
        let version = r.u32()?;
        if version != FORMAT_VERSION {
            return Err(LocateError::Cache(format!(
                "format version {version}, this binpick reads version {FORMAT_VERSION}: rebuild it with `binpick model build`"
            )));
        }
        if u64::from_le_bytes(tail.try_into().map_err(|_| bad("truncated"))?) != checksum(body) {
            return Err(bad("checksum mismatch: the file is corrupt or truncated"));
        }
        let fingerprint = r.u64()?;
        if let Some(e) = expected_fingerprint {
            if e != fingerprint {
                return Err(bad("stale: it was built from another mesh; rebuild it with `binpick model build`"));
            }
        }
        let options = ModelOptions { sampling: r.f64()?, angle_step: r.f64()?, min_pair: r.f64()?, seed: r.u64()? };
        options.validate().map_err(|e| LocateError::Cache(format!("bad options: {e}")))?;
        let (diameter, spacing) = (r.f64()?, r.f64()?);
        let centre = Point3::new(r.f64()?, r.f64()?, r.f64()?);
        let n = r.u32()? as usize;
        if !((8..=MAX_SAMPLES).contains(&n) && diameter > 0.0 && spacing > 0.0) {
            return Err(bad("implausible header"));
        }
        let mut points = Vec::with_capacity(n);
        let mut normals = Vec::with_capacity(n);
        for _ in 0..n {
            points.push(Point3::new(r.f64()?, r.f64()?, r.f64()?));
            normals.push(Vector3::new(r.f64()?, r.f64()?, r.f64()?));
        }
        if points.iter().any(|p| !p.coords.iter().all(|v| v.is_finite()))
            || normals.iter().any(|v| !v.iter().all(|x| x.is_finite()))
        {
            return Err(bad("non-finite sample"));
        }
        let (d_step, angle_step) = (r.f64()?, r.f64()?);
        let grid = DipoleGrid { d_step, angle_step, d_cells: r.u32()?, a_cells: r.u32()?, delta_cells: r.u32()? };
        if grid != DipoleGrid::new(spacing, diameter, options.angle_step) {
            return Err(bad("the table's grid does not match its options"));
        }
        let total = r.u32()? as usize;
        let mut starts = Vec::with_capacity(grid.len() + 1);
        starts.push(0u32);
        let mut acc: u64 = 0;
        for _ in 0..grid.len() {
            acc += r.u32()? as u64;
            if acc > total as u64 {
                return Err(bad("table counts exceed the pair count"));
            }
            starts.push(acc as u32);
        }
        if acc != total as u64 {
            return Err(bad("table counts do not add up to the pair count"));
        }
        // The table is most of the file: read in one slice.
        let raw = r.bytes(total.checked_mul(8).ok_or_else(|| bad("truncated"))?)?;
        let pairs: Vec<[u32; 2]> = raw
            .chunks_exact(8)
            .map(|c| [u32::from_le_bytes([c[0], c[1], c[2], c[3]]), u32::from_le_bytes([c[4], c[5], c[6], c[7]])])
            .collect();
        if pairs.iter().any(|&[i, j]| i as usize >= n || j as usize >= n) {
            return Err(bad("pair index beyond the samples"));
        }
        let ne = r.u32()? as usize;
        if ne > MAX_EDGE_SAMPLES {
            return Err(bad("implausible crease sample count"));
        }
        let mut edge_points = Vec::with_capacity(ne);
        let mut edge_sides = Vec::with_capacity(ne);
        for _ in 0..ne {
            edge_points.push(Point3::new(r.f64()?, r.f64()?, r.f64()?));
            let mut v = [Vector3::zeros(); 4];
            for x in &mut v {
                *x = Vector3::new(r.f64()?, r.f64()?, r.f64()?);
            }
            edge_sides.push(crate::edges::CreaseSide { normals: [v[0], v[1]], inward: [v[2], v[3]] });
        }
        let mut masks = Vec::with_capacity(n);
        for _ in 0..n {
            let mut m = [0u64; crate::visibility::WORDS];
            for w in &mut m {
                *w = r.u64()?;
            }
            masks.push(m);
        }
        let wall = r.f64()?;
        if !(wall.is_finite() && wall > 0.0 && wall <= 2.0 * diameter) {
            return Err(bad("implausible wall thickness"));
        }
        if r.at != body.len() {
            return Err(bad("trailing bytes"));
        }
        Ok(Model::assemble(
            options,
            fingerprint,
            diameter,
            spacing,
            centre,
            points,
            normals,
            grid,
            starts,
            pairs,
            (edge_points, edge_sides),
            masks,
            wall,
        ))
    }
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> Result<[u8; N]> {
        Ok(self.bytes(N)?.try_into().unwrap_or([0; N]))
    }
    /// The next `len` bytes.
    fn bytes(&mut self, len: usize) -> Result<&[u8]> {
        let end = self.at.checked_add(len).ok_or_else(|| LocateError::Cache("truncated".into()))?;
        let s = self.b.get(self.at..end).ok_or_else(|| LocateError::Cache("truncated".into()))?;
        self.at = end;
        Ok(s)
    }
    fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.take()?))
    }
    fn u64(&mut self) -> Result<u64> {
        Ok(u64::from_le_bytes(self.take()?))
    }
    fn f64(&mut self) -> Result<f64> {
        Ok(f64::from_le_bytes(self.take()?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use binpick_core::Vector3;

    fn cube() -> Mesh {
        Mesh::cuboid(Vector3::new(0.02, 0.015, 0.01))
    }

    #[test]
    fn table_holds_every_covisible_pair_once() {
        let m = Model::build(&cube(), &ModelOptions { sampling: 0.1, ..Default::default() }).unwrap();
        let n = m.points.len();
        assert!(n > 50, "{n}");
        let mut expected = 0;
        for i in 0..n {
            for j in 0..n {
                if i == j || m.normals[i].dot(&m.normals[j]) < COVISIBLE_COS {
                    continue;
                }
                let f = dipole_invariants(&m.points[i], &m.normals[i], &m.points[j], &m.normals[j]).unwrap();
                if f.d >= m.options.min_pair * m.diameter {
                    let c = m.grid.cell(&f).unwrap();
                    assert!(m.cell_pairs(c).contains(&[i as u32, j as u32]));
                    expected += 1;
                }
            }
        }
        assert_eq!(m.pair_count(), expected);
        // Opposite faces are never paired.
        assert!(m.pairs.iter().all(|&[i, j]| m.normals[i as usize].dot(&m.normals[j as usize]) >= COVISIBLE_COS));
    }

    #[test]
    fn cache_round_trips_and_rejects_bad_files() {
        let mesh = cube();
        let m = Model::build(&mesh, &ModelOptions { sampling: 0.1, ..Default::default() }).unwrap();
        let bytes = m.to_bytes();
        let back = Model::from_bytes(&bytes, Some(mesh.fingerprint())).unwrap();
        assert_eq!(back.points, m.points);
        assert_eq!(back.pairs, m.pairs);
        assert_eq!(back.starts, m.starts);
        let err = |b: &[u8], fp: Option<u64>| Model::from_bytes(b, fp).unwrap_err().to_string();
        assert!(err(b"solid cube\n", None).contains("not a binpick model"));
        assert!(err(&bytes[..bytes.len() / 2], None).contains("corrupt"));
        // A bit flipped anywhere in the body: the header, the table, the last bytes before
        // the checksum.
        for at in [200, bytes.len() / 2, bytes.len() - 9] {
            let mut flipped = bytes.clone();
            flipped[at] ^= 1;
            assert!(err(&flipped, None).contains("corrupt"), "{at}");
        }
        // A file of another version (the first, without self-occlusion masks; the second, with
        // a checksum of bytes; or a later one).
        for v in [1u8, 2, 4] {
            let mut other = bytes.clone();
            other[8] = v;
            assert!(err(&other, None).contains(&format!("version {v}")), "{v}");
        }
        assert_eq!(back.masks, m.masks);
        assert!(err(&bytes, Some(1234)).contains("stale"));
    }

    #[test]
    fn degenerate_meshes_are_errors() {
        let flat = Mesh::new(
            vec![Point3::origin(), Point3::new(0.01, 0.0, 0.0), Point3::new(0.02, 0.0, 0.0)],
            vec![[0, 1, 2]],
        )
        .unwrap();
        assert!(matches!(Model::build(&flat, &ModelOptions::default()), Err(LocateError::Model(_))));
        assert!(Model::build(&Mesh::default(), &ModelOptions::default()).is_err());
        assert!(Model::build(&cube(), &ModelOptions { sampling: Real::NAN, ..Default::default() }).is_err());
    }
}
