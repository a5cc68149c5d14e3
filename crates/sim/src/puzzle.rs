//! Puzzle tables for the servoing paper's recognition task: flat pieces with tabs and blanks
//! scattered on a table beside a board with a matching slot for each.
//!
//! A piece is a square of side `side` whose four edges are each flat, a tab (a round knob on a
//! neck, outwards) or a blank (the same knob, inwards), extruded to `thickness`. The outline is
//! exact polygon geometry (64 points per knob); the top and bottom faces are triangulated by
//! ear clipping. The board is a plate; its slots are piece outlines cut into its top face,
//! drawn per pixel (a pixel whose board point lies inside a slot outline shows the slot's
//! floor), which keeps their edges exact without boolean operations on meshes.
//!
//! The ground truth lists, for every slot, the pieces whose shape matches it up to rotation:
//! one for an unambiguous slot, several where pieces are look-alikes.

use binpick_core::{CameraIntrinsics, Mesh, Point2, Point3, Pose, Real, Translation3, UnitQuaternion, Vector3};
use image::RgbImage;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;

use crate::error::{Result, SimError};
use crate::render::{camera_side_light, render, RenderBuffers, RenderItem, RenderOptions, NO_INSTANCE};
use crate::scene::camera_above;
use crate::shapes::plane;

/// What an edge of a piece does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EdgeKind {
    /// Straight.
    Flat,
    /// A knob outwards.
    Tab,
    /// A knob inwards.
    Blank,
}

/// A piece's shape: its edges counter-clockwise from the bottom (−y) edge.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub struct PieceShape {
    /// The four edges.
    pub edges: [EdgeKind; 4],
}

impl PieceShape {
    /// Whether two shapes are the same up to a rotation by a multiple of 90°.
    pub fn matches(&self, other: &PieceShape) -> bool {
        (0..4).any(|r| (0..4).all(|k| self.edges[(k + r) % 4] == other.edges[k]))
    }

    /// The outline, counter-clockwise, centred at the origin, metres.
    pub fn outline(&self, side: Real) -> Vec<Point2> {
        let h = side / 2.0;
        let corners = [Point2::new(-h, -h), Point2::new(h, -h), Point2::new(h, h), Point2::new(-h, h)];
        let r = 0.16 * side;
        let mut out = Vec::new();
        for k in 0..4 {
            let (a, b) = (corners[k], corners[(k + 1) % 4]);
            let d = (b - a) / side;
            // Outward normal of a counter-clockwise square edge: d rotated by −90°.
            let n = nalgebra_vec(d.y, -d.x);
            out.push(a);
            let sign = match self.edges[k] {
                EdgeKind::Flat => continue,
                EdgeKind::Tab => 1.0,
                EdgeKind::Blank => -1.0,
            };
            // The knob: a circle of radius r centred 0.8 r beyond the edge (inside for a blank);
            // the outline leaves the edge where it meets the circle, at ±0.6 r from the middle.
            let mid = a + (b - a) * 0.5;
            let c = mid + n * (sign * 0.8 * r);
            let start = (mid - d * (0.6 * r)) - c;
            let a0 = start.y.atan2(start.x);
            // The long way round the circle, 2π minus the arc the edge cuts off. (d, n) is a
            // left-handed frame in the plane, so a tab turns counter-clockwise in x–y.
            let sweep = std::f64::consts::TAU - 2.0 * (0.6f64).atan2(0.8);
            let sweep = sign * sweep;
            let steps = 64;
            for s in 0..=steps {
                let t = a0 + sweep * s as Real / steps as Real;
                out.push(c + nalgebra_vec(t.cos(), t.sin()) * r);
            }
        }
        // Counter-clockwise whatever the knobs did.
        if signed_area(&out) < 0.0 {
            out.reverse();
        }
        out
    }
}

fn nalgebra_vec(x: Real, y: Real) -> binpick_core::Vector2 {
    binpick_core::Vector2::new(x, y)
}

/// The signed area of a polygon (positive counter-clockwise).
pub fn signed_area(poly: &[Point2]) -> Real {
    let n = poly.len();
    0.5 * (0..n).map(|i| poly[i].x * poly[(i + 1) % n].y - poly[(i + 1) % n].x * poly[i].y).sum::<Real>()
}

