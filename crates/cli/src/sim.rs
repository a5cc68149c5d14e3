//! `binpick sim`: simulated scenes with ground truth.

use std::path::Path;

use anyhow::Context;
use binpick_sim::conveyor::{make_conveyor_scene, write_conveyor_scene, ConveyorOptions};
use binpick_sim::physics::PartCollider;
use binpick_sim::puzzle::{make_puzzle_scene, write_puzzle_scene, PuzzleOptions};
use binpick_sim::scene::{make_bin_scene, write_bin_scene, BinSceneOptions};
use binpick_sim::shapes::{gear, piston, GearParams, PistonParams};
use binpick_sim::SimError;
use indicatif::{ProgressBar, ProgressStyle};

use crate::bad_input;
use crate::cli::{SimBinArgs, SimConveyorArgs, SimPuzzleArgs, SimServoArgs};

/// The object id of the part in a BOP dataset written by `sim bin --format bop`.
pub(crate) const BOP_OBJ_ID: u32 = 1;

/// Upper bounds that keep a typo from asking for hours of work.
const MAX_COUNT: usize = 500;
const MAX_SCENES: usize = 100_000;

/// Parameter errors are the user's; file-writing errors are failures.
fn classify(e: SimError) -> anyhow::Error {
    match e {
        SimError::InvalidParameter { .. } | SimError::Mesh(_) => bad_input(e),
        other => anyhow::Error::new(other),
    }
}

pub(crate) fn progress(len: usize, prefix: &'static str) -> ProgressBar {
    progress_of(len, prefix, "scenes")
}

/// A progress bar counting `unit`s.
pub(crate) fn progress_of(len: usize, prefix: &'static str, unit: &str) -> ProgressBar {
    let bar = ProgressBar::new(len as u64);
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{{prefix}} [{{bar:30}}] {{pos}}/{{len}} {unit}, {{elapsed}} elapsed, {{eta}} left"
        ))
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.set_prefix(prefix);
    bar
}

fn check_scenes(scenes: usize) -> anyhow::Result<()> {
    if scenes == 0 || scenes > MAX_SCENES {
        return Err(bad_input(anyhow::anyhow!("--scenes {scenes}: must be in 1..={MAX_SCENES}")));
    }
    Ok(())
}

fn scene_dir(out: &Path, scenes: usize, i: usize) -> std::path::PathBuf {
    if scenes == 1 {
        out.to_path_buf()
    } else {
        out.join(format!("scene-{i:04}"))
    }
}

/// Runs `binpick sim puzzle`.
pub fn run_puzzle(a: &SimPuzzleArgs) -> anyhow::Result<()> {
    let scene = make_puzzle_scene(&PuzzleOptions::new(a.pieces, a.seed)).map_err(classify)?;
    write_puzzle_scene(&a.out, &scene).map_err(classify).with_context(|| format!("writing {}", a.out.display()))?;
    let ambiguous = scene.truth.slots.iter().filter(|s| s.matching_pieces.len() > 1).count();
    println!("wrote a puzzle table of {} pieces to {} ({ambiguous} ambiguous slots)", a.pieces, a.out.display());
    Ok(())
}

/// Runs `binpick sim conveyor`.
pub fn run_conveyor(a: &SimConveyorArgs) -> anyhow::Result<()> {
    check_scenes(a.scenes)?;
    if a.pistons == 0 || a.pistons > 100 {
        return Err(bad_input(anyhow::anyhow!("--pistons {}: must be in 1..=100", a.pistons)));
    }
    let bar = progress(a.scenes, "sim conveyor");
    let mut ellipses = 0;
    for i in 0..a.scenes {
        let mut o = ConveyorOptions::new(a.pistons, a.facing_forward, a.seed.wrapping_add(i as u64));
        o.noise_sigma = a.noise;
        o.blur_sigma = a.blur;
        o.jpeg_quality = a.jpeg;
        o.occluders = a.occluders;
        let scene = make_conveyor_scene(&o).map_err(classify)?;
        let dir = scene_dir(&a.out, a.scenes, i);
        write_conveyor_scene(&dir, &scene).map_err(classify).with_context(|| format!("writing {}", dir.display()))?;
        ellipses += scene.truth.pistons.iter().map(|p| p.ellipses.len()).sum::<usize>();
        bar.inc(1);
    }
    bar.finish_and_clear();
    println!(
        "wrote {} conveyor scene{} of {} pistons ({} facing forwards) to {}, {} ground-truth ellipses",
        a.scenes,
        if a.scenes == 1 { "" } else { "s" },
        a.pistons,
        a.facing_forward,
        a.out.display(),
        ellipses
    );
    Ok(())
}

