//! RANSAM search, multi-instance extraction and verification (sections II.A and III of the
//! bin-picking paper).
//!
//! One **round** samples scan dipoles from the live matching points — as many per part as the
//! live points may hold ([`LocateOptions::dipoles_per_part`], at least
//! [`LocateOptions::dipoles`]; where that is more than the least, a first round at the least
//! gives the first pose alone) — each a random point `u` and a
//! partner `v` drawn from the points within a part's diameter of it (a grid of
//! diameter-sized cells lists each cell's neighbourhood). Each dipole's cell of the model's
//! relation table holds the similar model dipoles — a *collision* — and up to
//! [`LocateOptions::per_cell`] of them, drawn at random, each give a pose hypothesis from the
//! two dipole frames. A hypothesis is scored by the number of model points that face the
//! sensor and land in a cell of the contact grid holding scan data, with the Monte-Carlo
//! quality forecast: the model points that the hypothesis' view direction may see (those the
//! part does not hide from it and whose normals do not turn away: a list per direction of the
//! self-occlusion table, made once per search) are visited in a fixed random order, and at
//! 1/16, 1/8, 1/4 and 1/2 of them the hypothesis is abandoned when even an optimistic
//! extrapolation of its hits so far (binomial upper bound) cannot beat the best hypothesis
//! found near the same place. Each place (a cell holding the hypothesis' centre, twice the
//! place radius wide: a third of the diameter, but at most half the part's wall, so that
//! slender parts side by side are different places) keeps its best.
//!
//! The places' best hypotheses are then taken best first. The candidates near one place
//! (up to [`LocateOptions::cluster`], other orientations there: a part turned over shows much
//! the same faces) are refined in parallel — point-to-plane ICP ([`crate::icp`]), then on
//! organised scans the edge alignment along the image plane ([`crate::refine`]) and a short
//! damped ICP — and the one that explains most competes with the same pose turned half a
//! turn about each principal axis of the part (moved along the line of sight onto the
//! measured surface and refined). The winner is verified: re-scored against the data not
//! yet explained, checked for free space (too many of its visible points in front of the
//! measured surface mean the sensor would have seen it, so it is not there) and for edges
//! (its occluding contour must lie on depth edges: the paper's edge check, which rejects a
//! part's face laid onto a larger surface), compared with the accepted poses (two poses are
//! the same part when the part's samples under one lie within a tenth of the diameter — or
//! the wall thickness, where less — of its surface under the other, on average: ADD-S, which
//! also folds the poses of a symmetric part into one), and accepted when it explains enough. The scan points it explains leave
//! the matching set and the contact grid. A place that failed is not refined again unless a
//! clearly better hypothesis turns up there; a round ends after
//! [`LocateOptions::max_misses`] failures in a row, and the next round searches what is left,
//! until [`LocateOptions::max_parts`] parts, a round that accepts nothing, or
//! [`LocateOptions::rounds`].
//!
//! Unorganised clouds get a depth image too: their z-buffer seen from the sensor at the
//! origin ([`Scan::from_cloud`]), so that the same checks apply.
//!
//! Determinism: a round's dipoles are split into a fixed number of chunks, each with its own
//! seeded generator, run in parallel and merged in chunk order — the same seed gives the
//! same poses on any number of threads. The optional time budget is the one exception.

use std::time::{Duration, Instant};

use binpick_core::{Point3, Pose, Real, Translation3, UnitQuaternion};
use kiddo::SquaredEuclidean;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::error::{LocateError, Result};
use crate::features::{dipole_frame, dipole_invariants};
use crate::icp::{icp, IcpOptions};
use crate::model::{tree_of, Model};
use crate::occupancy::Occupancy;
use crate::scan::Scan;
use crate::voxel::{cell_key, CellMap};

/// Which features RANSAM samples (`"dipole"` or `"tripole"` in a configuration file).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SearchMode {
    /// Oriented point pairs on the whole surface (section II.A).
    #[default]
    Dipole,
    /// Triangles of points on depth edges, no normals (section III.C): for parts made of
    /// planar faces, whose surface dipoles are ambiguous. Organised scans (or clouds, through
    /// their z-buffer) only.
    Tripole,
}

/// Search settings; the defaults suit parts of 2–20 cm in bins of a few hundred. A
/// configuration file (the cell's `[locate]`) may set any of them; the rest keep their
/// defaults.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LocateOptions {
    /// Features to sample (default dipoles).
    pub mode: SearchMode,
    /// Most parts to return (default 50).
    pub max_parts: usize,
    /// Least scan dipoles sampled per round (default 10,000), and those of the first round,
    /// which gives the first pose alone, where [`LocateOptions::dipoles_per_part`] asks for
    /// more.
    pub dipoles: usize,
    /// Scan dipoles per part the round's data may hold (default 1,500): a round samples
    /// `max(dipoles, dipoles_per_part × parts)`, where `parts` is the live scan points over the
    /// samples one part shows the sensor (the mean over view directions of the model's
    /// samples that face it and that the part does not hide), at most the parts still to be
    /// returned. A heap of many small parts thus gets as many dipoles on each part as a few
    /// large ones do: at 10,000 a round, a heap of 30 U-channels (74 parts' worth of points)
    /// had 135 dipoles per part, and poses straddling two channels won their places. 0 keeps
    /// every round at [`LocateOptions::dipoles`].
    pub dipoles_per_part: Real,
    /// Model dipoles tried per collision (default 3).
    pub per_cell: usize,
    /// Most rounds (default 8).
    pub rounds: usize,
    /// Contact cell edge, in sample spacings (default 0.7).
    pub contact: Real,
    /// Least number of model points in contact, as a fraction of the model's samples
    /// (default 0.05).
    pub min_inliers: Real,
    /// Least fraction of the visible model points in contact (default 0.4).
    pub min_quality: Real,
    /// Most fraction of the visible model points in front of the measured surface (default
    /// 0.12).
    pub max_violation: Real,
    /// ICP settings (`[locate.icp]`).
    pub icp: IcpOptions,
    /// Candidates at one place (other orientations) that are refined and compete (default 2).
    pub cluster: usize,
    /// A round ends after this many refined places in a row were rejected (the rest rank
    /// lower still): bounds the time on scans with much clutter (default 15). Of 973 poses
    /// accepted in 4 heaps of six corpus parts at the default and twice the sensor's noise,
    /// 96 % came after fewer than 10 misses in a row and 2 % after 15 or more (most of those
    /// the U-channel's at twice the noise); the next round searches what is left with fresh
    /// samples.
    pub max_misses: usize,
    /// Reach of the edge alignment along the image plane, in sample spacings (default 3).
    pub edge_reach: Real,
    /// Reach of the edge alignment about the line of sight, radians (default 0.25).
    pub edge_angle: Real,
    /// Least fraction of the visible crease samples within 1.5 px of a depth edge (organised
    /// scans; the paper's edge check; default 0.3).
    pub min_edge_support: Real,
    /// Poses whose confidence is within this share of the best left tie, and are ordered by
    /// place ([`LocateOptions::rank_level`]) rather than by confidence (the picking order; 0
    /// ranks by confidence alone). Default [`RANK_TIE`].
    pub rank_tie: Real,
    /// Of the tied poses, those whose centres lie within this fraction of the part's diameter
    /// of the nearest one's depth are level, and the one nearest the optical axis of them
    /// comes first. Default [`RANK_LEVEL`].
    pub rank_level: Real,
    /// Seed (default 0).
    pub seed: u64,
    /// Stop starting new rounds after this long (breaks determinism; `None` by default; not
    /// read from configuration files).
    #[serde(skip)]
    pub time_budget: Option<Duration>,
}

