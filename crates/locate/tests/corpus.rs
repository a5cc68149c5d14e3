//! Parts nobody on the team modelled (`samples/corpus`, see its MANIFEST.toml): every one is
//! modelled with the defaults and located in a small simulated pile; meshes of any layout,
//! size and unit are answered clearly.

use std::path::{Path, PathBuf};

use binpick_core::{bin::BIN_MARGIN, pose_from_rows, Mesh, Point3, Pose, Real, Vector3};
use binpick_locate::eval::match_poses;
use binpick_locate::model::{MAX_SAMPLES, MIN_SAMPLES};
use binpick_locate::{locate, LocateError, LocateOptions, Model, ModelOptions, Scan, ScanScale};
use binpick_sim::scene::{make_bin_scene, BinSceneOptions};
use binpick_sim::shapes::{gear, GearParams};

/// The bent sheet-metal parts (the paper's Fig. 3 case), held to their own floors: edge-on
/// views and planar ambiguity leave them well below the other parts (README).
/// Measured: 15 of 22 found (0.68), 1 wrong pose.
const SHEET_FLOOR: Real = 0.5;
const SHEET_WRONG: usize = 3;
const SHEET_METAL: [&str; 3] = ["bracket_fr12_h101", "bracket_fr13_s102", "u_channel_4in"];

fn corpus() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../samples/corpus");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "stl"))
        .collect();
    v.sort();
    v
}

/// A mesh with three vertices per face, as many exporters write it.
fn unshared(m: &Mesh) -> Mesh {
    let vertices = (0..m.faces().len()).flat_map(|f| m.triangle(f)).collect();
    let faces = (0..m.faces().len() as u32).map(|f| [3 * f, 3 * f + 1, 3 * f + 2]).collect();
    Mesh::new(vertices, faces).unwrap()
}

fn scaled(m: &Mesh, s: Real) -> Mesh {
    Mesh::new(m.vertices().iter().map(|p| p * s).collect(), m.faces().to_vec()).unwrap()
}

/// A small pile of `count` parts in a bin sized to the part (as `locate_eval`'s `PILE`), and
/// what the defaults locate in it: (top pose right, found of ≥ 50 % visible, eligible, wrong).
fn pile(mesh: &Mesh, model: &Model, count: usize, seed: u64) -> (bool, usize, usize, usize) {
    pile_with(mesh, model, count, seed, &LocateOptions::default(), model.into())
}

/// [`pile`] with other options (their seed is the scene's) and the scan prepared for `scale`.
fn pile_with(
    mesh: &Mesh,
    model: &Model,
    count: usize,
    seed: u64,
    o: &LocateOptions,
    scale: ScanScale,
) -> (bool, usize, usize, usize) {
    let scene = make_bin_scene(&BinSceneOptions::pile_for(mesh.clone(), count, seed)).unwrap();
    let b = scene.truth.bin;
    let bin = model.bin_for_part(&b.calibrated(pose_from_rows(&scene.truth.t_cam_bin).unwrap(), BIN_MARGIN));
    let scan = Scan::from_depth(&scene.frame.depth, &scene.camera, Some(&bin), scale).unwrap();
    let r = locate(model, &scan, &LocateOptions { seed, ..*o }).unwrap();
    let poses: Vec<Pose> = r.poses.iter().map(|l| l.pose).collect();
    let truth: Vec<Pose> = scene.truth.instances.iter().map(|i| pose_from_rows(&i.pose).unwrap()).collect();
    let m = match_poses(model, &poses, &truth, 0.1 * mesh.diameter());
    let (mut found, mut eligible) = (0, 0);
    for (k, inst) in scene.truth.instances.iter().enumerate() {
        if inst.visible_fraction >= 0.5 {
            eligible += 1;
            found += m.matched.contains(&Some(k)) as usize;
        }
    }
    let wrong = m.matched.iter().filter(|x| x.is_none()).count();
    (m.matched.first().is_some_and(|x| x.is_some()), found, eligible, wrong)
}