/// Runs `binpick sim bin`.
pub fn run_bin(a: &SimBinArgs) -> anyhow::Result<()> {
    if a.count == 0 || a.count > MAX_COUNT {
        return Err(bad_input(anyhow::anyhow!("--count {}: must be in 1..={MAX_COUNT}", a.count)));
    }
    check_scenes(a.scenes)?;
    let (mesh, collider) = if a.part == "piston" {
        let p = PistonParams::default();
        (piston(&p).map_err(classify)?, p.collider())
    } else if a.part == "gear" {
        (gear(&GearParams::default()).map_err(classify)?, PartCollider::Hull)
    } else {
        let mesh = binpick_io::mesh::read_mesh_scaled(Path::new(&a.part), a.mesh_unit).map_err(bad_input)?;
        (mesh, PartCollider::Hull)
    };
    let size = mesh.diameter();
    binpick_locate::check_part_size(size).map_err(|e| bad_input(anyhow::anyhow!("{}: {e}", a.part)))?;
    let mut bin = binpick_sim::shapes::BinParams::default();
    if let Some([l, w, h]) = a.bin_size {
        (bin.length, bin.width, bin.height) = (l, w, h);
    }
    if let Some(path) = &a.bin {
        let (b, _) = binpick_io::config::read_bin(path).map_err(bad_input)?;
        (bin.length, bin.width, bin.height, bin.wall_slope) = (b.length, b.width, b.height, b.wall_slope);
        bin.wall_thickness = b.wall_thickness;
    }
    if size > bin.length.min(bin.width) {
        return Err(bad_input(anyhow::anyhow!(
            "{}: the part ({:.0} mm across) does not fit the bin's floor ({:.0} x {:.0} mm)",
            a.part,
            size * 1e3,
            bin.length * 1e3,
            bin.width * 1e3
        )));
    }
    if !(a.noise_scale.is_finite() && (0.0..=20.0).contains(&a.noise_scale)) {
        return Err(bad_input(anyhow::anyhow!("--noise-scale {}: must be in [0, 20]", a.noise_scale)));
    }
    let camera_height = a.camera_height.unwrap_or(1.1);
    if !(camera_height.is_finite() && camera_height > bin.height && camera_height <= 10.0) {
        return Err(bad_input(anyhow::anyhow!(
            "--camera-height {camera_height}: must be above the bin's walls ({} m) and at most 10 m",
            bin.height
        )));
    }
    let bop = a.format == crate::cli::SceneFormat::Bop;
    if bop {
        // The model, in millimetres, with the symmetries its surface shows.
        let model = binpick_locate::Model::build(&mesh, &binpick_locate::ModelOptions::default())
            .map_err(|e| bad_input(anyhow::anyhow!("{}: {e}", a.part)))?;
        let sym = binpick_locate::eval::Symmetries::of_part(&mesh, &model);
        let info = binpick_io::bop::model_info(&mesh, &sym.discrete, &sym.continuous);
        binpick_io::bop::write_models(&a.out.join("models"), &[(BOP_OBJ_ID, &mesh, info)])
            .map_err(anyhow::Error::new)?;
    }
    let mut targets = Vec::new();
    let bar = progress(a.scenes, "sim bin");
    let mut visible = 0.0;
    for i in 0..a.scenes {
        let mut o = BinSceneOptions::new(mesh.clone(), a.count, a.seed.wrapping_add(i as u64));
        o.metallic = a.metallic;
        o.collider = collider;
        o.pile = a.pile;
        o.bin = bin;
        o.camera_height = camera_height;
        o.sensor.noise_sigma_1m *= a.noise_scale;
        let scene = make_bin_scene(&o).map_err(classify)?;
        let unit = if o.sensor.depth_unit_m > 0.0 { o.sensor.depth_unit_m } else { 0.0001 };
        if bop {
            let split = a.out.join("test");
            let record = binpick_sim::scene::bop_record(&scene, BOP_OBJ_ID, 0).map_err(classify)?;
            let shown = record.instances.iter().filter(|(_, _, info)| info.visib_fract >= 0.1).count() as u32;
            binpick_io::bop::write_scene(&split, i as u32, &[record], unit)
                .map_err(anyhow::Error::new)
                .with_context(|| format!("writing scene {i} to {}", split.display()))?;
            if shown > 0 {
                targets.push(binpick_io::bop::Target {
                    scene_id: i as u32,
                    im_id: 0,
                    obj_id: BOP_OBJ_ID,
                    inst_count: shown,
                });
            }
        } else {
            let dir = scene_dir(&a.out, a.scenes, i);
            write_bin_scene(&dir, &scene, &mesh, unit)
                .map_err(classify)
                .with_context(|| format!("writing {}", dir.display()))?;
        }
        visible += scene.truth.instances.iter().map(|t| t.visible_fraction).sum::<f64>() / a.count as f64;
        bar.inc(1);
    }
    bar.finish_and_clear();
    if bop {
        binpick_io::json::write_json(&a.out.join("test_targets_bop19.json"), &targets).map_err(anyhow::Error::new)?;
    }
    println!(
        "wrote {} scene{} of {} parts to {} (mean visible fraction {:.2})",
        a.scenes,
        if a.scenes == 1 { "" } else { "s" },
        a.count,
        a.out.display(),
        visible / a.scenes as f64
    );
    Ok(())
}

