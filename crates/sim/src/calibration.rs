//! Calibration boards seen by a camera with known intrinsics and distortion, from a robot's
//! flange or a fixed mount, with known poses: ground truth for camera and hand-eye
//! calibration.
//!
//! Rendering: every pixel that an edge crosses averages 4x4 rays through the lens (the
//! undistortion is solved once per camera at pixel corners and interpolated; a pixel whose
//! corners see one colour is that colour), each ray meets the board's plane and takes
//! the printed reflectance there; then optics blur (Gaussian), a brightness ramp across the
//! image (uneven lighting), and Gaussian sensor noise, quantised to 8 bits.
//!
//! Stations: the camera looks at the board from a distance where it spans about 60 % of the
//! image, tilted 10–45° off the board's normal about a random azimuth, rolled ±30°, aimed at a
//! point jittered about the board's centre; a station is redrawn until every board point lies
//! inside the image with a margin. The robot's flange pose follows from the mount, and the
//! poses a robot would report carry noise (0.1 mm and 0.01° per axis by default).

use binpick_calib::{Board, Mount};
use binpick_core::{CameraIntrinsics, Point2, Pose, Real, Translation3, UnitQuaternion, Vector3};
use image::{GrayImage, ImageBuffer, Luma};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::error::{Result, SimError};

/// How the board and the image look.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardLook {
    /// Grey level of the ink.
    pub black: Real,
    /// Grey level of the paper.
    pub white: Real,
    /// Grey level of what lies behind the board.
    pub background: Real,
    /// Sensor noise, grey levels (σ).
    pub noise_sigma: Real,
    /// Optics blur, pixels (σ).
    pub blur_sigma: Real,
    /// Brightness ramp across the image: gain from `1 − shading` to `1 + shading`.
    pub shading: Real,
}

impl Default for BoardLook {
    fn default() -> Self {
        Self { black: 35.0, white: 215.0, background: 90.0, noise_sigma: 2.0, blur_sigma: 0.7, shading: 0.15 }
    }
}

/// Ideal normalised coordinates of a camera's rays at pixel corners.
#[derive(Debug, Clone)]
pub struct RayMap {
    w: usize,
    h: usize,
    /// `(w + 1) x (h + 1)` corners; `None` where the distortion cannot be inverted.
    rays: Vec<Option<Point2>>,
}

impl RayMap {
    /// Solves the undistortion at every pixel corner of the camera's image.
    pub fn new(camera: &CameraIntrinsics) -> Self {
        let (w, h) = (camera.width as usize, camera.height as usize);
        let mut rays = Vec::with_capacity((w + 1) * (h + 1));
        for y in 0..=h {
            for x in 0..=w {
                rays.push(camera.pixel_to_normalized(&Point2::new(x as Real - 0.5, y as Real - 0.5)));
            }
        }
        Self { w, h, rays }
    }

    /// The ray at pixel position `(x, y)` (bilinear between corners).
    fn at(&self, x: Real, y: Real) -> Option<Point2> {
        let (u, v) = (x + 0.5, y + 0.5);
        let (i, j) = ((u.floor() as usize).min(self.w - 1), (v.floor() as usize).min(self.h - 1));
        let (fx, fy) = (u - i as Real, v - j as Real);
        let c = |a: usize, b: usize| self.rays[b * (self.w + 1) + a];
        let (p00, p10, p01, p11) = (c(i, j)?, c(i + 1, j)?, c(i, j + 1)?, c(i + 1, j + 1)?);
        let top = p00.coords * (1.0 - fx) + p10.coords * fx;
        let bottom = p01.coords * (1.0 - fx) + p11.coords * fx;
        Some(Point2::from(top * (1.0 - fy) + bottom * fy))
    }
}

