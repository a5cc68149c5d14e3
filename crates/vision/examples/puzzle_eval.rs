//! Puzzle-piece recognition on simulated tables: which piece fits each slot.
//!
//! `cargo run --release -p binpick-vision --example puzzle_eval -- PUZZLES PIECES [SEED]`

use binpick_core::{pose_from_rows, Point2, Point3, Real};
use binpick_sim::puzzle::{make_puzzle_scene, PuzzleOptions as SimOptions};
use binpick_vision::puzzle::{recognise, PuzzleOptions};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|v| v.parse().ok()).unwrap_or(20);
    let pieces: usize = args.get(2).and_then(|v| v.parse().ok()).unwrap_or(8);
    let seed0: u64 = args.get(3).and_then(|v| v.parse().ok()).unwrap_or(1);
    let (mut slots, mut right, mut wrong_confident, mut ambiguous_ok, mut truth_ambiguous, mut flagged) =
        (0, 0, 0, 0, 0, 0);
    let mut times = Vec::new();
    for s in 0..n {
        // Perspective and lighting change: the camera tilted up to ±20°, the light from 0.7
        // to 1.25 times as bright, different per table.
        let mut so = SimOptions::new(pieces, seed0 + s as u64);
        let u = ((seed0 + s as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 11) as Real / (1u64 << 53) as Real;
        so.camera_tilt = (u * 2.0 - 1.0) * 20f64.to_radians();
        so.brightness = 0.7 + 0.55 * ((u * 7.0).fract());
        let scene = make_puzzle_scene(&so).unwrap();
        let t = std::time::Instant::now();
        let r = recognise(&scene.image, &PuzzleOptions::default());
        times.push(t.elapsed().as_secs_f64() * 1e3);
        let project = |rows: &[[Real; 4]; 4]| -> Point2 {
            let p = pose_from_rows(rows).unwrap();
            scene.camera.project(&Point3::from(p.translation.vector)).unwrap()
        };
        let nearest = |c: Point2, shapes: &[binpick_vision::puzzle::Shape]| -> Option<usize> {
            shapes
                .iter()
                .enumerate()
                .min_by(|a, b| (a.1.centroid - c).norm().total_cmp(&(b.1.centroid - c).norm()))
                .map(|x| x.0)
        };
        // Blob index -> truth piece id.
        let piece_of: Vec<Option<u32>> = (0..r.pieces.len())
            .map(|b| scene.truth.pieces.iter().find(|p| nearest(project(&p.pose), &r.pieces) == Some(b)).map(|p| p.id))
            .collect();
        let mut scene_right = 0;
        for st in &scene.truth.slots {
            slots += 1;
            let amb = st.matching_pieces.len() > 1;
            truth_ambiguous += amb as usize;
            let Some(b) = nearest(project(&st.pose), &r.slots) else { continue };
            let m = &r.matches[b];
            flagged += m.ambiguous as usize;
            let chosen = m.piece.and_then(|p| piece_of[p]);
            let ok = chosen.is_some_and(|id| st.matching_pieces.contains(&id));
            if ok {
                right += 1;
                scene_right += 1;
                ambiguous_ok += (amb && m.ambiguous) as usize;
            } else if !m.ambiguous {
                wrong_confident += 1;
            }
        }
        println!(
            "seed {}: {} pieces, {} slots found; {scene_right}/{} slots matched",
            seed0 + s as u64,
            r.pieces.len(),
            r.slots.len(),
            scene.truth.slots.len()
        );
    }
    times.sort_by(|a, b| a.total_cmp(b));
    println!(
        "\n{n} puzzles x {pieces} pieces: {right}/{slots} slots matched ({:.1} %), {wrong_confident} wrong and confident; {truth_ambiguous} slots truly ambiguous ({ambiguous_ok} of them flagged), {flagged} flagged in all; median {:.1} ms per image",
        100.0 * right as Real / slots.max(1) as Real,
        times[times.len() / 2]
    );
}
