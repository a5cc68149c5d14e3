//! Puzzle-piece recognition against the simulator's ground truth.

use binpick_core::{pose_from_rows, Point2, Point3, Real};
use binpick_sim::puzzle::{make_puzzle_scene, PuzzleOptions as SimOptions};
use binpick_vision::puzzle::{recognise, PuzzleOptions, Shape};

fn run(so: &SimOptions) -> (usize, usize, usize) {
    let scene = make_puzzle_scene(so).unwrap();
    let r = recognise(&scene.image, &PuzzleOptions::default());
    assert_eq!(r.pieces.len(), so.pieces, "pieces segmented");
    assert_eq!(r.slots.len(), so.pieces, "slots segmented");
    let project = |rows: &[[Real; 4]; 4]| {
        scene.camera.project(&Point3::from(pose_from_rows(rows).unwrap().translation.vector)).unwrap()
    };
    let nearest = |c: Point2, s: &[Shape]| {
        s.iter().enumerate().min_by(|a, b| (a.1.centroid - c).norm().total_cmp(&(b.1.centroid - c).norm())).unwrap().0
    };
    let piece_of: Vec<u32> = (0..r.pieces.len())
        .map(|b| scene.truth.pieces.iter().find(|p| nearest(project(&p.pose), &r.pieces) == b).unwrap().id)
        .collect();
    let (mut right, mut wrong_confident) = (0, 0);
    for st in &scene.truth.slots {
        let m = &r.matches[nearest(project(&st.pose), &r.slots)];
        let chosen = m.piece.map(|p| piece_of[p]);
        if chosen.is_some_and(|id| st.matching_pieces.contains(&id)) {
            right += 1;
        } else if !m.ambiguous {
            wrong_confident += 1;
        }
    }
    (right, wrong_confident, scene.truth.slots.len())
}

#[test]
fn slots_find_their_pieces_from_above_and_under_a_tilted_camera() {
    let (mut right, mut total) = (0, 0);
    for seed in 1..=4 {
        let (r, w, n) = run(&SimOptions::new(8, seed));
        assert_eq!(w, 0, "seed {seed}: a confident wrong match");
        right += r;
        total += n;
    }
    for (seed, tilt, light) in [(11, 0.25, 0.8), (12, -0.3, 1.2)] {
        let mut so = SimOptions::new(8, seed);
        so.camera_tilt = tilt;
        so.brightness = light;
        let (r, _, n) = run(&so);
        right += r;
        total += n;
    }
    assert!(right as Real >= 0.9 * total as Real, "{right} of {total} slots");
}