impl Default for LocateOptions {
    fn default() -> Self {
        Self {
            mode: SearchMode::Dipole,
            max_parts: 50,
            dipoles: 10_000,
            dipoles_per_part: 1_500.0,
            per_cell: 3,
            rounds: 8,
            contact: 0.7,
            min_inliers: 0.05,
            min_quality: 0.4,
            max_violation: 0.12,
            icp: IcpOptions::default(),
            cluster: 2,
            max_misses: 15,
            edge_reach: 3.0,
            edge_angle: 0.25,
            min_edge_support: 0.3,
            rank_tie: RANK_TIE,
            rank_level: RANK_LEVEL,
            seed: 0,
            time_budget: None,
        }
    }
}

impl LocateOptions {
    /// Checks the options.
    ///
    /// # Errors
    /// [`LocateError::InvalidParameter`] naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        let p = LocateError::param;
        if !(1..=10_000).contains(&self.max_parts) {
            return Err(p("max_parts", self.max_parts as f64, "must be in 1..=10000"));
        }
        if !(1..=10_000_000).contains(&self.dipoles) {
            return Err(p("dipoles", self.dipoles as f64, "must be in 1..=10^7"));
        }
        if !(self.dipoles_per_part.is_finite() && (0.0..=1e6).contains(&self.dipoles_per_part)) {
            return Err(p("dipoles_per_part", self.dipoles_per_part, "must be in [0, 10^6]"));
        }
        if !(1..=1000).contains(&self.per_cell) {
            return Err(p("per_cell", self.per_cell as f64, "must be in 1..=1000"));
        }
        if !(1..=1000).contains(&self.rounds) {
            return Err(p("rounds", self.rounds as f64, "must be in 1..=1000"));
        }
        if !(self.contact.is_finite() && (0.1..=5.0).contains(&self.contact)) {
            return Err(p("contact", self.contact, "must be in [0.1, 5] spacings"));
        }
        for (name, v) in [
            ("min_inliers", self.min_inliers),
            ("min_quality", self.min_quality),
            ("max_violation", self.max_violation),
        ] {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return Err(p(name, v, "must be in [0, 1]"));
            }
        }
        if self.max_misses == 0 {
            return Err(p("max_misses", 0.0, "must be at least 1"));
        }
        if !(1..=16).contains(&self.cluster) {
            return Err(p("cluster", self.cluster as f64, "must be in 1..=16"));
        }
        if !(self.edge_reach.is_finite() && (0.0..=20.0).contains(&self.edge_reach)) {
            return Err(p("edge_reach", self.edge_reach, "must be in [0, 20] spacings"));
        }
        if !(self.edge_angle.is_finite() && (0.0..=1.0).contains(&self.edge_angle)) {
            return Err(p("edge_angle", self.edge_angle, "must be in [0, 1] radians"));
        }
        if !(self.min_edge_support.is_finite() && (0.0..=1.0).contains(&self.min_edge_support)) {
            return Err(p("min_edge_support", self.min_edge_support, "must be in [0, 1]"));
        }
        for (name, v) in [("rank_tie", self.rank_tie), ("rank_level", self.rank_level)] {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return Err(p(name, v, "must be in [0, 1]"));
            }
        }
        if !(1..=1000).contains(&self.icp.iterations) {
            return Err(p("icp.iterations", self.icp.iterations as f64, "must be in 1..=1000"));
        }
        Ok(())
    }
}

/// A located part.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Located {
    /// `T_cam_part`.
    pub pose: Pose,
    /// Fraction of the model points facing the sensor that touch scan data.
    pub score: Real,
    /// Model points in contact.
    pub inliers: usize,
    /// Model points facing the sensor.
    pub visible: usize,
    /// ICP's final point-to-plane RMS residual, metres.
    pub rms: Real,
    /// Fraction of its visible crease samples within 1.5 px of a depth edge (1 when the scan
    /// is not organised).
    pub edge_support: Real,
}

impl Located {
    /// How much evidence the pose has: its contacts, times the share of its visible surface
    /// in contact, times the share of its outline on depth edges. The top pose is the one a
    /// robot picks first: a pose that many points support but that explains its own surface
    /// or outline only in part (one straddling two neighbours) ranks below a complete one.
    pub fn confidence(&self) -> Real {
        self.inliers as Real * self.score * self.edge_support
    }
}

/// Why refined candidates were not accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Rejections {
    /// The refined pose fell onto an accepted part.
    pub duplicate: usize,
    /// Too few contacts, or too small a share of the visible model in contact.
    pub score: usize,
    /// Too much of the part would lie in front of the measured surface.
    pub free_space: usize,
    /// Too few of its visible edges lie on depth edges.
    pub edges: usize,
}

/// Where the time went.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LocateTimings {
    /// Contact grid and index set-up.
    pub setup: Duration,
    /// Sampling and scoring hypotheses.
    pub search: Duration,
    /// ICP, verification and removal of explained points.
    pub refine: Duration,
    /// ICP, part of `refine`.
    pub icp: Duration,
    /// Removal of explained points, part of `refine`.
    pub removal: Duration,
    /// From the start until the first part was accepted.
    pub first_pose: Option<Duration>,
    /// Everything.
    pub total: Duration,
}

/// The result of [`locate`].
#[derive(Debug, Clone, PartialEq)]
pub struct LocateReport {
    /// The parts, the most certain first ([`Located::confidence`]).
    pub poses: Vec<Located>,
    /// Hypotheses generated.
    pub hypotheses: u64,
    /// Hypotheses scored to the end (not abandoned by the forecast).
    pub full_scores: u64,
    /// Rounds run.
    pub rounds: usize,
    /// ICP runs.
    pub icp_runs: usize,
    /// Refined candidates that were not accepted, by reason.
    pub rejected: Rejections,
    /// Stage times.
    pub timings: LocateTimings,
}

/// A model point counts as visible when the sensor sees it at less than ~70° incidence:
/// structured-light and laser sensors return little from steeper surfaces, so counting those
/// points would only lower the score of true poses.
pub(crate) const VISIBLE_COS: Real = 0.34;

/// Whether a surface point with unit normal `n` is seen from `view` (the vector from the
/// point to the sensor) at less than the visibility incidence.
#[inline(always)]
pub(crate) fn faces(n: &binpick_core::Vector3, view: &binpick_core::Vector3) -> bool {
    let d = n.dot(view);
    d > 0.0 && d * d > VISIBLE_COS * VISIBLE_COS * view.norm_squared()
}

/// Chunks per round (fixed, for determinism across thread counts).
const CHUNKS: usize = 8;

#[derive(Debug, Clone, Copy)]
struct Hypothesis {
    pose: Pose,
    contacts: u32,
}

