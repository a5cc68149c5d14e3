//! `binpick model build` and `binpick locate`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use binpick_core::{CameraIntrinsics, DepthImage, Real};
use binpick_io::json::PoseRecord;
use binpick_locate::{locate, LocateError, LocateOptions, Model, ModelOptions, Scan, SearchMode};
use image::{Rgb, RgbImage};

use crate::cli::{LocateArgs, LocateMode, ModelBuildArgs};
use crate::{bad_input, emit};
use binpick_io::draw::{depth_grey, depth_picture, palette, put};

fn user_error(e: LocateError) -> anyhow::Error {
    match e {
        LocateError::InvalidParameter { .. }
        | LocateError::Model(_)
        | LocateError::NonFinite { .. }
        | LocateError::Cache(_) => bad_input(e),
        other => anyhow::Error::new(other),
    }
}

fn is_cache(path: &Path) -> bool {
    path.extension().is_some_and(|e| e.eq_ignore_ascii_case("bpm"))
}

pub(crate) fn read_part(path: &Path, unit: f64) -> anyhow::Result<binpick_core::Mesh> {
    let mesh = binpick_io::mesh::read_mesh_scaled(path, unit).map_err(bad_input)?;
    binpick_locate::check_part_size(mesh.diameter())
        .map_err(|e| bad_input(anyhow::anyhow!("{}: {e}", path.display())))?;
    Ok(mesh)
}

/// `binpick model build`.
pub fn run_model_build(a: &ModelBuildArgs) -> anyhow::Result<()> {
    let mesh = read_part(&a.mesh, a.mesh_unit)?;
    let t = Instant::now();
    let options = ModelOptions { sampling: a.sampling, ..Default::default() };
    let model = Model::build(&mesh, &options).map_err(user_error).with_context(|| a.mesh.display().to_string())?;
    let took = t.elapsed();
    let out = a.out.clone().unwrap_or_else(|| a.mesh.with_extension("bpm"));
    if out == a.mesh {
        return Err(bad_input(anyhow::anyhow!("{}: the cache would overwrite the mesh; give -o", out.display())));
    }
    let bytes = model.to_bytes();
    binpick_io::write::write_bytes(&out, &bytes).with_context(|| format!("writing {}", out.display()))?;
    emit(&format!(
        "{}: {} samples {:.2} mm apart, {} dipoles, {} crease samples, {} tripoles; built in {:.0} ms; wrote {} ({:.1} MB)\n",
        a.mesh.display(),
        model.points().len(),
        model.spacing() * 1e3,
        model.pair_count(),
        model.crease_count(),
        model.tripole_count(),
        took.as_secs_f64() * 1e3,
        out.display(),
        bytes.len() as f64 / 1e6
    ))
}

/// The model from a mesh or a cache; a cache beside its mesh (same name, `.stl`/`.obj`/`.ply`)
/// is checked against the mesh.
pub(crate) fn load_model(path: &Path, unit: f64) -> anyhow::Result<Model> {
    if is_cache(path) {
        let bytes = binpick_io::write::read_all(path).map_err(bad_input)?;
        let beside = ["stl", "obj", "ply"].iter().map(|e| path.with_extension(e)).find(|p| p.is_file());
        let expected = match &beside {
            Some(m) => Some(read_part(m, unit)?.fingerprint()),
            None => None,
        };
        Model::from_bytes(&bytes, expected).map_err(|e| bad_input(anyhow::anyhow!("{}: {e}", path.display())))
    } else {
        let mesh = read_part(path, unit)?;
        Model::build(&mesh, &ModelOptions::default()).map_err(user_error).with_context(|| path.display().to_string())
    }
}

struct LoadedScan {
    scan: Scan,
    camera: Option<CameraIntrinsics>,
    depth: Option<DepthImage>,
}

/// What `binpick locate` works on, from files or from one BOP image.
struct Inputs {
    model: PathBuf,
    mesh_unit: f64,
    /// The scan's name in messages.
    scan: PathBuf,
    /// The BOP image, when the scan is one.
    bop: Option<binpick_io::bop::BopImage>,
}

fn inputs(a: &LocateArgs) -> anyhow::Result<Inputs> {
    let Some(split) = &a.bop else {
        let (Some(model), Some(scan)) = (&a.model, &a.scan) else {
            return Err(bad_input(anyhow::anyhow!(
                "give --model and --scan, or --bop with --scene, --image and --obj"
            )));
        };
        return Ok(Inputs { model: model.clone(), mesh_unit: a.mesh_unit, scan: scan.clone(), bop: None });
    };
    let (Some(scene), Some(image), Some(obj)) = (a.scene, a.image, a.obj) else {
        return Err(bad_input(anyhow::anyhow!("--bop needs --scene, --image and --obj")));
    };
    let img = binpick_io::bop::read_image(split, scene, image).map_err(bad_input)?;
    // BOP models are in millimetres; a user's own model keeps its --mesh-unit.
    let (model, unit) = match &a.model {
        Some(m) => (m.clone(), a.mesh_unit),
        None => (binpick_io::bop::model_path(&bop_models_dir(split), obj), 0.001),
    };
    Ok(Inputs { model, mesh_unit: unit, scan: img.depth_path.clone(), bop: Some(img) })
}

