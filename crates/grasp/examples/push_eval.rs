//! The physics check of the push plans: `cargo run --release -p binpick-grasp --example
//! push_eval -- [TRIALS] [SEED] [OUT_DIR]`.
//!
//! 1. TRIALS randomised pushes planned with the nominal piston (0.45 kg, μ 0.6) and run on a
//!    piston whose mass is within ±10 % and friction within ±20 % of it, at a random place and
//!    axis direction, with the plan made from a pose estimate off by up to 1 mm and 2°.
//! 2. A sweep of the push force from 0.05 G to 1.0 G at μ 0.15 to 0.8 (nominal mass, exact
//!    pose): the measured transitions (first force that stands it up, first that slides it) next
//!    to the re-derived and the paper's bounds; a markdown table on stdout and, with OUT_DIR,
//!    `push_window.png` (force 0-1 G across, one band per friction value from 0.15 at the top;
//!    green upright, grey not tipped, red slid, blue other; black ticks the onset force and
//!    μ·G, orange the paper's bounds).
use binpick_grasp::piston::{PistonSpec, PushOptions};
use binpick_sim::push::{lying_pose, pivot_slip, push_outcome, Belt, Pins, PistonBody, PushCommand, PushOutcome};
use rand::{RngExt, SeedableRng};

fn body(spec: &PistonSpec, mass: f64, friction: f64) -> PistonBody {
    PistonBody::from_spec(&PistonSpec { mass, friction, ..*spec })
}

/// Plans a push from the estimate and runs it on the true piston.
fn trial(
    spec: &PistonSpec,
    truth: &PistonBody,
    centre: [f64; 2],
    yaw: f64,
    est: ([f64; 2], f64),
    force: Option<f64>,
) -> Trial {
    let plan = match spec.plan_push(est.0, est.1, &PushOptions::default()) {
        Ok(p) => p,
        Err(e) => panic!("no plan: {e}"),
    };
    let pose = lying_pose(&truth.shape, centre, yaw);
    let mut belt = Belt::new(truth, &[pose]).expect("valid piston");
    let start = plan.waypoints[1].position;
    let pins = Pins::closed(spec);
    let cmd = PushCommand {
        start: binpick_core::Point3::new(start[0], start[1], start[2]),
        direction: binpick_core::Vector3::from(plan.direction),
        force: force.unwrap_or(plan.force),
        stroke: plan.stroke,
    };
    let r = belt.push(&pins, &cmd, 1.0).expect("valid push");
    let after = belt.poses()[0].expect("still on the belt");
    let critical = plan.window.critical_angle;
    Trial {
        outcome: push_outcome(&truth.shape, centre, plan.standing_position, &after),
        pivot_slip: pivot_slip(&truth.shape, centre, yaw, &r.samples, 0, critical),
    }
}

/// One push's outcome and how far its pivot slipped while it tipped.
struct Trial {
    outcome: PushOutcome,
    pivot_slip: Option<f64>,
}