/// Finds the parts of `model` in `scan` (see the module docs).
///
/// # Errors
/// Bad options. An empty scan or one with no part is not an error: the report has no poses.
pub fn locate(model: &Model, scan: &Scan, o: &LocateOptions) -> Result<LocateReport> {
    o.validate()?;
    let start = Instant::now();
    let mut report = LocateReport {
        poses: Vec::new(),
        hypotheses: 0,
        full_scores: 0,
        rounds: 0,
        icp_runs: 0,
        rejected: Rejections::default(),
        timings: Default::default(),
    };
    if scan.points.len() < 3 || scan.dense.is_empty() {
        report.timings.total = start.elapsed();
        return Ok(report);
    }
    let mut search = Search::new(model, scan, o, start, report)?;
    // Where the data hold many parts' worth of points, a first round at the least dipoles
    // gives the first pose alone, so that a robot can start while the dense rounds look for
    // the rest. The best-supported place of a sparse round is seldom wrong; the wrong poses
    // that dense rounds avoid lie further down (on 20 heaps of every corpus part: 197 wrong
    // with this first round, 184 with every round dense, 275 with every round sparse).
    let mut first = 0;
    if search.dipoles() > o.dipoles && o.rounds > 1 {
        if let Some(cands) = search.hypothesise(0, o.dipoles) {
            let t1 = Instant::now();
            search.verify(&cands, 1);
            search.report.timings.refine += t1.elapsed();
            first = 1;
        }
    }
    for round in first..o.rounds {
        if search.report.poses.len() >= o.max_parts || o.time_budget.is_some_and(|b| start.elapsed() > b) {
            break;
        }
        let dipoles = search.dipoles();
        let Some(cands) = search.hypothesise(round, dipoles) else { break };
        let t1 = Instant::now();
        let accepted = search.verify(&cands, usize::MAX);
        search.report.timings.refine += t1.elapsed();
        if accepted == 0 {
            break;
        }
    }
    let mut report = search.report;
    rank(&mut report.poses, &model.centre, model.diameter(), o.rank_tie, o.rank_level);
    report.timings.total = start.elapsed();
    Ok(report)
}

/// A search's state across its rounds: the contact grid and the scan points still to be
/// explained, the places refined and rejected, the report so far.
struct Search<'a> {
    model: &'a Model,
    scan: &'a Scan,
    o: &'a LocateOptions,
    start: Instant,
    min_contacts: u32,
    occ: Occupancy,
    /// The visiting order of the forecast, per view direction: the samples that may face a
    /// sensor in that direction and that the part does not hide from it.
    order: Vec<Vec<u32>>,
    /// Samples one part shows the sensor, the mean over view directions of `order`.
    seen_per_part: Real,
    tree: kiddo::ImmutableKdTree<Real, 3>,
    /// Dense points bucketed by half-diameter cells, for the removal of explained points.
    bucket: Real,
    dense_buckets: CellMap<Vec<u32>>,
    dense_alive: Vec<bool>,
    alive: Vec<bool>,
    edge_alive: Vec<bool>,
    /// Places refined and rejected, with their raw contacts.
    tabu: Vec<(Point3, u32)>,
    /// Two centres closer than this are one place.
    place: Real,
    report: LocateReport,
}

impl<'a> Search<'a> {
    fn new(
        model: &'a Model,
        scan: &'a Scan,
        o: &'a LocateOptions,
        start: Instant,
        report: LocateReport,
    ) -> Result<Self> {
        let n_model = model.points.len();
        let min_contacts = min_contacts(model, o);
        let occ = contact_grid(model, scan, o);
        let order = {
            let mut rng = ChaCha8Rng::seed_from_u64(o.seed ^ 0x0bde_5eed);
            let mut v: Vec<u32> = (0..n_model as u32).collect();
            for i in (1..v.len()).rev() {
                v.swap(i, rng.random_range(0..=i));
            }
            views_of(model, &v)
        };
        let seen_per_part = (order.iter().map(Vec::len).sum::<usize>() as Real / order.len().max(1) as Real).max(1.0);
        let tree = tree_of(&scan.points);
        let bucket = model.diameter / 2.0;
        let mut dense_buckets: CellMap<Vec<u32>> = CellMap::default();
        for (i, p) in scan.dense.iter().enumerate() {
            dense_buckets.entry(cell_key(p, 1.0 / bucket)).or_default().push(i as u32);
        }
        if o.mode == SearchMode::Tripole && model.tri_triples.is_empty() {
            return Err(LocateError::Model("the part has no crease edges for the tripole search".into()));
        }
        let mut s = Search {
            model,
            scan,
            o,
            start,
            min_contacts,
            occ,
            order,
            seen_per_part,
            tree,
            bucket,
            dense_buckets,
            dense_alive: vec![true; scan.dense.len()],
            alive: vec![true; scan.points.len()],
            edge_alive: vec![true; scan.edge_points.len()],
            tabu: Vec::new(),
            place: place_radius(model),
            report,
        };
        s.report.timings.setup = start.elapsed();
        Ok(s)
    }

    /// The dipoles of the next round: [`LocateOptions::dipoles_per_part`] times the parts the
    /// live data may hold, at least [`LocateOptions::dipoles`].
    fn dipoles(&self) -> usize {
        let o = self.o;
        // The parts the live data may hold, by surface points (also in the tripole search),
        // but no more than are still to be returned: a large scan of clutter (a real scene
        // around a small part) is not searched as if it were all parts.
        let live_points = self.alive.iter().filter(|&&a| a).count() as Real;
        let parts = (live_points / self.seen_per_part).min(o.max_parts.saturating_sub(self.report.poses.len()) as Real);
        (o.dipoles as Real).max(o.dipoles_per_part * parts) as usize
    }

    /// One round's hypotheses from `dipoles` scan dipoles, best first, one per place (none
    /// when too few points are left).
    fn hypothesise(&mut self, round: usize, dipoles: usize) -> Option<Vec<(u64, Hypothesis)>> {
        let (model, scan, o) = (self.model, self.scan, self.o);
        let (source, source_alive) = match o.mode {
            SearchMode::Dipole => (&scan.points, &self.alive),
            SearchMode::Tripole => (&scan.edge_points, &self.edge_alive),
        };
        let live: Vec<u32> = (0..source.len() as u32).filter(|&i| source_alive[i as usize]).collect();
        if live.len() < 3 {
            return None;
        }
        self.report.rounds = round + 1;
        let t0 = Instant::now();
        let sampler = PairSampler::new(source, &live, model.diameter);
        let ctx = Ctx { model, occ: &self.occ, order: &self.order, min_contacts: self.min_contacts };
        let per_chunk = dipoles.div_ceil(CHUNKS);
        let results: Vec<(CellMap<Hypothesis>, u64, u64)> = (0..CHUNKS)
            .into_par_iter()
            .map(|c| {
                let seed = o.seed.wrapping_mul(0x9e37_79b9).wrapping_add((round * CHUNKS + c) as u64);
                match o.mode {
                    SearchMode::Dipole => search_chunk(&ctx, scan, &sampler, per_chunk, o.per_cell, seed),
                    SearchMode::Tripole => search_chunk_tripoles(&ctx, scan, &sampler, per_chunk, o.per_cell, seed),
                }
            })
            .collect();
        let mut places: CellMap<Hypothesis> = CellMap::default();
        for (map, h, f) in results {
            self.report.hypotheses += h;
            self.report.full_scores += f;
            for (k, hyp) in map {
                let e = places.entry(k).or_insert(hyp);
                if hyp.contacts > e.contacts {
                    *e = hyp;
                }
            }
        }
        let mut cands: Vec<(u64, Hypothesis)> = places.into_iter().collect();
        cands.sort_by(|a, b| b.1.contacts.cmp(&a.1.contacts).then(a.0.cmp(&b.0)));
        self.report.timings.search += t0.elapsed();
        Some(cands)
    }

