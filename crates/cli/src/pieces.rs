//! `binpick match pieces`.

use std::fmt::Write as _;

use anyhow::Context;
use binpick_vision::puzzle::{recognise, PuzzleOptions, Segmentation};
use image::Rgb;

use crate::cli::MatchPiecesArgs;
use crate::{bad_input, emit};
use binpick_io::draw::put;

/// `binpick match pieces`.
pub fn run(a: &MatchPiecesArgs) -> anyhow::Result<()> {
    let img = binpick_io::image::read_image(&a.image).map_err(bad_input)?.0.into_rgb8();
    let mut o = PuzzleOptions::default();
    match (&a.piece_box, &a.slot_box) {
        (None, None) => {}
        (Some(p), Some(s)) => o.segmentation = Segmentation::Boxes { pieces: *p, slots: *s },
        _ => return Err(bad_input(anyhow::anyhow!("give both --piece-box and --slot-box, or neither"))),
    }
    let r = recognise(&img, &o);
    if let Some(out) = &a.overlay {
        let mut canvas = img.clone();
        for (k, shapes, colour) in [(0, &r.pieces, Rgb([255, 255, 255])), (1, &r.slots, Rgb([255, 255, 0]))] {
            for (i, s) in shapes.iter().enumerate() {
                for p in &s.contour {
                    put(&mut canvas, p.x, p.y, colour);
                }
                binpick_io::draw::draw_number(
                    &mut canvas,
                    s.centroid.x - 4.0,
                    s.centroid.y - 5.0,
                    i,
                    if k == 0 { Rgb([0, 0, 0]) } else { Rgb([255, 255, 0]) },
                );
            }
        }
        for m in &r.matches {
            if let Some(p) = m.piece {
                let (a, b) = (r.slots[m.slot].centroid, r.pieces[p].centroid);
                let colour = if m.ambiguous { Rgb([255, 140, 0]) } else { Rgb([0, 255, 0]) };
                binpick_io::draw::line(&mut canvas, (a.x, a.y), (b.x, b.y), colour);
            }
        }
        binpick_io::image::write_rgb8(out, &canvas)
            .with_context(|| format!("writing the overlay {}", out.display()))?;
    }
    let mut text = String::new();
    if a.json {
        let list: Vec<serde_json::Value> = r
            .matches
            .iter()
            .map(|m| {
                serde_json::json!({
                    "slot": m.slot,
                    "slot_centre": [r.slots[m.slot].centroid.x, r.slots[m.slot].centroid.y],
                    "piece": m.piece,
                    "piece_centre": m.piece.map(|p| [r.pieces[p].centroid.x, r.pieces[p].centroid.y]),
                    "score": m.score,
                    "runner_up": if m.runner_up.is_finite() { Some(m.runner_up) } else { None },
                    "ambiguous": m.ambiguous,
                })
            })
            .collect();
        let _ = writeln!(
            text,
            "{}",
            serde_json::to_string_pretty(
                &serde_json::json!({ "pieces": r.pieces.len(), "slots": r.slots.len(), "matches": list })
            )?
        );
    } else {
        let _ = writeln!(text, "{}: {} pieces, {} slots", a.image.display(), r.pieces.len(), r.slots.len());
        for m in &r.matches {
            let s = &r.slots[m.slot];
            match m.piece {
                Some(p) => {
                    let c = r.pieces[p].centroid;
                    let _ = writeln!(
                        text,
                        "slot {:2} at ({:6.1}, {:6.1}) <- piece {:2} at ({:6.1}, {:6.1})  score {:.2e}  runner-up {:.2e}{}",
                        m.slot,
                        s.centroid.x,
                        s.centroid.y,
                        p,
                        c.x,
                        c.y,
                        m.score,
                        m.runner_up,
                        if m.ambiguous { "  AMBIGUOUS" } else { "" }
                    );
                }
                None => {
                    let _ =
                        writeln!(text, "slot {:2} at ({:6.1}, {:6.1}): no piece", m.slot, s.centroid.x, s.centroid.y);
                }
            }
        }
    }
    emit(&text)
}
