//! binpick-calib: the calibrations a picking cell needs before its poses mean anything.
//!
//! - [`board`]: chessboards and circle grids (OpenCV's conventions for grids and point order).
//! - [`chessboard`], [`circles`]: the boards' points in photographs, to sub-pixel accuracy.
//! - [`intrinsics`]: focal lengths, principal point and Brown–Conrady distortion from views of
//!   a board (Zhang's closed form, then Levenberg–Marquardt), with circle centres' perspective
//!   bias removed.
//! - [`handeye`]: the camera on the flange (eye-in-hand) or in the base (eye-to-hand): the
//!   Tsai–Lenz, Park–Martin and Daniilidis closed forms, then a joint refinement on the
//!   reprojection error.
//!
//! Units are metres and pixels; poses are `T_a_b` (frame b in frame a), as everywhere in
//! binpick.

pub mod board;
pub mod chessboard;
pub mod circles;
pub mod error;
mod grid;
pub mod handeye;
pub mod intrinsics;
mod lm;
mod raster;

pub use board::{Board, Pattern};
pub use error::{CalibError, Result};
pub use handeye::{HandEye, Method, Mount};
pub use intrinsics::{calibrate_camera, CameraCalibration, IntrinsicsOptions, View};

use image::GrayImage;

/// Finds the board in an image: its points in board order (and the dots' ellipses for circle
/// boards).
///
/// # Errors
/// [`CalibError::PatternNotFound`] when the board is not in the image.
pub fn detect(image: &GrayImage, board: &Board) -> Result<View> {
    match board.pattern {
        Pattern::Chessboard => Ok(View { points: chessboard::detect_chessboard(image, board)?, ellipses: Vec::new() }),
        Pattern::Circles | Pattern::AsymmetricCircles => {
            let g = circles::detect_circles(image, board)?;
            Ok(View { points: g.centres, ellipses: g.ellipses })
        }
    }
}