    /// Greedy, best first. The candidates near the best remaining one (other orientations at
    /// the same place: a part turned over shows much the same faces) compete: each is refined,
    /// and the one that explains most goes on to verification. Accepts at most `limit` poses;
    /// returns the poses accepted.
    fn verify(&mut self, cands: &[(u64, Hypothesis)], limit: usize) -> usize {
        let (model, o, place) = (self.model, self.o, self.place);
        let mut accepted_here = 0;
        let mut consumed = vec![false; cands.len()];
        let centres: Vec<Point3> = cands.iter().map(|(_, h)| h.pose * model.centre).collect();
        let mut misses = 0;
        for c0 in 0..cands.len() {
            if self.report.poses.len() >= o.max_parts || misses >= o.max_misses || accepted_here >= limit {
                break;
            }
            if consumed[c0] {
                continue;
            }
            let cluster: Vec<usize> = (c0..cands.len())
                .filter(|&k| !consumed[k] && (centres[k] - centres[c0]).norm() < place)
                .take(o.cluster)
                .collect();
            for &k in &cluster {
                consumed[k] = true;
            }
            if self.report.poses.iter().any(|l| (l.pose * model.centre - centres[c0]).norm() < place) {
                continue;
            }
            // A place that was refined and rejected is not refined again unless a clearly
            // better hypothesis turns up there (the data only lose points between rounds).
            let raw = cands[c0].1.contacts;
            if self.tabu.iter().any(|(c, n)| (c - centres[c0]).norm() < place && raw as Real <= 1.1 * *n as Real) {
                continue;
            }
            let ti = Instant::now();
            let env = RefineEnv {
                model,
                scan: self.scan,
                occ: &self.occ,
                tree: &self.tree,
                o,
                min_contacts: self.min_contacts,
            };
            let refined: Vec<Refined> = cluster.par_iter().filter_map(|&k| env.refine(&cands[k].1.pose)).collect();
            self.report.timings.icp += ti.elapsed();
            self.report.icp_runs += refined.len();
            // Counted as a miss until accepted below.
            misses += !refined.is_empty() as usize;
            let Some(best) =
                refined.into_iter().max_by(|a, b| a.contacts.cmp(&b.contacts).then(b.rms.total_cmp(&a.rms)))
            else {
                self.report.rejected.score += 1;
                self.tabu.push((centres[c0], raw));
                continue;
            };
            let best = env.try_turned(best);
            if self.report.poses.iter().any(|l| same_part(model, &l.pose, &best.pose)) {
                self.report.rejected.duplicate += 1;
                continue;
            }
            if let Some(bound) = best.failed_bound(o, self.min_contacts) {
                *match bound {
                    Bound::Score => &mut self.report.rejected.score,
                    Bound::FreeSpace => &mut self.report.rejected.free_space,
                    Bound::Edges => &mut self.report.rejected.edges,
                } += 1;
                self.tabu.push((centres[c0], raw));
                continue;
            }
            self.accept(&best);
            accepted_here += 1;
            misses = 0;
        }
        accepted_here
    }

    /// Accepts a pose: the points it explains leave the matching set and the contact grid.
    fn accept(&mut self, best: &Refined) {
        let tr = Instant::now();
        let (model, scan, pose) = (self.model, self.scan, best.pose);
        let alive = &mut self.alive;
        remove_explained(
            model,
            &pose,
            &scan.dense,
            &self.dense_buckets,
            self.bucket,
            &mut self.dense_alive,
            &mut self.occ,
            |i| alive[i] = false,
            &scan.points,
            &self.tree,
        );
        kill_edge_points(model, &pose, &scan.edge_points, &mut self.edge_alive);
        self.report.timings.removal += tr.elapsed();
        self.report.poses.push(Located {
            pose,
            score: best.contacts as Real / best.visible.max(1) as Real,
            inliers: best.contacts as usize,
            visible: best.visible as usize,
            rms: best.rms,
            edge_support: best.edge_support,
        });
        if self.report.timings.first_pose.is_none() {
            self.report.timings.first_pose = Some(self.start.elapsed());
        }
    }
}

/// Confidences within this share of the best left are a tie (the default of
/// [`LocateOptions::rank_tie`]).
pub const RANK_TIE: Real = 0.5;

/// Tied poses whose depths differ by less than this fraction of the part's diameter are level
/// (the default of [`LocateOptions::rank_level`]).
pub const RANK_LEVEL: Real = 0.1;

/// Orders the poses for picking: repeatedly, of the poses left whose confidence is within
/// `tie` of the best left, those within `level` diameters of the nearest one's depth (the top
/// of a heap), and of these the one nearest the optical axis, first.
///
/// Parts that are equally complete (a spread bin of whole parts) have confidences a few per
/// cent apart that move with the search's seed, and parts side by side on a floor have depths
/// a fraction of a millimetre apart that move with the noise: ranking by either alone made the
/// top pose a different part for each seed. Of the parts at the top of the heap, the one
/// nearest the middle of the view (away from the walls) is what a picker wants, and its
/// lateral place differs from its neighbours' by centimetres, not by noise.
fn rank(poses: &mut Vec<Located>, centre: &Point3, diameter: Real, tie: Real, level: Real) {
    let mut rest = std::mem::take(poses);
    let at = |l: &Located| l.pose * centre;
    while !rest.is_empty() {
        let best = rest.iter().map(Located::confidence).fold(Real::NEG_INFINITY, Real::max);
        let tied: Vec<usize> = (0..rest.len()).filter(|&i| rest[i].confidence() >= (1.0 - tie) * best).collect();
        let top = tied.iter().map(|&i| at(&rest[i]).z).fold(Real::INFINITY, Real::min);
        let lateral = |i: usize| {
            let c = at(&rest[i]);
            c.x.hypot(c.y)
        };
        let pick = tied
            .iter()
            .copied()
            .filter(|&i| at(&rest[i]).z <= top + level * diameter)
            .min_by(|&a, &b| lateral(a).total_cmp(&lateral(b)))
            .unwrap_or(0);
        poses.push(rest.remove(pick));
    }
}

/// What the verification makes of a given pose ([`check_pose`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseCheck {
    /// The pose after refinement (ICP and the edge alignment), `T_cam_part`.
    pub refined: Pose,
    /// Model points in contact with the scan, before and after refinement.
    pub contacts: (u32, u32),
    /// Model points facing the sensor and not hidden by the part itself, after refinement.
    pub visible: u32,
    /// Visible points in front of the measured surface, after refinement.
    pub violations: u32,
    /// Share of the visible outline on depth edges, after refinement.
    pub edge_support: Real,
    /// Whether the refined pose passes the acceptance bounds of `o`.
    pub accepted: bool,
}

