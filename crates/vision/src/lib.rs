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
//! ([`pistons`]), and scoring against ground truth ([`eval`]). Beside them: bright parts on a
//! table by Otsu's threshold and image moments ([`blob`], the servoing paper's part features)
//! and puzzle pieces by contour curvature ([`puzzle`]).
#![deny(missing_docs)]

pub mod blob;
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

/// Sorts pixel indices (least significant digit first, 11 bits a pass, as many passes as
/// `max` needs), using `tmp` as scratch: a few times faster than a comparison sort for the
/// tens of thousands of edge pixels of a frame.
pub(crate) fn sort_indices(v: &mut Vec<usize>, tmp: &mut Vec<usize>, max: usize) {
    const BITS: u32 = 11;
    if v.len() < 256 {
        v.sort_unstable();
        return;
    }
    let passes = (usize::BITS - max.leading_zeros()).div_ceil(BITS);
    tmp.clear();
    tmp.resize(v.len(), 0);
    let mut count = [0usize; 1 << BITS];
    for pass in 0..passes {
        let shift = pass * BITS;
        count.fill(0);
        for &k in v.iter() {
            count[(k >> shift) & ((1 << BITS) - 1)] += 1;
        }
        let mut start = 0;
        for c in count.iter_mut() {
            (*c, start) = (start, start + *c);
        }
        for &k in v.iter() {
            let d = (k >> shift) & ((1 << BITS) - 1);
            tmp[count[d]] = k;
            count[d] += 1;
        }
        std::mem::swap(v, tmp);
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn index_sort_sorts() {
        let mut state = 3u64;
        for (n, max) in [(10usize, 100usize), (5000, 1 << 20), (3000, 37), (20_000, (1 << 27) + 5)] {
            let mut v: Vec<usize> = (0..n)
                .map(|_| {
                    state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    (state >> 33) as usize % (max + 1)
                })
                .collect();
            let mut want = v.clone();
            want.sort_unstable();
            super::sort_indices(&mut v, &mut Vec::new(), max);
            assert_eq!(v, want, "{n} up to {max}");
        }
    }
}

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
