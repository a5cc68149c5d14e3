//! The detector and the piston classifier on simulated conveyor scenes (noise σ 8, blur σ 1,
//! bars hiding parts of the rims), against the exact ground truth.
//!
//! Scoring: IoU ≥ 0.8, greedy; a true ellipse counts when at most 30 % occluded and 30 % faint
//! (no contrast in the noise-free image), at least 10 px in semi-minor axis and not the crown
//! band's shoulder seam; the others are "don't care".
//! The full evaluation, with figures, is `examples/conveyor_eval.rs`.

use binpick_core::{Ellipse, Real};
use binpick_sim::conveyor::{make_conveyor_scene, ConveyorOptions, EllipseTruth};
use binpick_vision::eval::{match_ellipses, MatchCounts};
use binpick_vision::pistons::{classify_pistons, on_belt, Facing, PistonModel, PistonOptions};
use binpick_vision::{detect_ellipses, DetectOptions};

fn counts(e: &EllipseTruth) -> bool {
    e.occluded_fraction <= 0.3 && e.faint_fraction <= 0.3 && e.kind != "shoulder" && e.b >= 10.0
}

/// The scene's ellipses and whether each counts.
fn truth_of(s: &binpick_sim::conveyor::ConveyorScene) -> Vec<(Ellipse, bool)> {
    s.truth
        .pistons
        .iter()
        .flat_map(|p| p.ellipses.iter())
        .map(|e| (Ellipse::new(e.cx, e.cy, e.a, e.b, e.angle).unwrap(), counts(e)))
        .collect()
}

fn scene(seed: u64) -> binpick_sim::conveyor::ConveyorScene {
    let mut o = ConveyorOptions::new(8, 4, seed);
    o.occluders = 3;
    make_conveyor_scene(&o).unwrap()
}

#[test]
fn ellipses_are_found_with_high_f_score() {
    let mut total = MatchCounts::default();
    let (mut core_found, mut core_total) = (0, 0);
    for seed in 0..6 {
        let s = scene(500 + seed);
        let found = detect_ellipses(&s.image, &DetectOptions::default()).unwrap();
        let detected: Vec<Ellipse> = found.ellipses.iter().map(|d| d.ellipse).collect();
        let truth = truth_of(&s);
        total += match_ellipses(&truth, &detected, 0.8);
        // The edges the piston stage needs: rims of standing pistons and pin holes.
        for p in &s.truth.pistons {
            for e in p.ellipses.iter().filter(|e| counts(e)) {
                if matches!((p.facing, e.kind), ("up", "outer_rim" | "cavity_rim") | ("forward", "pin_hole")) {
                    core_total += 1;
                    let t = Ellipse::new(e.cx, e.cy, e.a, e.b, e.angle).unwrap();
                    core_found += detected.iter().any(|d| d.iou(&t) >= 0.8) as usize;
                }
            }
        }
    }
    eprintln!(
        "TP {} FP {} FN {}: P {:.3} R {:.3} F {:.3}; rims and pin holes {core_found} of {core_total}",
        total.true_positives,
        total.false_positives,
        total.false_negatives,
        total.precision(),
        total.recall(),
        total.f_score()
    );
    // Release figures over 20 scenes (examples/conveyor_eval.rs): F 0.936, rims and pin holes
    // 230 of 232. These six scenes hold several bars across rims.
    assert!(core_total >= 60);
    assert!(core_found as Real >= 0.94 * core_total as Real, "{core_found} of {core_total}");
    assert!(total.f_score() >= 0.85, "F {:.3}", total.f_score());
}