/// Refines and verifies one pose as [`locate`] would a hypothesis at it, against the whole
/// scan: for finding out why a part that is there was not returned (its true pose fails a
/// bound) or why a returned pose was accepted.
///
/// # Errors
/// Bad options.
pub fn check_pose(model: &Model, scan: &Scan, pose: &Pose, o: &LocateOptions) -> Result<PoseCheck> {
    o.validate()?;
    let occ = contact_grid(model, scan, o);
    let tree = tree_of(&scan.points);
    let min_contacts = min_contacts(model, o);
    let env = RefineEnv { model, scan, occ: &occ, tree: &tree, o, min_contacts };
    let before = full_score(model, &occ, pose).0;
    let r = env.refine_from(pose);
    Ok(match r {
        Some(r) => PoseCheck {
            refined: r.pose,
            contacts: (before, r.contacts),
            visible: r.visible,
            violations: r.violations,
            edge_support: r.edge_support,
            accepted: r.failed_bound(o, min_contacts).is_none(),
        },
        None => PoseCheck {
            refined: *pose,
            contacts: (before, 0),
            visible: 0,
            violations: 0,
            edge_support: 0.0,
            accepted: false,
        },
    })
}

/// Candidates whose centres lie closer than this are at one place (one part, other
/// orientations): a third of the diameter, but no more than half the part's wall (two
/// spacings at least), so that slender or flat parts lying side by side or stacked — screws,
/// keys, plates — are different places.
fn place_radius(model: &Model) -> Real {
    (model.diameter / 3.0).min((model.wall / 2.0).max(2.0 * model.spacing))
}

/// Whether two poses put the part in the same space: the mean distance from 32 of its samples
/// under `a` to the nearest sample under `b` (ADD-S, so a symmetric part's poses that differ
/// by a symmetry are one part) is below a tenth of the diameter, or the wall thickness where
/// that is less (two spacings at least): two distinct parts cannot overlap by more.
fn same_part(model: &Model, a: &Pose, b: &Pose) -> bool {
    if ((a * model.centre) - (b * model.centre)).norm() > model.diameter {
        return false;
    }
    let tol = (0.1 * model.diameter).min(model.wall).max(2.0 * model.spacing);
    let to_b = b.inverse() * a;
    let n = model.half_points.len().min(32);
    if n == 0 {
        return false;
    }
    let sum: Real = model.half_points[..n]
        .iter()
        .map(|p| {
            let q = to_b * p;
            model.tree.nearest_one::<SquaredEuclidean>(&[q.x, q.y, q.z]).distance.sqrt()
        })
        .sum();
    sum / (n as Real) < tol
}

/// The least number of model points in contact for a pose ([`LocateOptions::min_inliers`]).
fn min_contacts(model: &Model, o: &LocateOptions) -> u32 {
    ((o.min_inliers * model.points.len() as Real).ceil() as u32).max(3)
}

/// The contact grid of the scan's dense points: cells of `contact` spacings, no finer than
/// the scan's own point spacing, or a sparse scan would leave holes.
fn contact_grid(model: &Model, scan: &Scan, o: &LocateOptions) -> Occupancy {
    let cell = (o.contact * model.spacing).max(1.5 * scan.dense_spacing);
    let mut occ = Occupancy::new(&scan.dense, cell, model.diameter);
    for p in &scan.dense {
        occ.set(p);
    }
    occ
}

/// The acceptance bound a refined pose fails.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Bound {
    /// Too few contacts, or too small a share of the visible model in contact.
    Score,
    /// Too much of the part in front of the measured surface.
    FreeSpace,
    /// Too few of its visible edges on depth edges.
    Edges,
}

impl Refined {
    /// The first acceptance bound of `o` the pose fails; `None` when it passes them all.
    fn failed_bound(&self, o: &LocateOptions, min_contacts: u32) -> Option<Bound> {
        if self.contacts < min_contacts || (self.contacts as Real) < o.min_quality * self.visible as Real {
            Some(Bound::Score)
        } else if self.violations as Real > o.max_violation * self.visible as Real {
            Some(Bound::FreeSpace)
        } else if self.edge_support < o.min_edge_support {
            Some(Bound::Edges)
        } else {
            None
        }
    }
}

/// A refined candidate.
struct Refined {
    pose: Pose,
    rms: Real,
    contacts: u32,
    visible: u32,
    violations: u32,
    edge_support: Real,
}

/// What refining a candidate needs.
struct RefineEnv<'a> {
    model: &'a Model,
    scan: &'a Scan,
    occ: &'a Occupancy,
    tree: &'a kiddo::ImmutableKdTree<Real, 3>,
    o: &'a LocateOptions,
    min_contacts: u32,
}

/// A turned pose is refined only where, moved onto the measured surface and before its own
/// refinement, it already has this share of the refined pose's contacts. A gear lying hub down
/// and located hub up (416 contacts, 8 mm too deep) turned to 318 (0.76) and refined to 501;
/// turning a right pose instead scores about 0.55 (277 of 498). At 0.8 that gear stayed
/// turned over; at 0.7 it is found the right way up. On 20 heaps of each corpus part the
/// counts are the same within a few (found 8557 → 8554 of 9502, wrong 176 → 177).
const TURN_GATE: Real = 0.7;

