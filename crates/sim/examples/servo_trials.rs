//! `cargo run --release -p binpick-sim --example servo_trials -- N [SEED]`
use binpick_sim::servo::{run_trial, ServoOptions};
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let n: u64 = a.get(1).and_then(|v| v.parse().ok()).unwrap_or(10);
    let s0: u64 = a.get(2).and_then(|v| v.parse().ok()).unwrap_or(0);
    let mut ok = 0;
    for s in s0..s0 + n {
        let r = run_trial(s, &ServoOptions::default());
        ok += r.success as usize;
        println!(
            "seed {s}: {} pos {:.2} mm tilt {:.3}° roll {:.2}° t {:.1} s {:.0} Hz modes {:?}",
            if r.success { "ok" } else { "FAIL" },
            r.position_error * 1e3,
            r.tilt_error.to_degrees(),
            r.roll_error.to_degrees(),
            r.time,
            r.loop_hz,
            r.trace.iter().map(|t| format!("{:.2}:{}", t.0, t.2)).collect::<Vec<_>>()
        );
    }
    println!("{ok}/{n} succeeded");
}
