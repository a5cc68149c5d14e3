//! Settles 30 pistons for many seeds and reports how many piles came to rest and the deepest
//! overlap between two pistons' collision cylinders: the figures behind the physics targets.
//!
//! `cargo run --release -p binpick-sim --example settle_sweep -- [SEEDS] [COUNT]`

use binpick_core::{Pose, Translation3, UnitQuaternion, Vector3};
use binpick_sim::physics::{settle_in_bin, to_rapier, DropOptions};
use binpick_sim::shapes::{piston, BinParams, PistonParams};
use rapier3d_f64::parry::{query, shape::Cylinder};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let seeds: u64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(20);
    let count: usize = args.next().map(|s| s.parse()).transpose()?.unwrap_or(30);
    let params = PistonParams::default();
    let part = piston(&params)?;
    let bin = BinParams::default();
    let cyl = Cylinder::new(params.shape.height / 2.0, params.shape.radius);
    let local = Pose::from_parts(
        Translation3::new(0.0, 0.0, params.shape.height / 2.0),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
    );
    let (mut rested, mut worst_all, mut outside) = (0, 0.0f64, 0);
    for seed in 0..seeds {
        let t = std::time::Instant::now();
        let s = settle_in_bin(
            &part,
            &bin,
            &DropOptions { count, seed, collider: params.collider(), ..Default::default() },
        )?;
        let wall = t.elapsed().as_secs_f64();
        let mut worst = 0.0f64;
        for (i, p) in s.poses.iter().enumerate() {
            if !part.vertices().iter().all(|v| bin.contains(&(p * v), 0.001)) {
                outside += 1;
            }
            for q in &s.poses[i + 1..] {
                if let Ok(Some(c)) = query::contact(&to_rapier(&(p * local)), &cyl, &to_rapier(&(q * local)), &cyl, 0.0)
                {
                    worst = worst.max(-c.dist);
                }
            }
        }
        rested += s.at_rest as usize;
        worst_all = worst_all.max(worst);
        println!(
            "seed {seed:3}: at rest {:5} after {:5.2} s simulated ({wall:.2} s wall), deepest overlap {:.3} mm",
            s.at_rest,
            s.time,
            worst * 1e3
        );
    }
    println!(
        "{rested}/{seeds} piles of {count} at rest; deepest overlap {:.3} mm; {outside} parts outside the bin",
        worst_all * 1e3
    );
    Ok(())
}