#[test]
fn pistons_are_told_apart_and_lying_axes_found() {
    let model = PistonModel {
        focal_px: 1200.0,
        belt_distance: 0.8,
        piston: binpick_sim::shapes::PistonParams::default().shape,
    };
    for model in [Some(model), None] {
        let (mut right, mut total, mut extra) = (0, 0, 0);
        let mut axis_errors = Vec::new();
        let (mut lying, mut crown_right, mut crown_wrong) = (0, 0, 0);
        let (mut place_errors, mut belt_axis_errors) = (Vec::new(), Vec::new());
        for seed in 0..4 {
            let s = scene(700 + seed);
            let found = detect_ellipses(&s.image, &DetectOptions::default()).unwrap();
            let pistons = classify_pistons(&s.image, &found.ellipses, &PistonOptions { model, ..Default::default() });
            let mut used = vec![false; pistons.len()];
            for t in &s.truth.pistons {
                // The true centre in the image: the open end's rim (up) or the pin hole (forward).
                let kind = if t.facing == "up" { "outer_rim" } else { "pin_hole" };
                let Some(e) = t.ellipses.iter().find(|e| e.kind == kind) else { continue };
                total += 1;
                let hit = pistons
                    .iter()
                    .enumerate()
                    .find(|(i, d)| !used[*i] && (d.center.x - e.cx).hypot(d.center.y - e.cy) < 12.0);
                let Some((i, d)) = hit else {
                    eprintln!("seed {}: {} piston at ({:.0}, {:.0}) not found", 700 + seed, t.facing, e.cx, e.cy);
                    continue;
                };
                used[i] = true;
                if d.facing.as_str() == t.facing {
                    right += 1;
                    // Its place on the belt.
                    let m = s.truth.t_world_cam;
                    let t_belt_cam = binpick_core::Pose::from_parts(
                        binpick_core::Translation3::new(m[0][3], m[1][3], m[2][3]),
                        binpick_core::UnitQuaternion::from_matrix(&binpick_core::Matrix3::new(
                            m[0][0], m[0][1], m[0][2], m[1][0], m[1][1], m[1][2], m[2][0], m[2][1], m[2][2],
                        )),
                    );
                    let b = on_belt(d, &s.camera, &t_belt_cam, &binpick_core::PistonShape::default()).unwrap();
                    let known = b.facing == Facing::Up || b.crown_angle.is_some();
                    if known {
                        let err = (b.position[0] - t.belt_position[0]).hypot(b.position[1] - t.belt_position[1]);
                        place_errors.push(err * 1e3);
                    }
                    if let (Some(c), Some(w)) = (b.crown_angle, t.axis_angle) {
                        let e = (c - w + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
                        belt_axis_errors.push(e.abs().to_degrees());
                    }
                }
                if let (Facing::Forward, Some(angle), Some(world)) = (d.facing, d.axis_angle, t.axis_angle) {
                    // The camera looks down with image y = −world y: image angle = −world angle.
                    let diff = (angle + world).rem_euclid(std::f64::consts::PI);
                    axis_errors.push(diff.min(std::f64::consts::PI - diff).to_degrees());
                    // Which end is the crown.
                    lying += 1;
                    if let Some(c) = d.crown_angle {
                        let e =
                            (c + world + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
                        if e.abs() < std::f64::consts::FRAC_PI_2 {
                            crown_right += 1;
                        } else {
                            crown_wrong += 1;
                        }
                    }
                }
            }
            for (d, _) in pistons.iter().zip(&used).filter(|(_, u)| !**u) {
                eprintln!(
                    "seed {}: extra {} at ({:.0}, {:.0}) a {:.1} b {:.1} inner {}",
                    700 + seed,
                    d.facing.as_str(),
                    d.center.x,
                    d.center.y,
                    d.ellipse.a,
                    d.ellipse.b,
                    d.inner.is_some()
                );
                extra += 1;
            }
        }
        axis_errors.sort_by(f64::total_cmp);
        let worst = axis_errors.last().copied().unwrap_or(0.0);
        eprintln!(
            "model {}: {right} of {total} right, {extra} extra; axis error median {:.1}°, worst {worst:.1}°",
            model.is_some(),
            axis_errors.get(axis_errors.len() / 2).copied().unwrap_or(0.0)
        );
        assert!(total >= 30);
        assert!(right as Real >= 0.9 * total as Real, "{right} of {total}");
        assert!(extra <= 4, "{extra} pistons that are not there");
        assert!(axis_errors.len() >= 12 && worst < 10.0, "axis errors {axis_errors:?}");
        eprintln!("crown end: {crown_right} right, {crown_wrong} wrong, of {lying} lying");
        let worst_place = place_errors.iter().copied().fold(0.0, f64::max);
        let worst_axis = belt_axis_errors.iter().copied().fold(0.0, f64::max);
        eprintln!(
            "on the belt: {} placed, worst {worst_place:.2} mm; crown direction worst {worst_axis:.1}°",
            place_errors.len()
        );
        // Sub-millimetre for most; a rim half hidden by a bar shifts its ellipse by millimetres.
        place_errors.sort_by(f64::total_cmp);
        assert!(place_errors.len() >= 25 && worst_place < 6.0, "{place_errors:?}");
        assert!(place_errors[place_errors.len() / 2] < 0.5, "{place_errors:?}");
        assert!(worst_axis < 8.0, "{belt_axis_errors:?}");
        assert!(
            crown_wrong == 0 && crown_right as Real >= 0.9 * lying as Real,
            "crown: {crown_right} right, {crown_wrong} wrong of {lying}"
        );
    }
}

#[test]
fn rims_cut_in_two_by_bars_are_whole_again_through_grouping() {
    // Ten bars through the pistons' centres (0–0.3 radii off): a rim crossed by one is left as
    // two arcs of under half its perimeter each, which no single curve passes as an ellipse
    // (eq. 5 asks for more than four of eight directions). Grouping joins them.
    let (mut grouped, mut single) = (MatchCounts::default(), MatchCounts::default());
    for seed in 0..8 {
        let mut o = ConveyorOptions::new(8, 4, 1000 + seed);
        o.occluders = 10;
        o.occluder_offset = [0.0, 0.3];
        let s = make_conveyor_scene(&o).unwrap();
        let truth = truth_of(&s);
        for (grouping, total) in [(true, &mut grouped), (false, &mut single)] {
            let found = detect_ellipses(&s.image, &DetectOptions { grouping, ..DetectOptions::default() }).unwrap();
            let detected: Vec<Ellipse> = found.ellipses.iter().map(|d| d.ellipse).collect();
            *total += match_ellipses(&truth, &detected, 0.8);
        }
    }
    eprintln!(
        "grouped F {:.3} R {:.3}; single curves F {:.3} R {:.3}",
        grouped.f_score(),
        grouped.recall(),
        single.f_score(),
        single.recall()
    );
    // Release figures on these 8 scenes (examples/conveyor_eval.rs, BASE_SEED=1000
    // OCCLUDER_OFFSET=0,0.3, with and without NO_GROUPING): F 0.928 (R 0.892) grouped, F 0.814
    // (R 0.708) single curves.
    assert!(grouped.true_positives + grouped.false_negatives >= 50);
    assert!(grouped.f_score() >= 0.88, "F {:.3}", grouped.f_score());
    assert!(grouped.f_score() >= single.f_score() + 0.06, "{:.3} vs {:.3}", grouped.f_score(), single.f_score());
}