impl RefineEnv<'_> {
    /// The pose turned half a turn about each principal axis of the part, moved along the
    /// line of sight onto the measured surface and refined: the best of these and `best`.
    ///
    /// A pose that passes the score and free-space bounds and fails only the edge bound is
    /// turned only where the turned pose, before its refinement, puts more of its outline on
    /// depth edges than the refined pose did: a part that looks alike both ways up (a
    /// sprocket) shows much the same outline turned, and its turns were half its refinement
    /// time (42 such poses on 3 heaps had a turn that scored more, and none of those passed);
    /// one whose outline tells its sides apart (a snap ring's lugs) is still turned.
    fn try_turned(&self, best: Refined) -> Refined {
        let edges_only = best.failed_bound(self.o, self.min_contacts) == Some(Bound::Edges);
        let Some((depth, camera)) = &self.scan.depth else { return best };
        let model = self.model;
        let c = model.centroid.coords;
        // The most promising turn only: the others show yet other faces.
        let turned = model
            .turn_axes
            .iter()
            .filter_map(|a| {
                let r = UnitQuaternion::from_scaled_axis(a * std::f64::consts::PI);
                let flip = Pose::from_parts(Translation3::from(c - r * c), r);
                let v = depth_align(model, depth, camera, &(best.pose * flip))?;
                Some((full_score(model, self.occ, &v).0, v))
            })
            .max_by_key(|(pre, _)| *pre);
        // Failing only the edges, the turn must show an outline on the depth edges better
        // than the refined pose's before it is refined itself.
        let outline_better = |v: &Pose| {
            self.scan
                .edges
                .as_ref()
                .is_none_or(|dt| crease_support(model, camera, dt, v).is_none_or(|s| s > best.edge_support))
        };
        match turned {
            Some((pre, v))
                if pre as Real >= TURN_GATE * best.contacts as Real && (!edges_only || outline_better(&v)) =>
            {
                match self.refine_from(&v) {
                    Some(t) if t.contacts > best.contacts => t,
                    _ => best,
                }
            }
            _ => best,
        }
    }

    /// Cheap checks of the raw hypothesis (with looser bounds: ICP will still move it), ICP,
    /// the projective in-plane refinement on organised scans, and the final scores.
    fn refine(&self, h: &Pose) -> Option<Refined> {
        let (model, scan, o) = (self.model, self.scan, self.o);
        let spacing = model.spacing;
        let (pre, pre_visible) = full_score(model, self.occ, h);
        if (pre as Real) < 0.7 * self.min_contacts as Real || (pre as Real) < 0.5 * o.min_quality * pre_visible as Real
        {
            return None;
        }
        if let Some((depth, camera)) = &scan.depth {
            let v = violations(model, depth, camera, h, 1.5 * spacing);
            if v as Real > 2.5 * o.max_violation * pre_visible as Real {
                return None;
            }
        }
        self.refine_from(h)
    }

    /// ICP, the projective refinement and the final scores, without the entry checks.
    fn refine_from(&self, h: &Pose) -> Option<Refined> {
        let (model, scan, o) = (self.model, self.scan, self.o);
        let spacing = model.spacing;
        // The coarse passes on half the model points (every other one in the forecast's
        // random order), the final ones on all.
        let r =
            icp(&model.half_points, &model.half_normals, self.tree, &scan.points, &scan.normals, h, spacing, &o.icp);
        let (mut pose, mut rms) = (r.pose, r.rms);
        // A pose that ICP leaves far below the quality bound is not refined further: the
        // edge alignment and the final pass move contacts by a few percent, not by half.
        let (c1, v1) = full_score(model, self.occ, &pose);
        if (c1 as Real) < 0.7 * self.min_contacts as Real || (c1 as Real) < 0.7 * o.min_quality * v1 as Real {
            return None;
        }
        let mut violations_n = 0;
        let mut edge_support = 1.0;
        if let Some((depth, camera)) = &scan.depth {
            // In-plane position from the outline, then depth and tilt again.
            if let Some(dt) = &scan.edges {
                // Along the image plane from the outline and creases, then depth and tilt
                // again (damped, so that the plane stays where the edges put it).
                let p2 =
                    crate::refine::refine_edges(model, camera, dt, &pose, o.edge_reach * spacing, o.edge_angle, 4).0;
                let o2 = IcpOptions { iterations: 6, start_distance: o.icp.end_distance, damping: 0.05, ..o.icp };
                let r2 = icp(&model.points, &model.normals, self.tree, &scan.points, &scan.normals, &p2, spacing, &o2);
                pose = r2.pose;
                rms = r2.rms;
                // No outline in this view (a part without edges): nothing to check.
                if let Some(s) = crease_support(model, camera, dt, &pose) {
                    edge_support = s;
                }
            }
            violations_n = violations(model, depth, camera, &pose, 1.5 * spacing);
        }
        if scan.edges.is_none() {
            edge_support = crate::edges::outline_support(model, self.occ, &pose, 1.5 * spacing);
        }
        let (contacts, visible) = full_score(model, self.occ, &pose);
        Some(Refined { pose, rms, contacts, visible, violations: violations_n, edge_support })
    }
}

/// The share of the part's visible creases and outline at `pose` that lies within 1.5 px of a
/// depth edge (the edge check's figure); `None` when none is visible from the camera.
fn crease_support(
    model: &Model,
    camera: &binpick_core::CameraIntrinsics,
    dt: &crate::edges::EdgeDistance,
    pose: &Pose,
) -> Option<Real> {
    let creases = crate::edges::visible_creases(&model.edge_points, &model.edge_sides, pose);
    (!creases.is_empty()).then(|| crate::edges::chamfer(&creases, binpick_core::Vector3::zeros(), camera, dt, 1.5).1)
}

struct Ctx<'a> {
    model: &'a Model,
    occ: &'a Occupancy,
    order: &'a [Vec<u32>],
    min_contacts: u32,
}

/// Draws dipole partners: for each cell of a diameter-sized grid, the live points of its 27
/// neighbour cells.
struct PairSampler {
    live: Vec<u32>,
    cell_of: Vec<u32>,
    blocks: Vec<Vec<u32>>,
}

impl PairSampler {
    fn new(points: &[Point3], live: &[u32], diameter: Real) -> Self {
        let inv = 1.0 / diameter;
        let mut cells: CellMap<u32> = CellMap::default();
        let mut members: Vec<Vec<u32>> = Vec::new();
        let mut coords: Vec<[i64; 3]> = Vec::new();
        let mut cell_of = Vec::with_capacity(live.len());
        for &i in live {
            let p = points[i as usize];
            let c = *cells.entry(cell_key(&p, inv)).or_insert_with(|| {
                members.push(Vec::new());
                coords.push([p.x, p.y, p.z].map(|v| (v * inv).floor() as i64));
                (members.len() - 1) as u32
            });
            members[c as usize].push(i);
            cell_of.push(c);
        }
        let blocks = coords
            .iter()
            .map(|c| {
                let mut b = Vec::new();
                for dz in -1..=1 {
                    for dy in -1..=1 {
                        for dx in -1..=1 {
                            let q = Point3::new(
                                (c[0] + dx) as Real * diameter + diameter / 2.0,
                                (c[1] + dy) as Real * diameter + diameter / 2.0,
                                (c[2] + dz) as Real * diameter + diameter / 2.0,
                            );
                            if let Some(&k) = cells.get(&cell_key(&q, inv)) {
                                b.extend_from_slice(&members[k as usize]);
                            }
                        }
                    }
                }
                b
            })
            .collect();
        Self { live: live.to_vec(), cell_of, blocks }
    }
}

/// Marks the edge points a pose explains (within 1.5 spacings of a crease sample) as dead.
fn kill_edge_points(model: &Model, pose: &Pose, points: &[Point3], alive: &mut [bool]) {
    if points.is_empty() {
        return;
    }
    let inv = pose.inverse();
    let centre = pose * model.centre;
    let reach2 = (model.diameter / 2.0 + 2.0 * model.spacing).powi(2);
    let tol = 1.5 * model.spacing;
    for (i, p) in points.iter().enumerate() {
        if alive[i] && (p - centre).norm_squared() <= reach2 {
            let q = inv * p;
            // Near the part's surface is enough: edge points lie on it.
            if model.tree.nearest_one::<SquaredEuclidean>(&[q.x, q.y, q.z]).distance <= tol * tol {
                alive[i] = false;
            }
        }
    }
}

/// The best hypothesis per place of one chunk, and the counts.
struct Places {
    best: CellMap<Hypothesis>,
    inv: Real,
    hypotheses: u64,
    full: u64,
}

impl Places {
    fn new(model: &Model) -> Self {
        // Cells of twice the place radius: one best hypothesis per part and orientation.
        Self { best: CellMap::default(), inv: 0.5 / place_radius(model), hypotheses: 0, full: 0 }
    }

