//! The ellipse detector on simulated conveyor scenes: precision, recall and F against the
//! exact ground truth (IoU ≥ 0.8, greedy; ellipses more than 30 % occluded or faint, thinner
//! than 10 px (semi-minor axis) or on the crown band's 1.5 mm shoulder seam are "don't care"),
//! per-stage timings, and the misses.
//!
//! `cargo run --release -p binpick-vision --example conveyor_eval -- [SCENES] [OCCLUDERS] [JPEG]`
//!
//! Options can be overridden for experiments through the environment: `MAX_RESIDUAL`,
//! `CURVE_RESIDUAL`, `MIN_SUPPORT`, `MIN_AXIS`, `MIN_ASPECT`, `MIN_POLARITY`, `BETA`,
//! `HIGH_SIGMAS`, `LOW_SIGMAS`; `NO_GROUPING` makes every candidate a single curve;
//! `OCCLUDER_OFFSET=lo,hi` places the bars' centre lines lo–hi piston radii from the pistons'
//! centres (0.5,1.3 by default; 0,0.3 cuts rims into halves); `BASE_SEED` (default 1000) picks
//! the scenes, `VERBOSE` lists misses and false detections, `POLARITY` prints each
//! detection's polarity.

use binpick_core::{Ellipse, Real};
use binpick_sim::conveyor::{make_conveyor_scene, ConveyorOptions};
use binpick_vision::eval::{match_ellipses, MatchCounts};
use binpick_vision::{detect_ellipses, DetectOptions};

