//! `cargo run --release -p binpick-sim --example servo_trials -- N [SEED] [NOISE]`: runs N
//! eye-in-hand trials and prints each with a summary (worst errors, loop rate, fallbacks).
use binpick_sim::servo::{run_trial, ServoOptions};
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let n: u64 = a.get(1).and_then(|v| v.parse().ok()).unwrap_or(10);
    let s0: u64 = a.get(2).and_then(|v| v.parse().ok()).unwrap_or(0);
    let noise: f64 = a.get(3).and_then(|v| v.parse().ok()).unwrap_or(ServoOptions::default().noise);
    let o = ServoOptions { noise, ..Default::default() };
    let (mut ok, mut worst, mut hz, mut fallbacks, mut limited) = (0, [0.0f64; 3], Vec::new(), 0, 0);
    for s in s0..s0 + n {
        let r = match run_trial(s, &o) {
            Ok(r) => r,
            Err(e) => {
                eprintln!("seed {s}: {e}");
                std::process::exit(2);
            }
        };
        ok += r.success as usize;
        if r.success {
            worst[0] = worst[0].max(r.position_error);
            worst[1] = worst[1].max(r.tilt_error);
            worst[2] = worst[2].max(r.roll_error);
        }
        hz.push(r.loop_hz);
        fallbacks += r.trace.iter().filter(|t| t.2 == "approach_centroid").count();
        limited += (r.limited_steps > 0) as usize;
        println!(
            "seed {s}: {} pos {:.2} mm tilt {:.3}° roll {:.2}° contact {:.1} N{} t {:.1} s {:.0} Hz limit steps {} modes {:?}",
            if r.success { "ok" } else { "FAIL" },
            r.position_error * 1e3,
            r.tilt_error.to_degrees(),
            r.roll_error.to_degrees(),
            r.contact_force,
            r.failed_at.map_or(String::new(), |f| format!(" grasp failed at {f:?}")),
            r.time,
            r.loop_hz,
            r.limited_steps,
            r.trace.iter().map(|t| format!("{:.2}:{}", t.0, t.2)).collect::<Vec<_>>()
        );
    }
    hz.sort_by(f64::total_cmp);
    println!(
        "{ok}/{n} succeeded; worst of the successes: position {:.2} mm, tilt {:.3}°, roll {:.2}°; loop {:.0} Hz median, {:.0} Hz min; {fallbacks} fallbacks to the centroid law; {limited} trials touched a joint limit",
        worst[0] * 1e3,
        worst[1].to_degrees(),
        worst[2].to_degrees(),
        hz[hz.len() / 2],
        hz[0]
    );
}
