//! `binpick detect ellipses` and `binpick detect pistons`.

use binpick_io::draw::{self, draw_number};
use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context;
use binpick_core::{Ellipse, Real};
use binpick_io::json::EllipseJson;
use binpick_vision::pistons::{classify_pistons, PistonDetection, PistonModel, PistonOptions};
use binpick_vision::{DetectOptions, Detections, EllipseDetector, VisionError};
use image::{GrayImage, RgbImage};
use serde::Serialize;

use crate::cli::{DetectEllipsesArgs, DetectPistonsArgs};
use crate::{bad_input, emit};

fn options(a: &DetectEllipsesArgs) -> DetectOptions {
    DetectOptions {
        min_support: a.min_support,
        max_residual: a.max_residual,
        min_polarity: a.min_polarity,
        min_axis: a.min_axis,
        grouping: !a.no_grouping,
        ..DetectOptions::default()
    }
}

fn user_error(e: VisionError) -> anyhow::Error {
    match e {
        VisionError::InvalidOption { .. } | VisionError::TooLarge { .. } => bad_input(e),
        other => anyhow::Error::new(other),
    }
}

/// Runs the detector `repeat` times with one set of buffers; the run with the median time.
fn detect(image: &GrayImage, o: &DetectOptions, repeat: usize) -> anyhow::Result<Detections> {
    if !(1..=1000).contains(&repeat) {
        return Err(bad_input(anyhow::anyhow!("--repeat {repeat}: must be 1 to 1000")));
    }
    let mut detector = EllipseDetector::new(*o).map_err(user_error)?;
    let mut runs = Vec::with_capacity(repeat);
    for _ in 0..repeat {
        runs.push(detector.detect(image).map_err(user_error)?);
    }
    runs.sort_by_key(|d| d.timings.total());
    Ok(runs.swap_remove(repeat / 2))
}

fn print_timings(d: &Detections, image: &GrayImage) {
    eprintln!(
        "timings for {}x{}: {} edge pixels, {} curves ({} elliptic), {} candidates, {} ellipses",
        image.width(),
        image.height(),
        d.edge_pixels,
        d.curves,
        d.elliptic_curves,
        d.candidates,
        d.ellipses.len()
    );
    for (name, t) in d.timings.stages() {
        eprintln!("  {name:10} {:8.2} ms", t.as_secs_f64() * 1e3);
    }
    eprintln!("  {:10} {:8.2} ms", "total", d.timings.total().as_secs_f64() * 1e3);
}

/// `binpick detect ellipses`.
pub fn run_ellipses(a: &DetectEllipsesArgs) -> anyhow::Result<()> {
    let image = binpick_io::image::read_gray8(&a.image).map_err(bad_input)?;
    let found = detect(&image, &options(a), a.repeat)?;
    if a.timings {
        if a.repeat > 1 {
            eprintln!("median of {} runs with the detector's buffers kept:", a.repeat);
        }
        print_timings(&found, &image);
    }
    if let Some(out) = &a.overlay {
        let ellipses: Vec<Ellipse> = found.ellipses.iter().map(|d| d.ellipse).collect();
        write_overlay(out, &image, &ellipses)?;
    }
    let mut text = String::new();
    if a.json {
        let list: Vec<EllipseJson> = found.ellipses.iter().map(|d| EllipseJson::new(&d.ellipse, d.score)).collect();
        let _ = writeln!(text, "{}", serde_json::to_string_pretty(&list)?);
    } else {
        let _ = writeln!(text, "{}: {} ellipses", a.image.display(), found.ellipses.len());
        for (i, d) in found.ellipses.iter().enumerate() {
            let e = d.ellipse;
            let _ = writeln!(
                text,
                "{i:3}  centre ({:7.1}, {:7.1})  a {:6.1}  b {:6.1}  angle {:6.1}°  score {:.3}  support {:.2}  residual {:.2} px  polarity {:.2}",
                e.cx,
                e.cy,
                e.a,
                e.b,
                e.angle.to_degrees(),
                d.score,
                d.support,
                d.residual,
                d.polarity
            );
        }
    }
    emit(&text)
}