/// Whether a point lies inside a polygon (even–odd rule).
pub fn point_in_polygon(p: &Point2, poly: &[Point2]) -> bool {
    let mut inside = false;
    let n = poly.len();
    let mut j = n - 1;
    for i in 0..n {
        let (a, b) = (poly[i], poly[j]);
        if (a.y > p.y) != (b.y > p.y) && p.x < (b.x - a.x) * (p.y - a.y) / (b.y - a.y) + a.x {
            inside = !inside;
        }
        j = i;
    }
    inside
}

/// Triangulates a simple counter-clockwise polygon by ear clipping.
pub fn triangulate(poly: &[Point2]) -> Vec<[u32; 3]> {
    let mut idx: Vec<usize> = (0..poly.len()).collect();
    let mut tris = Vec::with_capacity(poly.len().saturating_sub(2));
    let cross = |a: Point2, b: Point2, c: Point2| (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
    let mut guard = 0;
    while idx.len() > 3 && guard < poly.len() * poly.len() {
        guard += 1;
        let n = idx.len();
        let mut clipped = false;
        for i in 0..n {
            let (ia, ib, ic) = (idx[(i + n - 1) % n], idx[i], idx[(i + 1) % n]);
            let (a, b, c) = (poly[ia], poly[ib], poly[ic]);
            if cross(a, b, c) <= 0.0 {
                continue; // reflex or degenerate corner
            }
            let blocked = idx.iter().any(|&k| {
                if k == ia || k == ib || k == ic {
                    return false;
                }
                let p = poly[k];
                cross(a, b, p) >= 0.0 && cross(b, c, p) >= 0.0 && cross(c, a, p) >= 0.0
            });
            if !blocked {
                tris.push([ia as u32, ib as u32, ic as u32]);
                idx.remove(i);
                clipped = true;
                break;
            }
        }
        if !clipped {
            break;
        }
    }
    if idx.len() == 3 {
        tris.push([idx[0] as u32, idx[1] as u32, idx[2] as u32]);
    }
    tris
}

/// Extrudes a counter-clockwise outline from z = 0 to z = `thickness` (outward faces).
pub fn extrude(outline: &[Point2], thickness: Real) -> Mesh {
    let n = outline.len() as u32;
    let mut v: Vec<Point3> = outline.iter().map(|p| Point3::new(p.x, p.y, 0.0)).collect();
    v.extend(outline.iter().map(|p| Point3::new(p.x, p.y, thickness)));
    let cap = triangulate(outline);
    let mut f = Vec::with_capacity(cap.len() * 2 + 2 * n as usize);
    for t in &cap {
        f.push([t[0] + n, t[1] + n, t[2] + n]); // top, counter-clockwise from above
        f.push([t[0], t[2], t[1]]); // bottom, facing down
    }
    for i in 0..n {
        let j = (i + 1) % n;
        f.push([i, j, j + n]);
        f.push([i, j + n, i + n]);
    }
    Mesh::new(v, f).unwrap_or_default()
}

/// Everything that defines a puzzle table.
#[derive(Debug, Clone, PartialEq)]
pub struct PuzzleOptions {
    /// Number of pieces (and slots).
    pub pieces: usize,
    /// Side of a piece's square, metres.
    pub side: Real,
    /// Thickness of a piece, metres.
    pub thickness: Real,
    /// Seed.
    pub seed: u64,
    /// The camera.
    pub camera: CameraIntrinsics,
    /// Camera height above the table, metres.
    pub camera_height: Real,
    /// Image noise, grey levels per channel.
    pub noise_sigma: Real,
    /// The camera's tilt from straight down, radians, about the world x axis through the
    /// table's origin (perspective change).
    pub camera_tilt: Real,
    /// Brightness of the light (1 = the default lighting).
    pub brightness: Real,
}

impl PuzzleOptions {
    /// Six 6 cm pieces under a 1024x768 camera 0.9 m above the table.
    pub fn new(pieces: usize, seed: u64) -> Self {
        Self {
            pieces,
            side: 0.06,
            thickness: 0.004,
            seed,
            camera: CameraIntrinsics {
                fx: 1000.0,
                fy: 1000.0,
                cx: 511.5,
                cy: 383.5,
                width: 1024,
                height: 768,
                distortion: None,
            },
            camera_height: 0.9,
            noise_sigma: 4.0,
            camera_tilt: 0.0,
            brightness: 1.0,
        }
    }
}

/// Ground truth of a piece.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PieceTruth {
    /// Instance id.
    pub id: u32,
    /// Its shape.
    pub shape: PieceShape,
    /// Its colour, RGB.
    pub color: [u8; 3],
    /// `T_cam_piece`, 4x4 row-major (piece frame: centre of the bottom face, z up).
    pub pose: [[Real; 4]; 4],
}

