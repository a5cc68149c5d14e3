//! # binpick-vision
//!
//! binpick's 2D vision, after section 2 of the pistons paper: edge maps, one-pixel curves,
//! direct ellipse fitting and hierarchical multi-ellipse detection. Free functions over image
//! types, with an options struct per stage.
//!
//! The stages: the edge map with noise-adaptive thresholds ([`edges`]), thinning and
//! branch-free curves ([`curves`]), the direct least-squares ellipse fit ([`fit`]), the
//! seven-parameter curve descriptor with the size and direction tests ([`descriptor`]),
//! candidates, targets and the whole detector ([`detect`]), pistons facing up or forwards
//! ([`pistons`]), and scoring against ground truth ([`eval`]).
#![deny(missing_docs)]

pub mod curves;
pub mod descriptor;
pub mod detect;
pub mod edges;
pub mod error;
pub mod eval;
pub mod fit;
pub mod pistons;
pub mod puzzle;

pub use detect::{detect_ellipses, DetectOptions, Detection, Detections, EllipseDetector};
pub use error::VisionError;
pub use fit::fit_ellipse_direct;

#[cfg(test)]
mod test_util {
    use binpick_core::{Ellipse, Point2, Real};
    use image::GrayImage;

    /// Paints the pixels whose centres lie inside an ellipse.
    pub fn draw_filled(img: &mut GrayImage, e: &Ellipse, value: u8) {
        for (x, y, p) in img.enumerate_pixels_mut() {
            if e.contains(&Point2::new(x as Real, y as Real)) {
                *p = image::Luma([value]);
            }
        }
    }
}