/// Renders the board at `t_cam_board` (see the module docs).
pub fn render_board(board: &Board, rays: &RayMap, t_cam_board: &Pose, look: &BoardLook, seed: u64) -> GrayImage {
    let (w, h) = (rays.w, rays.h);
    let rot = t_cam_board.rotation;
    let origin = t_cam_board.translation.vector;
    let normal = rot * Vector3::z();
    let inv = t_cam_board.inverse();
    const SS: usize = 4;
    let shade = |px: Real, py: Real| -> Real {
        let value = rays.at(px, py).and_then(|n| {
            let ray = Vector3::new(n.x, n.y, 1.0);
            let den = normal.dot(&ray);
            if den.abs() < 1e-12 {
                return None;
            }
            let lambda = normal.dot(&origin) / den;
            if !(lambda > 0.0) {
                return None;
            }
            let b = inv * binpick_core::Point3::from(ray * lambda);
            board.reflectance(b.x, b.y)
        });
        match value {
            Some(r) => look.black + (look.white - look.black) * r,
            None => look.background,
        }
    };
    // The value at every pixel corner; a pixel whose four corners agree is uniform (the
    // board's features are many pixels wide), the others average 4x4 rays.
    let mut corners = vec![0.0; (w + 1) * (h + 1)];
    for y in 0..=h {
        for x in 0..=w {
            corners[y * (w + 1) + x] = shade(x as Real - 0.5, y as Real - 0.5);
        }
    }
    let mut img: ImageBuffer<Luma<f32>, Vec<f32>> = ImageBuffer::new(w as u32, h as u32);
    for y in 0..h {
        for x in 0..w {
            let c = [
                corners[y * (w + 1) + x],
                corners[y * (w + 1) + x + 1],
                corners[(y + 1) * (w + 1) + x],
                corners[(y + 1) * (w + 1) + x + 1],
            ];
            let v = if c.iter().all(|&v| v == c[0]) {
                c[0]
            } else {
                let mut acc = 0.0;
                for sy in 0..SS {
                    for sx in 0..SS {
                        acc += shade(
                            x as Real + (sx as Real + 0.5) / SS as Real - 0.5,
                            y as Real + (sy as Real + 0.5) / SS as Real - 0.5,
                        );
                    }
                }
                acc / (SS * SS) as Real
            };
            img.put_pixel(x as u32, y as u32, Luma([v as f32]));
        }
    }
    if look.blur_sigma > 0.0 {
        img = image::imageops::blur(&img, look.blur_sigma as f32);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = GrayImage::new(w as u32, h as u32);
    for (x, y, p) in img.enumerate_pixels() {
        let gain = 1.0
            + look.shading * (2.0 * (x as Real / w as Real) - 1.0) * 0.7
            + look.shading * (2.0 * (y as Real / h as Real) - 1.0) * 0.3;
        let n: Real = StandardNormal.sample(&mut rng);
        let v = p[0] as Real * gain + look.noise_sigma * n;
        out.put_pixel(x, y, Luma([v.round().clamp(0.0, 255.0) as u8]));
    }
    out
}

/// What a calibration scene is made of.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationOptions {
    /// Number of stations (views).
    pub views: usize,
    /// Where the camera is.
    pub mount: Mount,
    /// Noise of the robot's reported flange position, metres (σ per axis).
    pub pose_noise_m: Real,
    /// Noise of the robot's reported flange orientation, degrees (σ per axis).
    pub pose_noise_deg: Real,
    /// The board's and the image's look.
    pub look: BoardLook,
    /// Seed of every random choice.
    pub seed: u64,
}

impl Default for CalibrationOptions {
    fn default() -> Self {
        Self {
            views: 15,
            mount: Mount::EyeInHand,
            pose_noise_m: 1e-4,
            pose_noise_deg: 0.01,
            look: BoardLook::default(),
            seed: 0,
        }
    }
}

/// One station of a calibration scene.
#[derive(Debug, Clone)]
pub struct CalibrationView {
    /// The camera's image of the board.
    pub image: GrayImage,
    /// The board's true pose in the camera.
    pub t_cam_board: Pose,
    /// The flange's true pose in the robot's base.
    pub t_base_flange: Pose,
    /// The flange pose the robot reports (with the pose noise).
    pub t_base_flange_reported: Pose,
}

