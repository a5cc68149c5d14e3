//! How the detector's time grows with the number of ellipses and the image size: simulated
//! belts of 2 to 16 pistons seen at 512x384, 1024x768 and 2048x1536 (the same view, the
//! camera's resolution scaled), one thread, the median of RUNS runs per scene with the
//! detector's buffers kept, per stage.
//!
//! `cargo run --release -p binpick-vision --example scaling -- [RUNS] [OUT.svg]`
//!
//! Prints a table (pixels, true ellipses, found, total and per-stage milliseconds) and, with
//! OUT.svg, draws total time against the number of true ellipses, one line per image size.

use binpick_core::Real;
use binpick_sim::conveyor::{make_conveyor_scene, ConveyorOptions};
use binpick_vision::detect::StageTimings;
use binpick_vision::{DetectOptions, EllipseDetector};

struct Row {
    width: u32,
    height: u32,
    ellipses: usize,
    total: Real,
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let runs: usize = args.first().and_then(|a| a.parse().ok()).unwrap_or(15);
    let svg = args.get(1).cloned();
    // The detector runs on the calling thread.
    let names: Vec<&str> = StageTimings::default().stages().iter().map(|(n, _)| *n).collect();
    println!("| image | ellipses in the truth (every kind) | found | total ms | {} |", names.join(" | "));
    println!("|---|---|---|---|{}", "---|".repeat(names.len()));
    let mut rows = Vec::new();
    for scale in [0.5, 1.0, 2.0] {
        for pistons in [2usize, 4, 8, 12, 16] {
            let mut o = ConveyorOptions::new(pistons, pistons / 2, 3000 + pistons as u64);
            let c = &mut o.camera;
            c.fx *= scale;
            c.fy *= scale;
            c.cx = (c.cx + 0.5) * scale - 0.5;
            c.cy = (c.cy + 0.5) * scale - 0.5;
            c.width = (c.width as Real * scale) as u32;
            c.height = (c.height as Real * scale) as u32;
            o.blur_sigma *= scale;
            let Ok(scene) = make_conveyor_scene(&o) else {
                eprintln!("{pistons} pistons at {scale}x: no scene");
                continue;
            };
            let ellipses: usize = scene.truth.pistons.iter().map(|p| p.ellipses.len()).sum();
            let mut detector = EllipseDetector::new(DetectOptions::default()).expect("options");
            let mut times: Vec<StageTimings> = Vec::with_capacity(runs);
            let mut found = 0;
            for _ in 0..runs {
                let d = detector.detect(&scene.image).expect("detect");
                found = d.ellipses.len();
                times.push(d.timings);
            }
            let med = |f: &dyn Fn(&StageTimings) -> Real| {
                let mut v: Vec<Real> = times.iter().map(f).collect();
                v.sort_by(Real::total_cmp);
                v[v.len() / 2]
            };
            let total = med(&|t| t.total().as_secs_f64() * 1e3);
            let stages: Vec<Real> = (0..names.len()).map(|k| med(&|t| t.stages()[k].1.as_secs_f64() * 1e3)).collect();
            let (w, h) = (scene.image.width(), scene.image.height());
            println!(
                "| {w}x{h} | {ellipses} | {found} | {total:.2} | {} |",
                stages.iter().map(|s| format!("{s:.2}")).collect::<Vec<_>>().join(" | ")
            );
            rows.push(Row { width: w, height: h, ellipses, total });
        }
    }
    if let Some(path) = svg {
        std::fs::write(&path, plot(&rows)).expect("write the plot");
        eprintln!("plot: {path}");
    }
}

/// Total time against true ellipses, a line per image size (log time axis).
fn plot(rows: &[Row]) -> String {
    let (w, h, m) = (640.0, 400.0, 60.0);
    let xmax = rows.iter().map(|r| r.ellipses).max().unwrap_or(1).max(1) as Real;
    let (tmin, tmax) =
        rows.iter().fold((Real::INFINITY, Real::NEG_INFINITY), |(a, b), r| (a.min(r.total), b.max(r.total)));
    let (lmin, lmax) = ((tmin.max(1e-3) / 1.5).log10(), (tmax.max(1e-3) * 1.5).log10());
    let x = |e: Real| m + (w - 2.0 * m) * e / xmax;
    let y = |t: Real| h - m - (h - 2.0 * m) * (t.max(1e-3).log10() - lmin) / (lmax - lmin).max(1e-9);
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
    );
    s += &format!(
        "<line x1=\"{m}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"black\"/><line x1=\"{m}\" y1=\"{m}\" x2=\"{m}\" y2=\"{}\" stroke=\"black\"/>\n",
        h - m,
        w - m,
        h - m,
        h - m
    );
    s += &format!(
        "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">true ellipses in the image</text>\n",
        w / 2.0,
        h - 20.0
    );
    s += &format!("<text x=\"15\" y=\"{}\" transform=\"rotate(-90 15 {})\" text-anchor=\"middle\">detection, ms (one thread, log)</text>\n", h / 2.0, h / 2.0);
    let mut t = (10.0 as Real).powf(lmin.floor());
    while t <= (10.0 as Real).powf(lmax) {
        for k in [1.0, 2.0, 5.0] {
            let v = t * k;
            if v.log10() >= lmin && v.log10() <= lmax {
                s += &format!("<text x=\"{}\" y=\"{}\" text-anchor=\"end\">{v}</text>\n", m - 5.0, y(v) + 4.0);
            }
        }
        t *= 10.0;
    }
    let colours = ["#1b9e77", "#d95f02", "#7570b3"];
    let mut sizes: Vec<(u32, u32)> = rows.iter().map(|r| (r.width, r.height)).collect();
    sizes.dedup();
    for (k, (sw, sh)) in sizes.iter().enumerate() {
        let pts: Vec<String> = rows
            .iter()
            .filter(|r| (r.width, r.height) == (*sw, *sh))
            .map(|r| format!("{:.1},{:.1}", x(r.ellipses as Real), y(r.total)))
            .collect();
        let c = colours[k % colours.len()];
        s += &format!("<polyline fill=\"none\" stroke=\"{c}\" stroke-width=\"2\" points=\"{}\"/>\n", pts.join(" "));
        s += &format!("<text x=\"{}\" y=\"{}\" fill=\"{c}\">{sw}x{sh}</text>\n", w - m - 90.0, m + 16.0 * k as Real);
    }
    s += "</svg>\n";
    s
}