/// A BOP split's models folder: `DATASET/models` beside `DATASET/test`.
pub(crate) fn bop_models_dir(split: &Path) -> PathBuf {
    split.parent().map_or_else(|| PathBuf::from("models"), |d| d.join("models"))
}

fn load_scan(
    a: &LocateArgs,
    inp: &Inputs,
    scale: binpick_locate::ScanScale,
    bin: Option<&binpick_core::CalibratedBin>,
) -> anyhow::Result<LoadedScan> {
    if let Some(img) = &inp.bop {
        let scan = Scan::from_depth(&img.depth, &img.camera, bin, scale).map_err(user_error)?;
        return Ok(LoadedScan { scan, camera: Some(img.camera), depth: Some(img.depth.clone()) });
    }
    let path = &inp.scan;
    let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    let camera = match &a.camera {
        Some(c) => Some(binpick_io::json::read_camera(c).map_err(bad_input)?),
        None => None,
    };
    if ext == "ply" || ext == "pcd" {
        let cloud = if ext == "ply" {
            binpick_io::ply::read_ply_cloud(path).map_err(bad_input)?
        } else {
            binpick_io::pcd::read_pcd_cloud(path).map_err(bad_input)?
        };
        // An organised cloud on a pinhole grid is its sensor's depth image: read it as one,
        // with the camera the grid gives, for grid normals and depth edges.
        if let Some((depth, cam)) = binpick_core::depth_from_organised(&cloud, 0.05) {
            let scan = Scan::from_depth(&depth, &cam, bin, scale).map_err(user_error)?;
            return Ok(LoadedScan { scan, camera: Some(cam), depth: Some(depth) });
        }
        let scan = Scan::from_cloud(&cloud, bin, scale, 12).map_err(user_error)?;
        return Ok(LoadedScan { scan, camera: camera.map(|c| c.intrinsics), depth: None });
    }
    let Some(cam) = camera else {
        return Err(bad_input(anyhow::anyhow!(
            "{}: a depth image needs --camera camera.json (intrinsics and depth_unit_m)",
            path.display()
        )));
    };
    let depth = read_depth_scan(path, &cam, a.camera.as_deref())?;
    let scan = Scan::from_depth(&depth, &cam.intrinsics, bin, scale).map_err(user_error)?;
    Ok(LoadedScan { scan, camera: Some(cam.intrinsics), depth: Some(depth) })
}

/// A depth image in the unit its camera file gives, checked against the camera's size.
pub(crate) fn read_depth_scan(
    scan: &Path,
    cam: &binpick_io::json::CameraFile,
    camera_path: Option<&Path>,
) -> anyhow::Result<DepthImage> {
    let unit = cam.require_depth_unit(camera_path.unwrap_or(Path::new("camera.json"))).map_err(bad_input)?;
    let depth = binpick_io::depth::read_depth(scan, unit).map_err(bad_input)?;
    if depth.width() != cam.intrinsics.width || depth.height() != cam.intrinsics.height {
        return Err(bad_input(anyhow::anyhow!(
            "{}: the image is {}x{} but the camera is {}x{}",
            scan.display(),
            depth.width(),
            depth.height(),
            cam.intrinsics.width,
            cam.intrinsics.height
        )));
    }
    Ok(depth)
}

/// Sets the worker threads of every parallel stage (`--threads`; default: all cores).
pub(crate) fn set_threads(threads: Option<usize>) -> anyhow::Result<()> {
    if let Some(n) = threads {
        if !(1..=256).contains(&n) {
            return Err(bad_input(anyhow::anyhow!("--threads {n}: must be 1 to 256")));
        }
        // Only fails when a pool exists already, which it does not in this process.
        let _ = rayon::ThreadPoolBuilder::new().num_threads(n).build_global();
    }
    Ok(())
}