#[test]
fn every_corpus_part_is_located_in_a_small_pile() {
    let parts = corpus();
    assert!(parts.len() >= 12, "{} corpus meshes", parts.len());
    let (mut found, mut eligible, mut wrong, mut returned_top) = (0, 0, 0, 0);
    let (mut sheet_found, mut sheet_eligible, mut sheet_wrong) = (0, 0, 0);
    let mut failures = Vec::new();
    for path in &parts {
        let mesh = binpick_io::mesh::read_mesh_scaled(path, 0.001).unwrap();
        let model = Model::build(&mesh, &ModelOptions::default()).unwrap();
        assert!((MIN_SAMPLES..=MAX_SAMPLES).contains(&model.points().len()));
        let (top, f, e, w) = pile(&mesh, &model, 8, 7);
        let name = path.file_stem().unwrap().to_string_lossy().to_string();
        eprintln!("{name}: top {top}, found {f}/{e}, wrong {w}");
        if !top {
            failures.push(name.clone());
        }
        returned_top += top as usize;
        if SHEET_METAL.contains(&name.as_str()) {
            sheet_found += f;
            sheet_eligible += e;
            sheet_wrong += w;
            continue;
        }
        found += f;
        eligible += e;
        wrong += w;
    }
    // Every part's top pose is right (measured: all of them).
    assert!(failures.is_empty(), "top pose wrong for {failures:?}");
    // Measured (the other 17): found 108 of 113 (0.96), 1 wrong pose. The README's corpus
    // table has the heaps of 30.
    let recall = found as Real / eligible.max(1) as Real;
    eprintln!("corpus: top {returned_top}/{}, found {found}/{eligible} ({recall:.3}), wrong {wrong}", parts.len());
    assert!(recall > 0.9, "recall {recall}");
    assert!(wrong <= 3, "{wrong} wrong poses");
    eprintln!("sheet metal: found {sheet_found}/{sheet_eligible}, wrong {sheet_wrong}");
    assert!(
        sheet_found as Real >= SHEET_FLOOR * sheet_eligible as Real,
        "sheet metal found {sheet_found}/{sheet_eligible}"
    );
    assert!(sheet_wrong <= SHEET_WRONG, "sheet metal: {sheet_wrong} wrong poses");
}

/// A heap of 30 L brackets (20 mm legs) holds about 22 parts' worth of scan points: at a fixed
/// 10,000 dipoles a round, the dense first round drew about 450 per part, and a bracket turned
/// by a quarter turn about its bend, or laid across two neighbours, won the place of a true
/// one. With the dipoles scaled to the parts the data may hold
/// (`LocateOptions::dipoles_per_part`), fewer poses are wrong and more brackets are found.
#[test]
fn a_heap_of_many_parts_gets_dipoles_for_each() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../samples/corpus/l_bracket.stl");
    let mesh = binpick_io::mesh::read_mesh_scaled(&path, 0.001).unwrap();
    let model = Model::build(&mesh, &ModelOptions::default()).unwrap();
    let fixed = LocateOptions { dipoles_per_part: 0.0, ..Default::default() };
    let (mut found, mut wrong, mut found_fixed, mut wrong_fixed, mut eligible) = (0, 0, 0, 0, 0);
    for seed in 100..103 {
        let (_, f, e, w) = pile(&mesh, &model, 30, seed);
        let (_, g, _, v) = pile_with(&mesh, &model, 30, seed, &fixed, (&model).into());
        eprintln!("seed {seed}: found {f}/{e}, wrong {w}; at a fixed 10,000 dipoles {g}, wrong {v}");
        (found, wrong, eligible) = (found + f, wrong + w, eligible + e);
        (found_fixed, wrong_fixed) = (found_fixed + g, wrong_fixed + v);
    }
    // Measured: found 65 of 85 (0.76), 2 wrong by default; 54 and 10 wrong at a fixed 10,000.
    assert!(found as Real >= 0.65 * eligible as Real, "found {found}/{eligible}");
    assert!(wrong <= 8, "{wrong} wrong poses");
    assert!(
        found >= found_fixed && wrong + 3 <= wrong_fixed,
        "found {found}, wrong {wrong} against {found_fixed}, {wrong_fixed} at a fixed 10,000 dipoles"
    );
}