/// Whether a true ellipse counts: at most 30 % occluded and at most 30 % faint (no contrast in
/// the noise-free image: a lying piston's crown turned from the light against the belt), not
/// the shoulder seam, and a minor
/// semi-axis of at least 10 px (below that the end faces of lying pistons are seen nearly
/// edge-on and their outer and cavity rims lie 1–2 px apart: IoU ≥ 0.8 asks for more than the
/// edges can tell).
fn counts(e: &binpick_sim::conveyor::EllipseTruth) -> bool {
    e.occluded_fraction <= 0.3 && e.faint_fraction <= 0.3 && e.kind != "shoulder" && e.b >= 10.0
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let scenes: u64 = args.first().and_then(|a| a.parse().ok()).unwrap_or(20);
    let occluders: usize = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(3);
    let jpeg: Option<u8> = args.get(2).and_then(|a| a.parse().ok());
    let mut options = DetectOptions::default();
    let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<Real>().ok());
    if let Some(v) = env("MAX_RESIDUAL") {
        options.max_residual = v;
    }
    if let Some(v) = env("HIGH_SIGMAS") {
        options.edges.high_sigmas = v as f32;
    }
    if let Some(v) = env("LOW_SIGMAS") {
        options.edges.low_sigmas = v as f32;
    }
    if let Some(v) = env("MIN_POLARITY") {
        options.min_polarity = v;
    }
    if let Some(v) = env("MIN_AXIS") {
        options.min_axis = v;
    }
    if let Some(v) = env("CURVE_RESIDUAL") {
        options.curve_residual = v;
    }
    if let Some(v) = env("MIN_SUPPORT") {
        options.min_support = v;
    }
    if let Some(v) = env("MIN_ASPECT") {
        options.min_aspect = v;
    }
    if let Some(v) = env("BETA") {
        options.beta = v;
    }
    options.grouping = std::env::var("NO_GROUPING").is_err();
    let offset: Option<[Real; 2]> = std::env::var("OCCLUDER_OFFSET").ok().and_then(|v| {
        let r: Vec<Real> = v.split(',').filter_map(|x| x.trim().parse().ok()).collect();
        (r.len() == 2).then(|| [r[0], r[1]])
    });
    let mut total = MatchCounts::default();
    let mut times = Vec::new();
    let mut per_kind: std::collections::BTreeMap<String, (usize, usize)> = Default::default();
    for seed in 0..scenes {
        let base: u64 = std::env::var("BASE_SEED").ok().and_then(|v| v.parse().ok()).unwrap_or(1000);
        let seed = base + seed;
        let mut o = ConveyorOptions::new(8, 4, seed);
        o.occluders = occluders;
        if let Some(r) = offset {
            o.occluder_offset = r;
        }
        o.jpeg_quality = jpeg;
        let scene = make_conveyor_scene(&o).expect("scene");
        let found = detect_ellipses(&scene.image, &options).expect("detect");
        times.push(found.timings.total().as_secs_f64() * 1e3);
        let truth: Vec<(Ellipse, bool)> = scene
            .truth
            .pistons
            .iter()
            .flat_map(|p| p.ellipses.iter())
            .map(|e| (Ellipse::new(e.cx, e.cy, e.a, e.b, e.angle).expect("truth"), counts(e)))
            .collect();
        let detected: Vec<Ellipse> = found.ellipses.iter().map(|d| d.ellipse).collect();
        if std::env::var("POLARITY").is_ok() {
            for d in &found.ellipses {
                let best = truth.iter().map(|(t, _)| d.ellipse.iou(t)).fold(0.0, Real::max);
                println!("polarity {:.2} {}", d.polarity, if best >= 0.8 { "match" } else { "false" });
            }
        }
        let m = match_ellipses(&truth, &detected, 0.8);
        for p in &scene.truth.pistons {
            for e in p.ellipses.iter().filter(|e| e.occluded_fraction <= 0.3 && e.kind != "shoulder") {
                let faint = if e.faint_fraction > 0.3 { " (faint, don't care)" } else { "" };
                let band = if e.b < 10.0 {
                    " (b < 10 px, don't care)"
                } else if e.b < 16.0 {
                    " (10 <= b < 16 px)"
                } else {
                    ""
                };
                let t = Ellipse::new(e.cx, e.cy, e.a, e.b, e.angle).expect("truth");
                let key = format!("{} {}{band}{faint}", p.facing, e.kind);
                let entry = per_kind.entry(key).or_default();
                entry.0 += 1;
                entry.1 += detected.iter().any(|d| d.iou(&t) >= 0.8) as usize;
            }
        }
        if std::env::var("VERBOSE").is_ok() && m.false_negatives + m.false_positives > 0 {
            println!("seed {}: TP {} FP {} FN {}", seed, m.true_positives, m.false_positives, m.false_negatives);
            for p in &scene.truth.pistons {
                for e in &p.ellipses {
                    let t = Ellipse::new(e.cx, e.cy, e.a, e.b, e.angle).expect("truth");
                    let best = detected.iter().map(|d| d.iou(&t)).fold(0.0, Real::max);
                    if best < 0.8 && counts(e) {
                        println!(
                            "  miss {} {} at ({:.0}, {:.0}) a {:.1} b {:.1}, occluded {:.2}, best IoU {best:.3}",
                            p.facing, e.kind, e.cx, e.cy, e.a, e.b, e.occluded_fraction
                        );
                    }
                }
            }
            for d in &found.ellipses {
                let best = truth.iter().map(|(t, _)| d.ellipse.iou(t)).fold(0.0, Real::max);
                if best < 0.8 {
                    let e = d.ellipse;
                    println!(
                        "  false ({:.0}, {:.0}) a {:.1} b {:.1} support {:.2} residual {:.2} best IoU {best:.3}",
                        e.cx, e.cy, e.a, e.b, d.support, d.residual
                    );
                }
            }
        }
        total += m;
    }
    times.sort_by(f64::total_cmp);
    for (k, (n, found)) in &per_kind {
        println!("{k:32} {found:4} of {n:4} found");
    }
    println!(
        "{scenes} scenes, {occluders} occluders: TP {} FP {} FN {}  P {:.4} R {:.4} F {:.4}; median {:.1} ms",
        total.true_positives,
        total.false_positives,
        total.false_negatives,
        total.precision(),
        total.recall(),
        total.f_score(),
        times[times.len() / 2]
    );
}