/// `binpick locate`.
pub fn run_locate(a: &LocateArgs) -> anyhow::Result<()> {
    let inp = inputs(a)?;
    let t0 = Instant::now();
    let model = load_model(&inp.model, inp.mesh_unit)?;
    let t_model = t0.elapsed();
    let bin = match &a.bin {
        Some(p) => {
            let bin = binpick_io::config::read_calibrated_bin(p).map_err(bad_input)?;
            Some(model.bin_for_part(&bin))
        }
        None => None,
    };
    let t1 = Instant::now();
    let mut loaded = load_scan(a, &inp, (&model).into(), bin.as_ref())?;
    if a.remove_plane {
        // Tolerance: a third of the sample spacing, at least 2 mm (sensor noise).
        let tol = (model.spacing() / 3.0).max(0.002);
        if loaded.scan.remove_dominant_plane(tol, 0.2, a.seed).is_none() {
            eprintln!("binpick: note: --remove-plane found no plane holding a fifth of the points");
        }
    } else if bin.is_none() && !a.keep_plane {
        // The floor or table the parts lie on: a plane wider than the part with nothing
        // behind it. Its faces would otherwise draw the search (a part's face laid onto it).
        loaded.scan.remove_support_planes(model.diameter(), a.seed, 6);
    }
    let t_scan = t1.elapsed();
    let mode = match a.mode {
        LocateMode::Tripole => SearchMode::Tripole,
        LocateMode::Dipole | LocateMode::Auto => SearchMode::Dipole,
    };
    let options = LocateOptions { max_parts: a.max, seed: a.seed, mode, ..Default::default() };
    let report = locate(&model, &loaded.scan, &options).map_err(user_error)?;
    if a.timings {
        let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3;
        let t = &report.timings;
        eprintln!(
            "timings: {} matching points ({} dense, {} background), {} rounds, {} hypotheses ({} scored in full), {} refinements",
            loaded.scan.points().len(),
            loaded.scan.dense_len(),
            loaded.scan.background().len(),
            report.rounds,
            report.hypotheses,
            report.full_scores,
            report.icp_runs
        );
        eprintln!("  model      {:8.1} ms", ms(t_model));
        eprintln!("  scan       {:8.1} ms", ms(t_scan));
        eprintln!("  setup      {:8.1} ms", ms(t.setup));
        eprintln!("  search     {:8.1} ms", ms(t.search));
        eprintln!("  refine     {:8.1} ms", ms(t.refine));
        if let Some(f) = t.first_pose {
            eprintln!("  first pose {:8.1} ms after the scan", ms(f));
        }
        eprintln!("  total      {:8.1} ms (scan + search)", ms(t_scan + t.total));
        eprintln!("  rejected: {:?}", report.rejected);
        let (jump, noise) = (loaded.scan.edge_jump(), loaded.scan.depth_noise());
        if jump.is_finite() {
            eprintln!(
                "  depth edges: steps over {:.2} mm (the part's wall {:.2} mm, depth noise σ {:.3} mm)",
                jump * 1e3,
                model.wall() * 1e3,
                noise * 1e3
            );
        }
    }
    if let Some(out) = &a.overlay {
        write_overlay(out, &model, &loaded, &report.poses)?;
    }
    let mut text = String::new();
    if a.json {
        let records: Vec<PoseRecord> = report
            .poses
            .iter()
            .map(|l| PoseRecord { pose: l.pose, score: l.score, inliers: Some(l.inliers) })
            .collect();
        let _ = writeln!(text, "{}", binpick_io::json::poses_to_string(&records)?);
    } else {
        let _ = writeln!(text, "{}: {} parts", inp.scan.display(), report.poses.len());
        for (i, l) in report.poses.iter().enumerate() {
            let c = l.pose * model.centre();
            let z = l.pose.rotation * binpick_core::Vector3::z();
            let _ = writeln!(
                text,
                "{i:3}  centre ({:7.1}, {:7.1}, {:7.1}) mm  z axis ({:5.2}, {:5.2}, {:5.2})  score {:.2}  inliers {}  edges {:.2}  rms {:.2} mm",
                c.x * 1e3,
                c.y * 1e3,
                c.z * 1e3,
                z.x,
                z.y,
                z.z,
                l.score,
                l.inliers,
                l.edge_support,
                l.rms * 1e3
            );
        }
    }
    emit(&text)
}

/// The depth image in gray (near bright) — or the cloud's points projected — with each
/// located part's model points drawn in its colour and numbered.
fn write_overlay(
    path: &Path,
    model: &Model,
    loaded: &LoadedScan,
    poses: &[binpick_locate::Located],
) -> anyhow::Result<()> {
    let Some(camera) = loaded.camera else {
        return Err(bad_input(anyhow::anyhow!("--overlay needs --camera to project the parts")));
    };
    let mut img = RgbImage::new(camera.width, camera.height);
    if let Some(depth) = &loaded.depth {
        img = depth_picture(depth);
    } else {
        let pts = loaded.scan.points().iter().chain(loaded.scan.background());
        let (lo, hi) = pts.clone().fold((Real::INFINITY, Real::NEG_INFINITY), |(a, b), p| (a.min(p.z), b.max(p.z)));
        for p in pts {
            if let Some(px) = camera.project(p) {
                put(&mut img, px.x, px.y, {
                    let g = depth_grey(p.z, lo, hi);
                    Rgb([g, g, g])
                });
            }
        }
    }
    for (i, l) in poses.iter().enumerate() {
        let (points, normals) = (model.points(), model.normals());
        binpick_io::draw::located_part(&mut img, &camera, &l.pose, points, normals, &model.centre(), i, palette(i));
    }
    binpick_io::image::write_rgb8(path, &img).with_context(|| format!("writing the overlay {}", path.display()))
}