/// Snap rings (40 mm, 1.75 mm thick) lying flat on one another: their outline steps down by
/// their thickness, so a depth edge must be a smaller step than that. At 1.5 sample spacings
/// (2.8 mm, the step for a part of thick walls) the outlines vanish and the edge check fails
/// true poses.
#[test]
fn thin_parts_lying_on_one_another_show_their_outline() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../samples/corpus/snap_ring_40.stl");
    let mesh = binpick_io::mesh::read_mesh_scaled(&path, 0.001).unwrap();
    let model = Model::build(&mesh, &ModelOptions::default()).unwrap();
    let thick = ScanScale::from(model.spacing());
    let o = LocateOptions::default();
    let (mut found, mut wrong, mut found_thick, mut eligible) = (0, 0, 0, 0);
    for seed in 100..102 {
        let (_, f, e, w) = pile(&mesh, &model, 30, seed);
        let (_, g, _, _) = pile_with(&mesh, &model, 30, seed, &o, thick);
        eprintln!("seed {seed}: found {f}/{e}, wrong {w}; with the step of thick walls {g}");
        (found, wrong, eligible, found_thick) = (found + f, wrong + w, eligible + e, found_thick + g);
    }
    // Measured: 50 of 55 found (0.91), none wrong; 43 with the step of thick walls.
    assert!(found as Real >= 0.8 * eligible as Real, "found {found}/{eligible}");
    assert!(wrong <= 1, "{wrong} wrong poses");
    assert!(found >= found_thick + 6, "found {found} against {found_thick} with the step of thick walls");
}

#[test]
fn meshes_with_unshared_vertices_have_the_same_creases() {
    let g = gear(&GearParams::default()).unwrap();
    let loose = unshared(&g);
    assert_eq!(loose.vertices().len(), 3 * g.faces().len());
    let a = Model::build(&g, &ModelOptions::default()).unwrap();
    let b = Model::build(&loose, &ModelOptions::default()).unwrap();
    assert!(a.crease_count() > 1000, "{}", a.crease_count());
    assert_eq!(a.crease_count(), b.crease_count());
    assert_eq!(a.tripole_count(), b.tripole_count());
    assert_eq!(a.points(), b.points());
}

#[test]
fn part_sizes_are_answered_clearly() {
    let cube = |side: Real| Mesh::cuboid(Vector3::repeat(side / 2.0));
    // 1 mm and 2 m parts are modelled; their spacing follows their size.
    let tiny = Model::build(&cube(0.0006), &ModelOptions::default()).unwrap();
    assert!(tiny.spacing() < 1e-4 && tiny.points().len() >= MIN_SAMPLES);
    let huge = Model::build(&Mesh::cuboid(Vector3::new(1.0, 0.3, 0.2)), &ModelOptions::default()).unwrap();
    assert!(huge.spacing() > 0.03);
    // A gear in millimetres (70 "metres" across) gets the unit hint; a speck gets its size.
    let mm = scaled(&gear(&GearParams::default()).unwrap(), 1000.0);
    let e = Model::build(&mm, &ModelOptions::default()).unwrap_err().to_string();
    assert!(e.contains("millimetres") && e.contains("--mesh-unit 0.001"), "{e}");
    let e = Model::build(&cube(0.0003), &ModelOptions::default()).unwrap_err().to_string();
    assert!(e.contains("under 1 mm"), "{e}");
    // Degenerate: no area, no triangles.
    let flat =
        Mesh::new(vec![Point3::origin(), Point3::new(0.01, 0.0, 0.0), Point3::new(0.02, 0.0, 0.0)], vec![[0, 1, 2]])
            .unwrap();
    assert!(matches!(Model::build(&flat, &ModelOptions::default()), Err(LocateError::Model(_))));
}

#[test]
fn sample_budgets_adapt_to_the_mesh() {
    // A cube sampled at 1 % of its diameter would need some 20,000 samples: the spacing
    // widens to the budget instead of refusing the mesh.
    let cube = Mesh::cuboid(Vector3::repeat(0.02));
    let m = Model::build(&cube, &ModelOptions { sampling: 0.01, ..Default::default() }).unwrap();
    assert!(m.points().len() <= MAX_SAMPLES && m.points().len() > MAX_SAMPLES / 2, "{}", m.points().len());
    assert!(m.spacing() > 0.015 * m.diameter(), "{}", m.spacing());
    // A slender pin, 100 x 2 x 2 mm: the spacing narrows so that it has enough samples.
    let pin = Mesh::cuboid(Vector3::new(0.05, 0.001, 0.001));
    let m = Model::build(&pin, &ModelOptions::default()).unwrap();
    assert!(m.points().len() >= MIN_SAMPLES, "{}", m.points().len());
    assert!(m.spacing() < 0.04 * m.diameter());
}
