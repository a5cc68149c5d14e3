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
use crate::cli::{SimBinArgs, SimConveyorArgs, SimPuzzleArgs};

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

fn progress(len: usize, prefix: &'static str) -> ProgressBar {
    let bar = ProgressBar::new(len as u64);
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} scenes, {elapsed} elapsed, {eta} left")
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
    if !(size > 1e-3 && size < 1.0) {
        return Err(bad_input(anyhow::anyhow!(
            "{}: the part is {size:.4} m across; binpick expects metres (use --mesh-unit 0.001 for millimetres)",
            a.part
        )));
    }
    let bar = progress(a.scenes, "sim bin");
    let mut visible = 0.0;
    for i in 0..a.scenes {
        let mut o = BinSceneOptions::new(mesh.clone(), a.count, a.seed.wrapping_add(i as u64));
        o.metallic = a.metallic;
        o.collider = collider;
        let scene = make_bin_scene(&o).map_err(classify)?;
        let dir = scene_dir(&a.out, a.scenes, i);
        let unit = if o.sensor.depth_unit_m > 0.0 { o.sensor.depth_unit_m } else { 0.0001 };
        write_bin_scene(&dir, &scene, &mesh, unit)
            .map_err(classify)
            .with_context(|| format!("writing {}", dir.display()))?;
        visible += scene.truth.instances.iter().map(|t| t.visible_fraction).sum::<f64>() / a.count as f64;
        bar.inc(1);
    }
    bar.finish_and_clear();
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