    /// Scores a hypothesis with the forecast against the best at its place, keeping it if it
    /// beats that (or is the first there to reach the minimum).
    #[inline]
    fn consider(&mut self, ctx: &Ctx<'_>, pose: Pose) {
        self.hypotheses += 1;
        let key = place_key(&pose, ctx.model, self.inv);
        let target = self.best.get(&key).map_or(ctx.min_contacts, |h| h.contacts.max(ctx.min_contacts));
        if let Some(c) = forecast_score(ctx, &pose, target) {
            self.full += 1;
            if c > target || (c == target && !self.best.contains_key(&key)) {
                self.best.insert(key, Hypothesis { pose, contacts: c });
            }
        }
    }
}

/// [`search_chunk`] with tripoles: three edge points within a diameter, their sorted sides,
/// the model's triangles of the same sides, and the motion between the triangles' frames.
fn search_chunk_tripoles(
    ctx: &Ctx<'_>,
    scan: &Scan,
    sampler: &PairSampler,
    samples: usize,
    per_cell: usize,
    seed: u64,
) -> (CellMap<Hypothesis>, u64, u64) {
    let model = ctx.model;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut places = Places::new(model);
    let min_d = model.options.min_pair * model.diameter;
    let pts = &scan.edge_points;
    for _ in 0..samples {
        let a = rng.random_range(0..sampler.live.len());
        let u = sampler.live[a] as usize;
        let block = &sampler.blocks[sampler.cell_of[a] as usize];
        let (v, w) =
            (block[rng.random_range(0..block.len())] as usize, block[rng.random_range(0..block.len())] as usize);
        if u == v || v == w || u == w {
            continue;
        }
        let Some((q, sides)) = crate::features::tripole_canonical([pts[u], pts[v], pts[w]]) else { continue };
        if sides[0] > model.diameter || sides[2] < min_d {
            continue;
        }
        let Some(cell) = model.tri_grid.cell(&sides) else { continue };
        let triples = model.cell_triples(cell);
        if triples.is_empty() {
            continue;
        }
        let Some(fs) = crate::features::tripole_frame(&q) else { continue };
        for t in 0..per_cell.min(triples.len()) {
            let tri = if triples.len() <= per_cell { triples[t] } else { triples[rng.random_range(0..triples.len())] };
            let m = tri.map(|i| model.tri_points[i as usize]);
            let Some(fm) = crate::features::tripole_frame(&m) else { continue };
            places.consider(ctx, fs * fm.inverse());
        }
    }
    (places.best, places.hypotheses, places.full)
}

fn search_chunk(
    ctx: &Ctx<'_>,
    scan: &Scan,
    sampler: &PairSampler,
    dipoles: usize,
    per_cell: usize,
    seed: u64,
) -> (CellMap<Hypothesis>, u64, u64) {
    let model = ctx.model;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut places = Places::new(model);
    let min_d = model.options.min_pair * model.diameter;
    let max_d2 = model.diameter * model.diameter;
    for _ in 0..dipoles {
        let a = rng.random_range(0..sampler.live.len());
        let u = sampler.live[a] as usize;
        let block = &sampler.blocks[sampler.cell_of[a] as usize];
        let v = block[rng.random_range(0..block.len())] as usize;
        let (pu, pv) = (scan.points[u], scan.points[v]);
        let d2 = (pv - pu).norm_squared();
        if d2 > max_d2 || d2 < min_d * min_d {
            continue;
        }
        let (nu, nv) = (scan.normals[u], scan.normals[v]);
        let Some(f) = dipole_invariants(&pu, &nu, &pv, &nv) else { continue };
        let Some(cell) = model.grid.cell(&f) else { continue };
        let pairs = model.cell_pairs(cell);
        if pairs.is_empty() {
            continue;
        }
        let Some(fs) = dipole_frame(&pu, &nu, &pv, &nv) else { continue };
        let tries = per_cell.min(pairs.len());
        for t in 0..tries {
            let [i, j] = if pairs.len() <= per_cell { pairs[t] } else { pairs[rng.random_range(0..pairs.len())] };
            let (i, j) = (i as usize, j as usize);
            let Some(fm) = dipole_frame(&model.points[i], &model.normals[i], &model.points[j], &model.normals[j])
            else {
                continue;
            };
            places.consider(ctx, fs * fm.inverse());
        }
    }
    (places.best, places.hypotheses, places.full)
}

/// The pose moved along the line of sight through the part's centre so that the median
/// depth difference of its visible points to the depth image vanishes; `None` when too few
/// of them fall on measured pixels.
fn depth_align(
    model: &Model,
    depth: &binpick_core::DepthImage,
    camera: &binpick_core::CameraIntrinsics,
    pose: &Pose,
) -> Option<Pose> {
    let r = pose.rotation.to_rotation_matrix();
    let t = pose.translation.vector;
    let mut dz: Vec<Real> = Vec::new();
    let (_, view) = model.view_of(pose);
    for (i, (p, n)) in model.points.iter().zip(&model.normals).enumerate() {
        let q = r * p.coords + t;
        if !faces(&(r * n), &-q) || !model.unhidden(i, view) {
            continue;
        }
        let Some(px) = camera.project(&Point3::from(q)) else { continue };
        if !(px.x >= 0.0 && px.y >= 0.0) {
            continue;
        }
        if let Some(z) = depth.get(px.x.round() as u32, px.y.round() as u32) {
            if (z - q.z).abs() < model.diameter {
                dz.push(z - q.z);
            }
        }
    }
    if dz.len() < 8 {
        return None;
    }
    let mid = dz.len() / 2;
    let (_, m, _) = dz.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    let c = (pose * model.centre).coords;
    let shift = c * (*m / c.z);
    Some(Pose::from_parts(Translation3::from(shift), UnitQuaternion::identity()) * pose)
}

/// The place of a hypothesis: the cell of its centre and the octants of its rotated x and z
/// axes (so that a part and the same part turned over are different places).
#[inline]
fn place_key(pose: &Pose, model: &Model, inv: Real) -> u64 {
    let r = pose.rotation.to_rotation_matrix();
    let (x, z) = (r.matrix().column(0), r.matrix().column(2));
    let oct = |v: binpick_core::nalgebra::MatrixView3x1<'_, Real>| {
        (v[0] > 0.0) as u64 | ((v[1] > 0.0) as u64) << 1 | ((v[2] > 0.0) as u64) << 2
    };
    (cell_key(&(pose * model.centre), inv) << 6) | oct(x) << 3 | oct(z)
}

/// For each view direction of the self-occlusion table, the samples of `order` (in that order)
/// that it does not hide and whose normal does not turn away from it: only these can count
/// for a hypothesis seen from there (a sample facing the sensor has its normal within 70° of
/// the line of sight, which lies within a few degrees of the direction's).
fn views_of(model: &Model, order: &[u32]) -> Vec<Vec<u32>> {
    let dirs = &crate::visibility::directions().dirs;
    dirs.par_iter()
        .enumerate()
        .map(|(k, d)| {
            order
                .iter()
                .copied()
                .filter(|&i| model.unhidden(i as usize, k) && model.normals[i as usize].dot(d) > 0.0)
                .collect()
        })
        .collect()
}

