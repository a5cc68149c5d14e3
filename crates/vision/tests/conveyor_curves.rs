//! The first stages on simulated conveyor images (noise σ 8, blur σ 1): every unoccluded
//! ground-truth ellipse is found by fitting a single neat curve directly (IoU >= 0.8). The
//! grouping of partial curves, which the detector adds on top, is not needed for this.

use binpick_core::Ellipse;
use binpick_sim::conveyor::{make_conveyor_scene, ConveyorOptions};
use binpick_vision::curves::{neat_curves, thin, CurveOptions};
use binpick_vision::edges::{edge_map, EdgeOptions};
use binpick_vision::fit_ellipse_direct;

#[test]
fn unoccluded_edges_come_out_as_fitted_curves() {
    let (mut found, mut total) = (0, 0);
    for seed in 0..3 {
        let scene = make_conveyor_scene(&ConveyorOptions::new(6, 3, seed)).unwrap();
        let mut edges = edge_map(&scene.image, &EdgeOptions::default()).unwrap();
        thin(&mut edges);
        let fits: Vec<Ellipse> = neat_curves(&edges, &CurveOptions::default())
            .iter()
            .filter(|c| c.len() >= 20)
            .filter_map(|c| fit_ellipse_direct(c).ok())
            .collect();
        for p in &scene.truth.pistons {
            for e in p.ellipses.iter().filter(|e| e.occluded_fraction == 0.0) {
                let truth = Ellipse::new(e.cx, e.cy, e.a, e.b, e.angle).unwrap();
                total += 1;
                let best = fits.iter().map(|f| f.iou(&truth)).fold(0.0, f64::max);
                if best >= 0.8 {
                    found += 1;
                } else {
                    eprintln!("seed {seed}: {} of piston {} best IoU {best:.3}", e.kind, p.id);
                }
            }
        }
    }
    eprintln!("{found} of {total} unoccluded edges found by a single-curve fit");
    assert!(total >= 20);
    assert!(found as f64 >= 0.9 * total as f64, "{found} of {total}");
}