/// Runs `binpick sim servo`.
pub fn run_servo(a: &SimServoArgs) -> anyhow::Result<()> {
    if a.trials == 0 || a.trials > 10_000 {
        return Err(bad_input(anyhow::anyhow!("--trials {}: must be in 1..=10000", a.trials)));
    }
    if !(a.noise.is_finite() && (0.0..=60.0).contains(&a.noise)) {
        return Err(bad_input(anyhow::anyhow!("--noise {}: must be in [0, 60] grey levels", a.noise)));
    }
    if !(a.frame_rate.is_finite() && (1.0..=100.0).contains(&a.frame_rate)) {
        return Err(bad_input(anyhow::anyhow!("--frame-rate {}: must be in [1, 100] frames per second", a.frame_rate)));
    }
    if !(a.blur.is_finite() && (0.0..=5.0).contains(&a.blur)) {
        return Err(bad_input(anyhow::anyhow!("--blur {}: must be in [0, 5] pixels", a.blur)));
    }
    use binpick_sim::servo::ServoScheme;
    // The scheme, its name in the report, and the switches its summary counts.
    let (scheme, name, label, switch_to, switches_are) = match a.scheme {
        crate::cli::ServoSchemeArg::FourPoint => (
            ServoScheme::FourPoint,
            "four-point",
            "four-point IBVS",
            "approach_centroid",
            "fallbacks from four points to the centroid",
        ),
        crate::cli::ServoSchemeArg::Paper => {
            (ServoScheme::Paper, "paper", "the paper's laws", "recenter", "pauses of the orientation to re-centre")
        }
    };
    let o = binpick_sim::servo::ServoOptions {
        noise: a.noise,
        frame_rate: a.frame_rate,
        blur: a.blur,
        scheme,
        ..Default::default()
    };
    let bar = progress(a.trials as usize, "sim servo");
    let mut trials = Vec::new();
    for i in 0..a.trials {
        trials.push(binpick_sim::servo::run_trial(a.seed.wrapping_add(i), &o).map_err(anyhow::Error::new)?);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let ok = trials.iter().filter(|t| t.success).count();
    let list: Vec<serde_json::Value> = trials
        .iter()
        .map(|t| {
            serde_json::json!({
                "seed": t.seed,
                "success": t.success,
                "reached": t.reached,
                "held": t.held,
                "failed_at": t.failed_at,
                "slip": t.slip,
                "contact_force": t.contact_force,
                "contact_torque": t.contact_torque,
                "position_error": t.position_error,
                "tilt_error": t.tilt_error,
                "roll_error": t.roll_error,
                "loop_hz": t.loop_hz,
                "time": t.time,
                "limited_steps": t.limited_steps,
                "within_limits": t.within_limits,
                "trace": t.trace.iter().map(|(time, from, to)| serde_json::json!({"time": time, "from": from, "to": to})).collect::<Vec<_>>(),
            })
        })
        .collect();
    let report = serde_json::json!({ "scheme": name, "trials": list, "succeeded": ok });
    let mut summary = String::new();
    for t in &trials {
        summary.push_str(&format!(
            "seed {:4}: {}  position {:.2} mm  tilt {:.3}°  roll {:.2}°  contact {:.1} N  {:.1} s simulated  {:.0} Hz\n",
            t.seed,
            match (t.success, t.reached, t.failed_at) {
                (true, ..) => "held   ".to_string(),
                (false, false, _) => "NOT REACHED".to_string(),
                (false, true, f) => format!("DROPPED at {}", f.map_or("?".into(), |f| format!("{f:?}").to_lowercase())),
            },
            t.position_error * 1e3,
            t.tilt_error.to_degrees(),
            t.roll_error.to_degrees(),
            t.contact_force,
            t.time,
            t.loop_hz
        ));
    }
    let mut hz: Vec<f64> = trials.iter().map(|t| t.loop_hz).collect();
    hz.sort_by(|x, y| x.total_cmp(y));
    let worst = |f: fn(&binpick_sim::servo::ServoTrial) -> f64| trials.iter().map(f).fold(0.0, f64::max);
    let reached = trials.iter().filter(|t| t.reached).count();
    let switches: usize = trials.iter().map(|t| t.trace.iter().filter(|s| s.2 == switch_to).count()).sum();
    let scheme_note = format!("{label}, {switches} {switches_are}");
    summary.push_str(&format!(
        "{ok}/{} parts held (servoed to the grasp, jaws closed, lifted and held in rapier; {reached} reached the grasp); worst position error {:.2} mm, tilt {:.3}°, roll {:.2}°; loop {:.0} Hz (median, rendering and vision included); {scheme_note}\n",
        trials.len(),
        worst(|t| t.position_error) * 1e3,
        worst(|t| t.tilt_error).to_degrees(),
        worst(|t| t.roll_error).to_degrees(),
        hz[hz.len() / 2]
    ));
    if let Some(dir) = &a.report {
        binpick_io::write::create_dir_all(dir).map_err(anyhow::Error::new)?;
        binpick_io::json::write_json(&dir.join("servo.json"), &report).map_err(anyhow::Error::new)?;
        binpick_io::write::write_bytes(&dir.join("summary.txt"), summary.as_bytes()).map_err(anyhow::Error::new)?;
    }
    let text = if a.json { format!("{}\n", serde_json::to_string_pretty(&report)?) } else { summary };
    crate::emit(&text)
}