/// A calibration scene with its ground truth.
#[derive(Debug, Clone)]
pub struct CalibrationScene {
    /// The board.
    pub board: Board,
    /// The true camera.
    pub camera: CameraIntrinsics,
    /// Where the camera is.
    pub mount: Mount,
    /// `T_flange_cam` (eye-in-hand) or `T_base_cam` (eye-to-hand).
    pub x: Pose,
    /// `T_base_board` (eye-in-hand) or `T_flange_board` (eye-to-hand).
    pub board_pose: Pose,
    /// The stations.
    pub views: Vec<CalibrationView>,
}

/// The default calibration camera: 1032x772 with moderate barrel distortion.
pub fn default_camera() -> CameraIntrinsics {
    CameraIntrinsics {
        fx: 1100.0,
        fy: 1102.0,
        cx: 521.0,
        cy: 380.0,
        width: 1032,
        height: 772,
        distortion: Some(binpick_core::BrownConrady { k1: -0.12, k2: 0.09, p1: 0.0006, p2: -0.0004, k3: 0.0 }),
    }
}

/// A pose looking from `eye` at `target` with the image's y axis near `down`, rolled by `roll`.
fn look_at(eye: Vector3, target: Vector3, down: Vector3, roll: Real) -> Pose {
    let z = (target - eye).normalize();
    let x = down.cross(&z).try_normalize(1e-9).unwrap_or_else(|| z.cross(&Vector3::x()).normalize());
    let y = z.cross(&x);
    let r = binpick_core::Rotation3::from_matrix_unchecked(binpick_core::Matrix3::from_columns(&[x, y, z]));
    let q = UnitQuaternion::from_rotation_matrix(&r) * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll);
    Pose::from_parts(Translation3::from(eye), q)
}

fn noise(rng: &mut ChaCha8Rng, sigma: Real) -> Vector3 {
    let mut g = || -> Real { StandardNormal.sample(rng) };
    Vector3::new(g(), g(), g()) * sigma
}

