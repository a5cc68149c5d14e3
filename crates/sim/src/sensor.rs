//! The depth-sensor model: what a structured-light or laser scanner makes of the ideal render.
//!
//! Applied per pixel, in row-major order with one seeded generator (so the result is
//! reproducible):
//! 1. **No return** where nothing was hit, where the surface is steeper to the viewing ray than
//!    [`DepthSensorModel::max_incidence`], and — on parts marked metallic — with probability
//!    `1 − metallic_return_rate` (specular surfaces send the projector's light away).
//! 2. **Mixed pixels** at depth edges: a pixel whose 4-neighbour lies more than `edge_jump`
//!    away gets, with probability `mixed_pixel_probability`, a depth between the two surfaces
//!    (uniformly), as a sensor whose footprint straddles the edge reports.
//! 3. **Gaussian noise** with σ = `noise_sigma_1m · z²` (triangulation sensors' error grows with
//!    the square of the distance).
//! 4. **Quantisation** to the depth unit of the 16-bit depth file.
//!
//! The intensity image is Lambertian with the light at the sensor: `albedo · cos(incidence)`,
//! plus Gaussian noise, 0 where there is no return — what laser scanners deliver beside depth.

use binpick_core::{CameraIntrinsics, DepthImage, Real};
use image::GrayImage;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

use crate::error::{Result, SimError};
use crate::render::{RenderBuffers, NO_INSTANCE};

/// Parameters of the depth sensor.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DepthSensorModel {
    /// Standard deviation of depth noise at 1 m, metres (σ grows with z²).
    pub noise_sigma_1m: Real,
    /// Largest angle between surface normal and viewing ray that still returns, radians.
    pub max_incidence: Real,
    /// Probability that a pixel at a depth edge reports a mixed depth.
    pub mixed_pixel_probability: Real,
    /// Depth difference to a neighbour that makes a pixel an edge pixel, metres.
    pub edge_jump: Real,
    /// Fraction of pixels on metallic parts that return.
    pub metallic_return_rate: Real,
    /// Quantisation step, metres (the depth file's unit); 0 disables quantisation.
    pub depth_unit_m: Real,
    /// Standard deviation of intensity noise, grey levels.
    pub intensity_noise: Real,
}

impl Default for DepthSensorModel {
    /// A structured-light sensor of the industrial kind: 0.3 mm noise at 1 m, no return beyond
    /// 75°, 0.1 mm depth unit.
    fn default() -> Self {
        Self {
            noise_sigma_1m: 0.0003,
            max_incidence: 75f64.to_radians(),
            mixed_pixel_probability: 0.5,
            edge_jump: 0.01,
            metallic_return_rate: 0.85,
            depth_unit_m: 0.0001,
            intensity_noise: 2.0,
        }
    }
}

impl DepthSensorModel {
    /// The ideal sensor: exact depths, every visible surface returns.
    pub fn ideal() -> Self {
        Self {
            noise_sigma_1m: 0.0,
            max_incidence: std::f64::consts::FRAC_PI_2,
            mixed_pixel_probability: 0.0,
            edge_jump: Real::INFINITY,
            metallic_return_rate: 1.0,
            depth_unit_m: 0.0,
            intensity_noise: 0.0,
        }
    }

    /// Checks the parameters.
    ///
    /// # Errors
    /// [`SimError::InvalidParameter`] naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        let prob = |name: &str, v: Real| {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(SimError::param(name, v, "must be in [0, 1]"))
            }
        };
        prob("mixed_pixel_probability", self.mixed_pixel_probability)?;
        prob("metallic_return_rate", self.metallic_return_rate)?;
        for (name, v) in [
            ("noise_sigma_1m", self.noise_sigma_1m),
            ("depth_unit_m", self.depth_unit_m),
            ("intensity_noise", self.intensity_noise),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SimError::param(name, v, "must be finite and >= 0"));
            }
        }
        if !(self.max_incidence > 0.0 && self.max_incidence <= std::f64::consts::FRAC_PI_2) {
            return Err(SimError::param("max_incidence", self.max_incidence, "must be in (0, π/2]"));
        }
        if !(self.edge_jump > 0.0) {
            return Err(SimError::param("edge_jump", self.edge_jump, "must be > 0"));
        }
        Ok(())
    }
}

/// What the sensor returns for a render: depth and intensity.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorFrame {
    /// Depth image, metres (0 = no return).
    pub depth: DepthImage,
    /// Intensity image.
    pub intensity: GrayImage,
}

/// Applies the sensor model to a render. `metallic(id)` and `albedo(id)` describe instance
/// `id`'s surface.
///
/// # Errors
/// [`SimError::InvalidParameter`] for a bad model.
pub fn sense(
    camera: &CameraIntrinsics,
    render: &RenderBuffers,
    model: &DepthSensorModel,
    metallic: impl Fn(u32) -> bool,
    albedo: impl Fn(u32) -> Real,
    seed: u64,
) -> Result<SensorFrame> {
    model.validate()?;
    let (w, h) = (render.width as usize, render.height as usize);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let cos_max = model.max_incidence.cos();
    let mut depth = vec![0.0f32; w * h];
    let mut intensity = GrayImage::new(render.width, render.height);
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            let id = render.instance[i];
            if id == NO_INSTANCE {
                continue;
            }
            let z = render.depth[i];
            let n = render.normal[i];
            let ray = [(u as Real - camera.cx) / camera.fx, (v as Real - camera.cy) / camera.fy, 1.0];
            let len = (ray[0] * ray[0] + ray[1] * ray[1] + 1.0).sqrt();
            let cos = -(n[0] as Real * ray[0] + n[1] as Real * ray[1] + n[2] as Real * ray[2]) / len;
            if cos < cos_max - 1e-12 {
                continue;
            }
            if metallic(id) && rng.random::<Real>() >= model.metallic_return_rate {
                continue;
            }
            let mut zs = z;
            if model.mixed_pixel_probability > 0.0 {
                let neighbours =
                    [(u > 0, i.wrapping_sub(1)), (u + 1 < w, i + 1), (v > 0, i.wrapping_sub(w)), (v + 1 < h, i + w)];
                let far = neighbours
                    .iter()
                    .filter(|(ok, _)| *ok)
                    .map(|&(_, j)| render.depth[j])
                    .filter(|zn| (zn - z).abs() > model.edge_jump && zn.is_finite())
                    .fold(None, |acc: Option<Real>, zn| {
                        Some(acc.map_or(zn, |a| if (zn - z).abs() > (a - z).abs() { zn } else { a }))
                    });
                if let Some(zn) = far {
                    if rng.random::<Real>() < model.mixed_pixel_probability {
                        zs = z + (zn - z) * rng.random::<Real>();
                    }
                }
            }
            if model.noise_sigma_1m > 0.0 {
                let g: Real = StandardNormal.sample(&mut rng);
                zs += g * model.noise_sigma_1m * zs * zs;
            }
            if model.depth_unit_m > 0.0 {
                zs = (zs / model.depth_unit_m).round() * model.depth_unit_m;
            }
            if zs > 0.0 {
                depth[i] = zs as f32;
                let mut g = albedo(id) * cos * 255.0;
                if model.intensity_noise > 0.0 {
                    let e: Real = StandardNormal.sample(&mut rng);
                    g += e * model.intensity_noise;
                }
                intensity.as_mut()[i] = g.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    Ok(SensorFrame { depth: DepthImage::new(render.width, render.height, depth)?, intensity })
}