#[derive(Serialize)]
struct PistonJson {
    facing: &'static str,
    cx: Real,
    cy: Real,
    axis_angle: Option<Real>,
    score: Real,
    ellipse: EllipseJson,
    inner: Option<EllipseJson>,
}

impl PistonJson {
    fn new(p: &PistonDetection) -> Self {
        Self {
            facing: p.facing.as_str(),
            cx: p.center.x,
            cy: p.center.y,
            axis_angle: p.axis_angle,
            score: p.score,
            ellipse: EllipseJson::new(&p.ellipse, p.score),
            inner: p.inner.map(|e| EllipseJson::new(&e, p.score)),
        }
    }
}

/// `binpick detect pistons`.
pub fn run_pistons(a: &DetectPistonsArgs) -> anyhow::Result<()> {
    let image = binpick_io::image::read_gray8(&a.image).map_err(bad_input)?;
    let model = match (&a.camera, &a.belt.piston) {
        (Some(cam), piston) => {
            let camera = binpick_io::json::read_camera(cam).map_err(bad_input)?.intrinsics;
            // The same piston.toml as `piston plan` and `sim piston-cycle` read (its mass,
            // friction and gripper are not needed here).
            let spec = crate::piston::read_spec(piston.as_deref())?;
            let model = PistonModel {
                focal_px: (camera.fx + camera.fy) / 2.0,
                belt_distance: a.belt.belt_distance,
                piston: spec.shape,
            };
            model.validate().map_err(|e| bad_input(anyhow::anyhow!("--belt-distance: {e}")))?;
            Some(model)
        }
        (None, Some(_)) => {
            return Err(bad_input(anyhow::anyhow!(
                "--piston needs --camera (the model's image sizes come from the focal length)"
            )))
        }
        (None, None) => None,
    };
    let found = detect(&image, &DetectOptions { min_support: a.min_support, ..DetectOptions::default() }, 1)?;
    let pistons = classify_pistons(&image, &found.ellipses, &PistonOptions { model, ..Default::default() });
    if let Some(out) = &a.overlay {
        let ellipses: Vec<Ellipse> = pistons.iter().map(|p| p.ellipse).collect();
        write_overlay(out, &image, &ellipses)?;
    }
    let mut text = String::new();
    if a.json {
        let list: Vec<PistonJson> = pistons.iter().map(PistonJson::new).collect();
        let _ = writeln!(text, "{}", serde_json::to_string_pretty(&list)?);
    } else {
        let up = pistons.iter().filter(|p| p.facing.as_str() == "up").count();
        let _ = writeln!(
            text,
            "{}: {} pistons, {up} facing up, {} facing forwards ({})",
            a.image.display(),
            pistons.len(),
            pistons.len() - up,
            if model.is_some() { "sizes from the camera and piston model" } else { "two size clusters, no model" }
        );
        for (i, p) in pistons.iter().enumerate() {
            let axis = p.axis_angle.map(|t| format!("  axis {:5.1}° (mod 180°)", t.to_degrees())).unwrap_or_default();
            let _ = writeln!(
                text,
                "{i:3}  {:8} centre ({:7.1}, {:7.1})  a {:6.1}  score {:.3}{axis}",
                p.facing.as_str(),
                p.center.x,
                p.center.y,
                p.ellipse.a,
                p.score
            );
        }
    }
    emit(&text)
}

/// The image in gray with each ellipse drawn in colour and its index beside its centre.
fn write_overlay(path: &Path, image: &GrayImage, ellipses: &[Ellipse]) -> anyhow::Result<()> {
    let mut rgb: RgbImage = image::DynamicImage::ImageLuma8(image.clone()).into_rgb8();
    for (i, e) in ellipses.iter().enumerate() {
        let colour = draw::palette(i);
        draw::ellipse(&mut rgb, e, colour, true);
        // A cross at the centre and the index.
        draw::cross(&mut rgb, e.cx, e.cy, 3, colour);
        draw_number(&mut rgb, e.cx + 5.0, e.cy + 4.0, i, colour);
    }
    binpick_io::image::write_rgb8(path, &rgb).with_context(|| format!("writing the overlay {}", path.display()))
}