/// Renders a calibration scene (see the module docs).
///
/// # Errors
/// [`SimError::InvalidParameter`] for fewer than 1 view or more than 200, or a board that
/// cannot be fitted into the image at any distance tried.
pub fn calibration_scene(
    board: &Board,
    camera: &CameraIntrinsics,
    options: &CalibrationOptions,
) -> Result<CalibrationScene> {
    if options.views == 0 || options.views > 200 {
        return Err(SimError::param("views", options.views as f64, "must be 1 to 200"));
    }
    for (name, v) in [("pose_noise_m", options.pose_noise_m), ("pose_noise_deg", options.pose_noise_deg)] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(SimError::param(name, v, "must be finite and ≥ 0"));
        }
    }
    camera.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let rays = RayMap::new(camera);
    let (x0, y0, x1, y1) = board.extent();
    let centre = Vector3::new(0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.0);
    let span = (x1 - x0).max(y1 - y0);
    let distance = camera.fx * span / (0.6 * camera.width as Real);
    let object = board.object_points();
    let margin = 0.03 * camera.width as Real;
    let mut poses = Vec::new();
    let mut tries = 0;
    while poses.len() < options.views {
        tries += 1;
        if tries > 200 * options.views {
            return Err(SimError::param("board", span, "no station sees the whole board inside the image"));
        }
        let tilt = rng.random_range(10.0f64..45.0).to_radians();
        let azimuth = rng.random_range(0.0..std::f64::consts::TAU);
        let d = distance * rng.random_range(0.85..1.25);
        // The camera is on the board's printed side, −z of the board frame.
        let dir = Vector3::new(tilt.sin() * azimuth.cos(), tilt.sin() * azimuth.sin(), -tilt.cos());
        let target = centre + Vector3::new(rng.random_range(-0.1..0.1) * span, rng.random_range(-0.1..0.1) * span, 0.0);
        let roll = rng.random_range(-30.0f64..30.0).to_radians();
        let t_board_cam = look_at(centre + dir * d, target, Vector3::y(), roll);
        let t_cam_board = t_board_cam.inverse();
        let inside = object.iter().all(|o| {
            camera.project(&(t_cam_board * o)).is_some_and(|p| {
                p.x > margin
                    && p.y > margin
                    && p.x < camera.width as Real - margin
                    && p.y < camera.height as Real - margin
            })
        });
        if inside {
            poses.push(t_cam_board);
        }
    }
    let (x, board_pose) = match options.mount {
        Mount::EyeInHand => (
            Pose::from_parts(
                Translation3::new(0.004, 0.062, 0.041),
                UnitQuaternion::from_euler_angles(0.05, -0.12, 1.5),
            ),
            Pose::from_parts(
                Translation3::new(0.55, -0.05, 0.01),
                UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.4),
            ),
        ),
        Mount::EyeToHand => (
            // A camera 0.9 m above the table looking down; the board held 8 cm off the flange.
            Pose::from_parts(
                Translation3::new(0.5, 0.05, 0.9),
                UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.2),
            ),
            Pose::from_parts(Translation3::new(0.01, -0.02, 0.08), UnitQuaternion::from_euler_angles(0.0, 0.0, 0.7)),
        ),
    };
    let mut views = Vec::with_capacity(poses.len());
    for (k, t_cam_board) in poses.into_iter().enumerate() {
        let t_base_flange = match options.mount {
            Mount::EyeInHand => board_pose * t_cam_board.inverse() * x.inverse(),
            Mount::EyeToHand => x * t_cam_board * board_pose.inverse(),
        };
        let dt = noise(&mut rng, options.pose_noise_m);
        let dr = noise(&mut rng, options.pose_noise_deg.to_radians());
        let reported = Pose::from_parts(
            Translation3::from(t_base_flange.translation.vector + dt),
            UnitQuaternion::from_scaled_axis(dr) * t_base_flange.rotation,
        );
        let image = render_board(
            board,
            &rays,
            &t_cam_board,
            &options.look,
            options.seed.wrapping_mul(1000).wrapping_add(k as u64),
        );
        views.push(CalibrationView { image, t_cam_board, t_base_flange, t_base_flange_reported: reported });
    }
    Ok(CalibrationScene { board: *board, camera: *camera, mount: options.mount, x, board_pose, views })
}

#[cfg(test)]
mod tests {
    use super::*;
    use binpick_calib::Pattern;

    #[test]
    fn stations_are_consistent_and_images_show_the_board() {
        let board = Board::new(Pattern::Chessboard, 9, 6, 0.02, None).unwrap();
        let mut cam = default_camera();
        cam.width = 320;
        cam.height = 240;
        cam.fx = 340.0;
        cam.fy = 340.0;
        cam.cx = 160.0;
        cam.cy = 120.0;
        for mount in [Mount::EyeInHand, Mount::EyeToHand] {
            let opts =
                CalibrationOptions { views: 3, mount, pose_noise_m: 0.0, pose_noise_deg: 0.0, ..Default::default() };
            let s = calibration_scene(&board, &cam, &opts).unwrap();
            for v in &s.views {
                let chain = match mount {
                    Mount::EyeInHand => v.t_base_flange * s.x * v.t_cam_board,
                    Mount::EyeToHand => v.t_base_flange.inverse() * s.x * v.t_cam_board,
                };
                assert!((chain.translation.vector - s.board_pose.translation.vector).norm() < 1e-12);
                // The first corner's outer square is black, the next one white.
                let o = v.t_cam_board * binpick_core::Point3::new(-0.01, -0.01, 0.0);
                let p = cam.project(&o).unwrap();
                let w = cam.project(&(v.t_cam_board * binpick_core::Point3::new(0.01, -0.01, 0.0))).unwrap();
                let g = |p: Point2| v.image.get_pixel(p.x.round() as u32, p.y.round() as u32)[0];
                assert!(g(p) < 80 && g(w) > 150, "{} {}", g(p), g(w));
            }
        }
    }
}