/// Contacts of a hypothesis, or `None` when the forecast says it cannot reach `target`.
#[inline]
fn forecast_score(ctx: &Ctx<'_>, pose: &Pose, target: u32) -> Option<u32> {
    let model = ctx.model;
    let r = pose.rotation.to_rotation_matrix();
    let t = pose.translation.vector;
    // The sensor (camera origin) in the part frame.
    let (cam, view) = model.view_of(pose);
    let order = &ctx.order[view];
    let n = order.len();
    let mut hits = 0u32;
    let mut next_check = n / 16;
    for (k, &i) in order.iter().enumerate() {
        if k == next_check && k > 0 {
            let h = hits as Real;
            let bound = (h + 2.0 * h.sqrt() + 2.0) * n as Real / k as Real;
            if bound < target as Real {
                return None;
            }
            next_check = if k >= n / 2 { usize::MAX } else { k * 2 };
        }
        let i = i as usize;
        let p = model.points[i];
        if !faces(&model.normals[i], &(cam - p.coords)) {
            continue;
        }
        if ctx.occ.get(&Point3::from(r * p.coords + t)) {
            hits += 1;
        }
    }
    Some(hits)
}

/// Contacts and visible model points of a pose, without the forecast.
pub(crate) fn full_score(model: &Model, occ: &Occupancy, pose: &Pose) -> (u32, u32) {
    let r = pose.rotation.to_rotation_matrix();
    let t = pose.translation.vector;
    let (cam, view) = model.view_of(pose);
    let (mut hits, mut vis) = (0, 0);
    for (i, (p, n)) in model.points.iter().zip(&model.normals).enumerate() {
        if !faces(n, &(cam - p.coords)) || !model.unhidden(i, view) {
            continue;
        }
        vis += 1;
        if occ.get(&Point3::from(r * p.coords + t)) {
            hits += 1;
        }
    }
    (hits, vis)
}

/// Visible model points more than `tol` in front of the measured depth at their pixel.
fn violations(
    model: &Model,
    depth: &binpick_core::DepthImage,
    camera: &binpick_core::CameraIntrinsics,
    pose: &Pose,
    tol: Real,
) -> u32 {
    let r = pose.rotation.to_rotation_matrix();
    let t = pose.translation.vector;
    let mut v = 0;
    let (_, view) = model.view_of(pose);
    for (i, (p, n)) in model.points.iter().zip(&model.normals).enumerate() {
        let q = r * p.coords + t;
        if !faces(&(r * n), &-q) || !model.unhidden(i, view) {
            continue;
        }
        let Some(px) = camera.project(&Point3::from(q)) else { continue };
        let (u, w) = (px.x.round(), px.y.round());
        if !(u >= 1.0 && w >= 1.0 && u < (depth.width() - 1) as Real && w < (depth.height() - 1) as Real) {
            continue;
        }
        // In front of every valid depth around its pixel: a pose a pixel off at a silhouette
        // is not punished, a part floating before the measured surface is.
        let (u, w) = (u as u32, w as u32);
        let mut nearest = Real::INFINITY;
        for dv in 0..3 {
            for du in 0..3 {
                if let Some(z) = depth.get(u + du - 1, w + dv - 1) {
                    nearest = nearest.min(z);
                }
            }
        }
        if nearest.is_finite() && q.z < nearest - tol {
            v += 1;
        }
    }
    v
}

/// Marks the scan points a pose explains (within 1.2 spacings of a model sample) as dead,
/// and rebuilds the contact cells around them from the points still alive.
#[allow(clippy::too_many_arguments)]
fn remove_explained(
    model: &Model,
    pose: &Pose,
    dense: &[Point3],
    buckets: &CellMap<Vec<u32>>,
    bucket: Real,
    dense_alive: &mut [bool],
    occ: &mut Occupancy,
    mut kill_thinned: impl FnMut(usize),
    thinned: &[Point3],
    thinned_tree: &kiddo::ImmutableKdTree<Real, 3>,
) {
    let inv_pose = pose.inverse();
    let centre = pose * model.centre;
    let reach = model.diameter / 2.0 + 2.0 * model.spacing;
    let tol2 = (1.2 * model.spacing).powi(2);
    let explained = |p: &Point3| -> bool {
        if (p - centre).norm_squared() > reach * reach {
            return false;
        }
        let q = inv_pose * p;
        model.tree.nearest_one::<SquaredEuclidean>(&[q.x, q.y, q.z]).distance <= tol2
    };
    let inv = 1.0 / bucket;
    let c = [centre.x, centre.y, centre.z].map(|v| (v * inv).floor() as i64);
    let span = (reach * inv).ceil() as i64;
    let mut keys = Vec::new();
    for dz in -span..=span {
        for dy in -span..=span {
            for dx in -span..=span {
                let q = Point3::new(
                    ((c[0] + dx) as Real + 0.5) * bucket,
                    ((c[1] + dy) as Real + 0.5) * bucket,
                    ((c[2] + dz) as Real + 0.5) * bucket,
                );
                keys.push(cell_key(&q, inv));
            }
        }
    }
    for k in &keys {
        let Some(list) = buckets.get(k) else { continue };
        for &i in list {
            let i = i as usize;
            if dense_alive[i] && explained(&dense[i]) {
                dense_alive[i] = false;
                occ.clear_around(&dense[i]);
            }
        }
    }
    // Re-mark the cells of live points near the cleared ones.
    for k in &keys {
        let Some(list) = buckets.get(k) else { continue };
        for &i in list {
            if dense_alive[i as usize] {
                occ.set(&dense[i as usize]);
            }
        }
    }
    let found = thinned_tree.within_unsorted::<SquaredEuclidean>(&[centre.x, centre.y, centre.z], reach * reach);
    for nn in found {
        let i = nn.item as usize;
        if explained(&thinned[i]) {
            kill_thinned(i);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ModelOptions;
    use binpick_core::Vector3;
    use binpick_sim::shapes::{gear, GearParams};

    /// The forecast visits only its view direction's list, so that list must hold every sample
    /// a sensor there can see (facing it, not hidden by the part), wherever in the view the
    /// part lies; and it must leave out enough to be worth it.
    #[test]
    fn a_views_list_holds_every_sample_a_sensor_there_sees() {
        let model = Model::build(&gear(&GearParams::default()).unwrap(), &ModelOptions::default()).unwrap();
        let n = model.points.len();
        let lists = views_of(&model, &(0..n as u32).collect::<Vec<_>>());
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (mut seen_total, mut listed_total) = (0, 0);
        for _ in 0..200 {
            let axis =
                Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
            let pose = Pose::from_parts(
                Translation3::new(rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3), rng.random_range(0.4..1.0)),
                UnitQuaternion::from_scaled_axis(axis * 3.0),
            );
            let (cam, view) = model.view_of(&pose);
            let mut listed = vec![false; n];
            for &i in &lists[view] {
                listed[i as usize] = true;
            }
            for (i, &on_list) in listed.iter().enumerate() {
                if faces(&model.normals[i], &(cam - model.points[i].coords)) && model.unhidden(i, view) {
                    assert!(on_list, "sample {i} is seen from view {view} but not on its list");
                    seen_total += 1;
                }
            }
            listed_total += lists[view].len();
        }
        assert!(seen_total > 0);
        assert!((listed_total as Real) < 0.7 * (200 * n) as Real, "{listed_total} of {}", 200 * n);
    }
}