impl Trial {
    /// `U` upright without slipping, `S` slipped while tipping (more than 2 mm) or pushed
    /// along lying, `.` not tipped, `x` anything else.
    fn class(&self) -> char {
        let slipped = self.pivot_slip.is_some_and(|s| s > 0.002) || (self.outcome.lying && self.outcome.slip > 0.005);
        match (slipped, self.outcome.upright, self.outcome.lying) {
            (true, _, _) => 'S',
            (false, true, _) => 'U',
            (false, false, true) => '.',
            _ => 'x',
        }
    }
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let n: usize = a.get(1).and_then(|v| v.parse().ok()).unwrap_or(200);
    let seed: u64 = a.get(2).and_then(|v| v.parse().ok()).unwrap_or(1);
    let out = a.get(3).map(std::path::PathBuf::from);
    let spec = PistonSpec::default();
    let window = spec.force_window(spec.default_push_height());
    let g = window.weight;
    println!(
        "piston {:.2} kg, μ {:.2}: window {:.2}-{:.2} N ({:.3}-{:.3} G), the paper's {:.3}-{:.3} G; critical tilt {:.1}°",
        spec.mass,
        spec.friction,
        window.lower,
        window.upper,
        window.lower / g,
        window.upper / g,
        window.paper_lower / g,
        window.paper_upper / g,
        window.critical_angle.to_degrees()
    );
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut counts = std::collections::BTreeMap::new();
    let (mut slips, mut landing) = (Vec::new(), Vec::new());
    let t0 = std::time::Instant::now();
    for _ in 0..n {
        let mass = spec.mass * rng.random_range(0.9..1.1);
        let mu = spec.friction * rng.random_range(0.8..1.2);
        let centre = [rng.random_range(-0.2..0.2), rng.random_range(-0.15..0.15)];
        let yaw: f64 = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        let est = (
            [centre[0] + rng.random_range(-0.001..0.001), centre[1] + rng.random_range(-0.001..0.001)],
            yaw + rng.random_range(-2f64..2.0).to_radians(),
        );
        let t = trial(&spec, &body(&spec, mass, mu), centre, yaw, est, None);
        let key = if t.outcome.upright {
            "upright"
        } else if t.outcome.lying {
            "still lying"
        } else {
            "other"
        };
        *counts.entry(key).or_insert(0usize) += 1;
        slips.push(t.pivot_slip.unwrap_or(f64::NAN));
        landing.push(if t.outcome.upright { t.outcome.slip } else { f64::NAN });
    }
    let up = counts.get("upright").copied().unwrap_or(0);
    let worst = |v: &[f64]| v.iter().copied().filter(|x| x.is_finite()).fold(0.0, f64::max) * 1e3;
    println!(
        "{n} randomised pushes (mass ±10 %, μ ±20 %, pose estimate ±1 mm, ±2°): {up} upright ({:.1} %), {:?}; pivot slip while tipping at most {:.1} mm, crown at most {:.1} mm from the planned place; {:.1} s",
        100.0 * up as f64 / n as f64,
        counts,
        worst(&slips),
        worst(&landing),
        t0.elapsed().as_secs_f64()
    );
    // The sweep.
    let mus = [0.15, 0.25, 0.4, 0.6, 0.8];
    let forces: Vec<f64> = (4..=80).map(|k| k as f64 * 0.0125).collect();
    let mut grid = Vec::new();
    println!("\n| μ | onset G·a/z_p | slow-push window (G) | rigid-body no-slip bound (G) | paper's window (G) | measured: first upright (G) | measured: first slide (G) |");
    println!("|---|---|---|---|---|---|---|");
    for &mu in &mus {
        let s = PistonSpec { friction: mu, ..spec };
        let w = s.force_window(s.default_push_height());
        let truth = body(&s, s.mass, mu);
        let mut row = Vec::new();
        for &f in &forces {
            row.push(trial(&spec, &truth, [0.0, 0.0], 0.3, ([0.0, 0.0], 0.3), Some(f * g)));
        }
        let first = |want: char| forces.iter().zip(&row).find(|(_, o)| o.class() == want).map(|(f, _)| *f);
        let fmt = |v: Option<f64>| v.map_or("—".to_string(), |v| format!("{v:.3}"));
        println!(
            "| {mu:.2} | {:.3} | {:.3} – {:.3} | {} | {:.3} – {:.3} | {} | {} |",
            w.onset / g,
            w.lower / g,
            w.upper / g,
            w.upper_dynamic.map_or("none".to_string(), |v| format!("{:.3}", v / g)),
            w.paper_lower / g,
            w.paper_upper / g,
            fmt(first('U')),
            fmt(first('S'))
        );
        eprintln!(
            "μ {mu:.2}: outcomes by force (class, pivot slip mm): {}",
            row.iter()
                .map(|o| format!("{}{:.1}", o.class(), o.pivot_slip.unwrap_or(0.0) * 1e3))
                .collect::<Vec<_>>()
                .join(" ")
        );
        grid.push((mu, w, row));
    }
    if let Some(dir) = out {
        std::fs::create_dir_all(&dir).expect("output folder");
        plot(&dir.join("push_window.png"), &forces, &grid, g);
        println!("\nwrote {}", dir.join("push_window.png").display());
    }
}

/// A small scatter plot: force (0-1 G) across, one band per friction value.
fn plot(path: &std::path::Path, forces: &[f64], grid: &[(f64, binpick_grasp::ForceWindow, Vec<Trial>)], g: f64) {
    let (w, h) = (640u32, 80 + 50 * grid.len() as u32);
    let mut img = image::RgbImage::from_pixel(w, h, image::Rgb([255, 255, 255]));
    let x_of = |f: f64| (40.0 + f * 560.0).round() as u32;
    let mut rect = |x0: u32, y0: u32, x1: u32, y1: u32, c: [u8; 3]| {
        for y in y0..y1.min(h) {
            for x in x0..x1.min(w) {
                img.put_pixel(x, y, image::Rgb(c));
            }
        }
    };
    // Axis with ticks every 0.1 G.
    rect(40, h - 40, 601, h - 39, [0, 0, 0]);
    for k in 0..=10 {
        let x = x_of(k as f64 / 10.0);
        rect(x, h - 44, x + 1, h - 34, [0, 0, 0]);
    }
    for (i, (_, win, row)) in grid.iter().enumerate() {
        let yc = 30 + 50 * i as u32;
        for (f, o) in forces.iter().zip(row) {
            let c = match o.class() {
                'U' => [40, 170, 60],
                '.' => [160, 160, 160],
                'S' => [210, 50, 40],
                _ => [50, 80, 200],
            };
            let x = x_of(*f);
            rect(x.saturating_sub(3), yc, x + 4, yc + 20, c);
        }
        for (v, c) in [
            (win.onset, [0, 0, 0]),
            (win.upper, [0, 0, 0]),
            (win.paper_lower, [240, 140, 0]),
            (win.paper_upper, [240, 140, 0]),
        ] {
            let x = x_of(v / g);
            rect(x, yc - 8, x + 2, yc + 28, c);
        }
    }
    img.save(path).expect("write the plot");
}
