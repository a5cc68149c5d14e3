//! Real photographs with ground truth made independently of binpick (OpenCV's Canny and
//! `fitEllipse`, seeded by hand, by OpenCV's Hough circles or by thresholded blobs:
//! `scripts/real_truth.py`): scikit-image's `coins` (24 coins) and `coffee` (a cup's two rims
//! and its saucer's rim, which the cup partly hides), OpenCV's `smarties` (12 sweets, two more
//! cut by the image's edge), `stuff` (a lid, a ball and a coin through a webcam) and
//! `dualCircles` (70 dots of two circle-grid calibration patterns; 17 more that drawn lines or
//! a tape measure cross are "don't care", truth score 0).

use std::path::Path;

use binpick_core::Ellipse;
use binpick_vision::eval::{match_ellipses, MatchCounts};
use binpick_vision::{detect_ellipses, DetectOptions};

/// The detector's ellipses on an image against its truth (IoU ≥ 0.8).
fn matches(image: &image::GrayImage, truth: &[(Ellipse, bool)], options: &DetectOptions) -> MatchCounts {
    let found = detect_ellipses(image, options).unwrap();
    let detected: Vec<Ellipse> = found.ellipses.iter().map(|d| d.ellipse).collect();
    match_ellipses(truth, &detected, 0.8)
}

fn score(name: &str, options: &DetectOptions) -> MatchCounts {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/real");
    let image = binpick_io::image::read_gray8(&dir.join(format!("{name}.png"))).unwrap();
    let truth: Vec<(Ellipse, bool)> = binpick_io::json::read_ellipses(&dir.join(format!("{name}.json")))
        .unwrap()
        .into_iter()
        .map(|(e, score)| (e, score > 0.0))
        .collect();
    let m = matches(&image, &truth, options);
    eprintln!(
        "{name}: {} true: TP {} FP {} FN {}, F {:.3}",
        truth.iter().filter(|t| t.1).count(),
        m.true_positives,
        m.false_positives,
        m.false_negatives,
        m.f_score()
    );
    m
}

#[test]
fn coins_a_cup_sweets_a_desk_and_calibration_dots() {
    let defaults = DetectOptions::default();
    let mut all = MatchCounts::default();
    for name in ["coins", "coffee", "smarties", "stuff", "dualCircles"] {
        let m = score(name, &defaults);
        // Every image: most of what is there is found (the least, coffee: 2 of 3 rims).
        assert!(m.recall() >= 0.6, "{name}: recall {:.3}", m.recall());
        all += m;
    }
    eprintln!(
        "all: TP {} FP {} FN {}, F {:.3}",
        all.true_positives,
        all.false_positives,
        all.false_negatives,
        all.f_score()
    );
    // Measured: F 0.929 (111 of 112 found, 16 false: since the least semi-minor axis went
    // from 6 to 3 px, six are the highlights on the sweets and three small spots on the cup
    // and the patterns' cardboard; since the rims of printed rings, a "33" on the tape
    // measure); the floor leaves room for two more false ellipses.
    assert!(all.f_score() >= 0.92, "F {:.3}", all.f_score());
}

#[test]
fn small_calibration_dots_are_found_whole() {
    // Dots of 6.5–7 px radius: the corner test alone would cut each rim into 10 px pieces.
    let m = score("dualCircles", &DetectOptions::default());
    assert_eq!(m.false_negatives, 0, "{m:?}");
}

#[test]
fn coins_on_a_plain_tray() {
    // One contrast all round the rim rejects chance ellipses in the relief without losing a
    // coin.
    let plain = DetectOptions { min_polarity: 0.95, ..DetectOptions::default() };
    let coins = score("coins", &plain);
    assert_eq!(coins.false_negatives, 0);
    assert!(coins.false_positives < 2, "{coins:?}");
}

