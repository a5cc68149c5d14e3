//! Real photographs with ground truth made independently of binpick (OpenCV's Canny and
//! `fitEllipse`, seeded by hand: `scripts/real_truth.py`): scikit-image's `coins` (24 coins)
//! and `coffee` (a cup's two rims and its saucer's rim, which the cup partly hides).

use std::path::Path;

use binpick_core::Ellipse;
use binpick_vision::eval::{match_ellipses, MatchCounts};
use binpick_vision::{detect_ellipses, DetectOptions};

fn score(name: &str, options: &DetectOptions) -> MatchCounts {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/real");
    let image = binpick_io::image::read_gray8(&dir.join(format!("{name}.png"))).unwrap();
    let truth: Vec<(Ellipse, bool)> = binpick_io::json::read_ellipses(&dir.join(format!("{name}.json")))
        .unwrap()
        .into_iter()
        .map(|(e, _)| (e, true))
        .collect();
    let found = detect_ellipses(&image, options).unwrap();
    let detected: Vec<Ellipse> = found.ellipses.iter().map(|d| d.ellipse).collect();
    let m = match_ellipses(&truth, &detected, 0.8);
    eprintln!(
        "{name}: {} true, {} found: TP {} FP {} FN {}, F {:.3}",
        truth.len(),
        detected.len(),
        m.true_positives,
        m.false_positives,
        m.false_negatives,
        m.f_score()
    );
    m
}

#[test]
fn coins_and_a_coffee_cup() {
    let defaults = DetectOptions::default();
    let coins = score("coins", &defaults);
    let coffee = score("coffee", &defaults);
    let mut all = coins;
    all += coffee;
    eprintln!("both: F {:.3}", all.f_score());
    assert!(coins.recall() >= 0.95, "coins recall {:.3}", coins.recall());
    assert!(all.f_score() >= 0.9, "F {:.3}", all.f_score());
    // Coins on a plain tray: one contrast all round the rim rejects chance ellipses in the
    // relief without losing a coin.
    let plain = DetectOptions { min_polarity: 0.95, ..defaults };
    let coins = score("coins", &plain);
    assert_eq!(coins.false_negatives, 0);
    assert!(coins.false_positives < 2, "{coins:?}");
}