/// Ground truth of a slot.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SlotTruth {
    /// Slot index.
    pub index: usize,
    /// Its shape.
    pub shape: PieceShape,
    /// `T_cam_slot`, 4x4 row-major (slot frame: centre of the slot on the board's top face).
    pub pose: [[Real; 4]; 4],
    /// The pieces whose shape fits this slot (several: an ambiguous slot).
    pub matching_pieces: Vec<u32>,
}

/// Ground truth of a puzzle table (`truth.json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PuzzleTruth {
    /// Seed.
    pub seed: u64,
    /// `T_world_cam`, 4x4 row-major.
    pub t_world_cam: [[Real; 4]; 4],
    /// The pieces.
    pub pieces: Vec<PieceTruth>,
    /// The slots.
    pub slots: Vec<SlotTruth>,
}

/// A generated puzzle table.
#[derive(Debug, Clone)]
pub struct PuzzleScene {
    /// The camera.
    pub camera: CameraIntrinsics,
    /// The RGB camera image.
    pub image: RgbImage,
    /// Ground truth.
    pub truth: PuzzleTruth,
}

const BOARD_ID: u32 = u32::MAX - 4;
const TABLE_ID: u32 = u32::MAX - 5;

/// Makes a puzzle table.
///
/// # Errors
/// [`SimError::InvalidParameter`] for zero or too many pieces, or bad sizes.
pub fn make_puzzle_scene(o: &PuzzleOptions) -> Result<PuzzleScene> {
    check_puzzle(o)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(o.seed);
    let kinds = [EdgeKind::Flat, EdgeKind::Tab, EdgeKind::Blank];
    let shapes: Vec<PieceShape> =
        (0..o.pieces).map(|_| PieceShape { edges: [0, 1, 2, 3].map(|_| kinds[rng.random_range(0..3)]) }).collect();
    let t_world_cam =
        Pose::from_parts(Translation3::identity(), UnitQuaternion::from_axis_angle(&Vector3::x_axis(), o.camera_tilt))
            * camera_above(o.camera_height);
    let t_cam_world = t_world_cam.inverse();
    // The board: a row of slots on the left half of the view.
    let pitch = o.side * 1.6;
    let cols = o.pieces.div_ceil(2).max(1);
    let board_half = Vector3::new(pitch * cols as Real / 2.0 + o.side * 0.3, pitch + o.side * 0.3, 0.005);
    let board_centre = Vector3::new(0.0, -0.12, board_half.z);
    let board = Mesh::cuboid(board_half);
    let t_world_board = Pose::from_parts(Translation3::from(board_centre), UnitQuaternion::identity());
    let mut slot_poses = Vec::new();
    for k in 0..o.pieces {
        let (c, r) = (k % cols, k / cols);
        let x = (c as Real + 0.5 - cols as Real / 2.0) * pitch;
        let y = (r as Real - 0.5) * pitch;
        let yaw = rng.random_range(0..4) as Real * std::f64::consts::FRAC_PI_2;
        slot_poses.push(Pose::from_parts(
            Translation3::new(board_centre.x + x, board_centre.y + y, 2.0 * board_half.z),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        ));
    }
    // Pieces scattered above the board, apart from each other: clear of the board's far edge
    // by a piece's reach.
    let meshes: Vec<Mesh> = shapes.iter().map(|s| extrude(&s.outline(o.side), o.thickness)).collect();
    let piece_poses = scatter_pieces(o, board_centre.y + board_half.y, &mut rng)?;
    let table = plane(3.0);
    let mut items: Vec<RenderItem> = meshes
        .iter()
        .zip(&piece_poses)
        .enumerate()
        .map(|(i, (m, p))| RenderItem { mesh: m, pose: t_cam_world * p, id: i as u32 })
        .collect();
    items.push(RenderItem { mesh: &board, pose: t_cam_world * t_world_board, id: BOARD_ID });
    items.push(RenderItem { mesh: &table, pose: t_cam_world, id: TABLE_ID });
    let buf = render(&o.camera, &items, &RenderOptions::default());
    let outlines: Vec<Vec<Point2>> = shapes.iter().map(|s| s.outline(o.side)).collect();
    let in_slot = |k: usize| {
        let pw = t_world_cam * buf.point(&o.camera, k).unwrap_or_else(Point3::origin);
        slot_poses.iter().zip(&outlines).any(|(sp, ol)| {
            let q = sp.inverse() * pw;
            point_in_polygon(&Point2::new(q.x, q.y), ol)
        })
    };
    let img = paint(o, &buf, in_slot, &mut rng);
    let pieces = (0..o.pieces)
        .map(|i| PieceTruth {
            id: i as u32,
            shape: shapes[i],
            color: PALETTE[i % PALETTE.len()],
            pose: binpick_core::pose_to_rows(&(t_cam_world * piece_poses[i])),
        })
        .collect();
    let slots = (0..o.pieces)
        .map(|i| SlotTruth {
            index: i,
            shape: shapes[i],
            pose: binpick_core::pose_to_rows(&(t_cam_world * slot_poses[i])),
            matching_pieces: (0..o.pieces).filter(|&j| shapes[j].matches(&shapes[i])).map(|j| j as u32).collect(),
        })
        .collect();
    let truth = PuzzleTruth { seed: o.seed, t_world_cam: binpick_core::pose_to_rows(&t_world_cam), pieces, slots };
    Ok(PuzzleScene { camera: o.camera, image: img, truth })
}