#[test]
fn dots_of_the_calibration_photo_shrunk_to_half_are_found_by_default() {
    // The calibration photo shrunk to half by 2 x 2 averaging (dots of about 3.3 px radius) and
    // its truth mapped exactly (pixel centres x -> (x + 0.5) / 2 - 0.5): the default least axis
    // (3 px) finds them, each through the small tests; the old default of 6 px found none.
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/real");
    let full = binpick_io::image::read_gray8(&dir.join("dualCircles.png")).unwrap();
    let (w, h) = (full.width() / 2, full.height() / 2);
    let half = image::GrayImage::from_fn(w, h, |x, y| {
        let s: u32 = [(0, 0), (1, 0), (0, 1), (1, 1)]
            .iter()
            .map(|(dx, dy)| full.get_pixel(2 * x + dx, 2 * y + dy)[0] as u32)
            .sum();
        image::Luma([((s + 2) / 4) as u8])
    });
    let truth: Vec<(Ellipse, bool)> = binpick_io::json::read_ellipses(&dir.join("dualCircles.json"))
        .unwrap()
        .into_iter()
        .map(|(e, score)| {
            let e = Ellipse::new((e.cx + 0.5) / 2.0 - 0.5, (e.cy + 0.5) / 2.0 - 0.5, e.a / 2.0, e.b / 2.0, e.angle)
                .unwrap();
            (e, score > 0.0)
        })
        .collect();
    let run = |o: &DetectOptions| matches(&half, &truth, o);
    let default = run(&DetectOptions::default());
    let large = run(&DetectOptions { min_axis: 6.0, ..DetectOptions::default() });
    eprintln!("default {default:?}; min_axis 6 {large:?}");
    assert_eq!(large.true_positives, 0, "{large:?}");
    // Measured here: 61 of 70 dots, 5 false ellipses. Before the found ellipses were grown by
    // the smoothing's inward shift of a curved edge: 24 of 70 (their fits fell short of the
    // truth's IoU 0.8); before a small rim's integrity counted the stretches between its
    // pixels, with `min_axis` 3: 12 of 70.
    assert!(default.true_positives >= 52, "{default:?}");
    assert!(default.false_positives <= 8, "{default:?}");
}

#[test]
fn coins_crossed_by_bars_are_whole_again_through_grouping() {
    // Each coin of the photograph crossed by a painted bar through its centre (3 px wide, a
    // grey of its own, a turn of 37° from the last): its rim is left as two arcs of under half
    // its perimeter each, which no single curve passes. A coin counts while at most 30 % of its
    // rim is hidden (all of them here).
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/real");
    let mut image = binpick_io::image::read_gray8(&dir.join("coins.png")).unwrap();
    let truth0: Vec<(Ellipse, bool)> = binpick_io::json::read_ellipses(&dir.join("coins.json"))
        .unwrap()
        .into_iter()
        .map(|(e, score)| (e, score > 0.0))
        .collect();
    let (w, h) = (image.width() as i64, image.height() as i64);
    let mut hidden = vec![false; (w * h) as usize];
    for (k, (e, _)) in truth0.iter().enumerate() {
        let t = (37.0 * k as f64).to_radians();
        let (dx, dy) = (t.cos(), t.sin());
        let (half_len, half_width) = (1.4 * e.a, 1.5);
        let grey = ((k * 97 + 40) % 256) as u8;
        for y in 0..h {
            for x in 0..w {
                let (px, py) = (x as f64 - e.cx, y as f64 - e.cy);
                let (along, across) = (px * dx + py * dy, -px * dy + py * dx);
                if along.abs() <= half_len && across.abs() <= half_width {
                    image.put_pixel(x as u32, y as u32, image::Luma([grey]));
                    hidden[(y * w + x) as usize] = true;
                }
            }
        }
    }
    let truth: Vec<(Ellipse, bool)> = truth0
        .iter()
        .map(|(e, counts)| {
            let n = 360;
            let covered = (0..n)
                .map(|i| e.point_at(i as f64 / n as f64 * std::f64::consts::TAU))
                .filter(|p| {
                    let (x, y) = (p.x.round() as i64, p.y.round() as i64);
                    x >= 0 && y >= 0 && x < w && y < h && hidden[(y * w + x) as usize]
                })
                .count();
            (*e, *counts && covered as f64 / n as f64 <= 0.3)
        })
        .collect();
    let run = |o: &DetectOptions| matches(&image, &truth, o);
    let grouped = run(&DetectOptions::default());
    let single = run(&DetectOptions { grouping: false, ..DetectOptions::default() });
    eprintln!("grouped {grouped:?} F {:.3}; single curves {single:?} F {:.3}", grouped.f_score(), single.f_score());
    assert!(truth.iter().filter(|t| t.1).count() >= 20);
    // Measured: grouped 22 of 24 coins, 2 false (F 0.917; 21 and 3 before curves' ends could
    // reach across a gap of a share of their length); single curves 17 and 10 false (F 0.667),
    // most of them half coins (15 false, F 0.607, before a target on pixels already claimed by
    // a better one was dropped).
    assert!(grouped.f_score() >= 0.8, "{grouped:?}");
    assert!(grouped.f_score() >= single.f_score() + 0.15, "{grouped:?} against {single:?}");
}
