//! Times the detector's stages on one image, many runs: `stage_times IMAGE [RUNS]`.
use std::time::Instant;

use binpick_vision::detect::StageTimings;
fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let img = image::open(&args[0]).expect("image").into_luma8();
    let runs: usize = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(20);
    let mut grad = Vec::new();
    let mut edges = Vec::new();
    for _ in 0..runs {
        let t = Instant::now();
        let g = binpick_vision::edges::Gradients::of(&img);
        grad.push(t.elapsed().as_secs_f64() * 1e3);
        std::hint::black_box(&g);
        let t = Instant::now();
        let e = binpick_vision::edges::edge_map_with_gradients(&img, &Default::default()).expect("edges");
        edges.push(t.elapsed().as_secs_f64() * 1e3);
        std::hint::black_box(&e);
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let mut detector = binpick_vision::EllipseDetector::new(Default::default()).expect("options");
    let found = (0..runs).map(|_| detector.detect(&img).expect("detect").timings).collect::<Vec<_>>();
    println!("gradients {:.2} ms, edge map {:.2} ms (medians of {runs})", med(&mut grad), med(&mut edges));
    for (k, (name, _)) in StageTimings::default().stages().iter().enumerate() {
        let mut v: Vec<f64> = found.iter().map(|t| t.stages()[k].1.as_secs_f64() * 1e3).collect();
        println!("  {name:10} {:.2} ms", med(&mut v));
    }
    let mut v: Vec<f64> = found.iter().map(|t| t.total().as_secs_f64() * 1e3).collect();
    println!("  total      {:.2} ms", med(&mut v));
}