/// The pieces' colours, by id.
const PALETTE: [[u8; 3]; 12] = [
    [220, 40, 40],
    [40, 170, 60],
    [40, 80, 220],
    [230, 200, 40],
    [200, 60, 200],
    [40, 200, 200],
    [240, 130, 30],
    [120, 60, 20],
    [150, 150, 150],
    [100, 200, 120],
    [250, 150, 180],
    [90, 40, 160],
];

/// The options' ranges.
fn check_puzzle(o: &PuzzleOptions) -> Result<()> {
    if o.pieces == 0 || o.pieces > 12 {
        return Err(SimError::param("pieces", o.pieces as Real, "must be in 1..=12"));
    }
    if !(o.side > 0.005 && o.side < 0.5 && o.thickness > 0.0 && o.thickness < o.side) {
        return Err(SimError::param("side", o.side, "side must be in (5 mm, 50 cm), thickness in (0, side)"));
    }
    o.camera.validate()?;
    if !(o.camera_tilt.is_finite() && o.camera_tilt.abs() <= 0.6) {
        return Err(SimError::param("camera_tilt", o.camera_tilt, "must be within ±0.6 rad"));
    }
    if !(o.brightness.is_finite() && (0.2..=3.0).contains(&o.brightness)) {
        return Err(SimError::param("brightness", o.brightness, "must be in [0.2, 3]"));
    }
    Ok(())
}

/// The pieces' poses on the table beyond `board_edge` (y, metres), inside the view and apart
/// from each other.
fn scatter_pieces(o: &PuzzleOptions, board_edge: Real, rng: &mut impl rand::Rng) -> Result<Vec<Pose>> {
    let mut poses: Vec<Pose> = Vec::new();
    // Half the diagonal plus a tab: no piece point is farther from the centre.
    let reach = o.side * 0.85;
    let y0 = board_edge + reach + 0.005;
    for _ in 0..o.pieces {
        let mut found = None;
        for _ in 0..2000 {
            let p = Point2::new(rng.random_range(-0.3..0.3), rng.random_range(y0..y0.max(0.22) + 0.01));
            if poses.iter().all(|q| (Point2::new(q.translation.x, q.translation.y) - p).norm() > 2.0 * reach) {
                found = Some(p);
                break;
            }
        }
        let p = found.ok_or_else(|| SimError::param("pieces", o.pieces as Real, "do not fit on the table"))?;
        let yaw = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        poses.push(Pose::from_parts(
            Translation3::new(p.x, p.y, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        ));
    }
    Ok(poses)
}

/// The colour image: pieces in their palette colour, a light board with dark slot floors
/// (`in_slot` of a pixel index), the table, all Lambertian-shaded, with sensor noise.
fn paint(
    o: &PuzzleOptions,
    buf: &RenderBuffers,
    in_slot: impl Fn(usize) -> bool,
    rng: &mut impl rand::Rng,
) -> RgbImage {
    let to_light = camera_side_light();
    let mut img = RgbImage::new(o.camera.width, o.camera.height);
    for (k, px) in img.pixels_mut().enumerate() {
        let id = buf.instance[k];
        let shade = o.brightness * (0.35 + 0.65 * buf.lambert(k, &to_light));
        let mut color = match id {
            NO_INSTANCE => [20.0, 20.0, 20.0],
            TABLE_ID => [180.0, 170.0, 150.0],
            BOARD_ID if in_slot(k) => [35.0, 35.0, 45.0],
            BOARD_ID => [235.0, 235.0, 235.0],
            i => PALETTE[i as usize % PALETTE.len()].map(|c| c as Real),
        };
        for c in color.iter_mut() {
            let g: Real = StandardNormal.sample(rng);
            *c = (*c * shade + g * o.noise_sigma).round().clamp(0.0, 255.0);
        }
        *px = image::Rgb(color.map(|c| c as u8));
    }
    img
}

/// Writes a puzzle table folder: `image.png` (RGB), `camera.json`, `truth.json`.
///
/// # Errors
/// [`SimError::Io`] when a file cannot be written.
pub fn write_puzzle_scene(dir: &std::path::Path, scene: &PuzzleScene) -> Result<()> {
    binpick_io::write::create_dir_all(dir)?;
    binpick_io::image::write_rgb8(&dir.join("image.png"), &scene.image)?;
    binpick_io::json::write_camera(&dir.join("camera.json"), &scene.camera, None)?;
    binpick_io::json::write_json(&dir.join("truth.json"), &scene.truth)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outlines_have_the_area_their_knobs_give() {
        let side = 0.06;
        let r = 0.16 * side;
        // A knob adds (or removes) the circle's area outside the chord at 0.8 r.
        let cap = r * r * ((0.8f64).acos() * 1.0 - 0.8 * 0.6);
        let knob = std::f64::consts::PI * r * r - cap;
        for (edges, knobs) in [
            ([EdgeKind::Flat; 4], 0.0),
            ([EdgeKind::Tab, EdgeKind::Flat, EdgeKind::Flat, EdgeKind::Flat], 1.0),
            ([EdgeKind::Blank, EdgeKind::Tab, EdgeKind::Blank, EdgeKind::Tab], 0.0),
            ([EdgeKind::Blank, EdgeKind::Blank, EdgeKind::Flat, EdgeKind::Tab], -1.0),
        ] {
            let o = PieceShape { edges }.outline(side);
            let a = signed_area(&o);
            let want = side * side + knobs * knob;
            assert!((a - want).abs() < 2e-3 * want, "{edges:?}: {a} vs {want}");
            // The triangulation covers the outline exactly.
            let tris = triangulate(&o);
            assert_eq!(tris.len(), o.len() - 2, "{edges:?}");
            let covered: Real =
                tris.iter().map(|t| signed_area(&[o[t[0] as usize], o[t[1] as usize], o[t[2] as usize]])).sum();
            assert!((covered - a).abs() < 1e-12, "{edges:?}");
            let m = extrude(&o, 0.004);
            assert!((crate::shapes::signed_volume(&m) - a * 0.004).abs() < 1e-12);
        }
    }

    #[test]
    fn shapes_match_up_to_rotation_only() {
        use EdgeKind::*;
        let a = PieceShape { edges: [Tab, Blank, Flat, Flat] };
        assert!(a.matches(&PieceShape { edges: [Flat, Tab, Blank, Flat] }));
        assert!(!a.matches(&PieceShape { edges: [Blank, Tab, Flat, Flat] }));
    }

    #[test]
    fn tables_render_every_piece_and_list_matches() {
        let s = make_puzzle_scene(&PuzzleOptions::new(6, 2)).unwrap();
        assert_eq!(s.truth.slots.len(), 6);
        for slot in &s.truth.slots {
            assert!(slot.matching_pieces.contains(&(slot.index as u32)));
        }
        // Every piece's colour shows in the image.
        for p in &s.truth.pieces {
            let c = p.color.map(|v| v as i32);
            let n = s.image.pixels().filter(|q| (0..3).all(|k| (q[k] as i32 - c[k]).abs() < 60)).count();
            assert!(n > 500, "piece {} has {n} pixels", p.id);
        }
        assert!(make_puzzle_scene(&PuzzleOptions::new(0, 0)).is_err());
    }
}
