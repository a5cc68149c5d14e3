//! Drawing for overlays: pixels, lines, crosses, ellipses, small numbers, located parts as the
//! camera sees them, depth images as pictures. Every overlay of binpick's (the CLI's, the
//! demo's report, the web view and the recordings) draws with these.

use binpick_core::{CameraIntrinsics, DepthImage, Ellipse, Point3, Pose, Real, Vector3};
use image::{Rgb, RgbImage};

/// Colours told apart at a glance, for the k-th of several things drawn ([`palette`]).
pub const PALETTE: [Rgb<u8>; 5] =
    [Rgb([255, 40, 40]), Rgb([40, 220, 40]), Rgb([60, 140, 255]), Rgb([255, 200, 0]), Rgb([255, 0, 255])];

/// The k-th colour of [`PALETTE`], cycled.
pub fn palette(k: usize) -> Rgb<u8> {
    PALETTE[k % PALETTE.len()]
}

/// The white of labels.
pub const WHITE: Rgb<u8> = Rgb([255, 255, 255]);

/// Sets the pixel nearest (x, y), if it is inside the image.
pub fn put(img: &mut RgbImage, x: Real, y: Real, c: Rgb<u8>) {
    let (x, y) = (x.round(), y.round());
    if x >= 0.0 && y >= 0.0 && x < img.width() as Real && y < img.height() as Real {
        img.put_pixel(x as u32, y as u32, c);
    }
}

/// A straight line from `a` to `b` (pixels; at most 10,000 steps).
pub fn line(img: &mut RgbImage, a: (Real, Real), b: (Real, Real), c: Rgb<u8>) {
    if !(a.0.is_finite() && a.1.is_finite() && b.0.is_finite() && b.1.is_finite()) {
        return;
    }
    let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).clamp(1, 10_000);
    for k in 0..=n {
        let t = k as Real / n as Real;
        put(img, a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t, c);
    }
}

/// A cross centred at (x, y), its arms `arm` pixels long.
pub fn cross(img: &mut RgbImage, x: Real, y: Real, arm: u32, c: Rgb<u8>) {
    for d in -(arm as i64)..=arm as i64 {
        put(img, x + d as Real, y, c);
        put(img, x, y + d as Real, c);
    }
}

/// An ellipse's outline, two samples per pixel of its perimeter (at least 32); `bold` draws
/// it again half a pixel to the right and half a pixel down.
pub fn ellipse(img: &mut RgbImage, e: &Ellipse, c: Rgb<u8>, bold: bool) {
    let n = (e.perimeter() * 2.0).ceil().clamp(32.0, 100_000.0) as usize;
    for k in 0..n {
        let p = e.point_at(std::f64::consts::TAU * k as Real / n as Real);
        put(img, p.x, p.y, c);
        if bold {
            put(img, p.x + 0.5, p.y, c);
            put(img, p.x, p.y + 0.5, c);
        }
    }
}

/// A part at `pose` (camera frame) as the camera sees it: its surface `points` whose `normals`
/// face the camera, projected, in `c`, and `label` in white beside its `centre`.
#[allow(clippy::too_many_arguments)]
pub fn located_part(
    img: &mut RgbImage,
    camera: &CameraIntrinsics,
    pose: &Pose,
    points: &[Point3],
    normals: &[Vector3],
    centre: &Point3,
    label: usize,
    c: Rgb<u8>,
) {
    for (p, n) in points.iter().zip(normals) {
        let q = pose * p;
        if (pose.rotation * n).dot(&q.coords) < 0.0 {
            if let Some(px) = camera.project(&q) {
                put(img, px.x, px.y, c);
            }
        }
    }
    if let Some(px) = camera.project(&(pose * centre)) {
        draw_number(img, px.x + 4.0, px.y + 4.0, label, WHITE);
    }
}

/// 3x5 digits, one row per entry, bit 2 = left column.
const DIGITS: [[u8; 5]; 10] = [
    [7, 5, 5, 5, 7],
    [2, 6, 2, 2, 7],
    [7, 1, 7, 4, 7],
    [7, 1, 7, 1, 7],
    [5, 5, 7, 1, 1],
    [7, 4, 7, 1, 7],
    [7, 4, 7, 5, 7],
    [7, 1, 1, 1, 1],
    [7, 5, 7, 5, 7],
    [7, 5, 7, 1, 7],
];

/// Draws a number with the 3x5 digits at twice their size, its top left corner at (x, y).
pub fn draw_number(img: &mut RgbImage, x: Real, y: Real, n: usize, c: Rgb<u8>) {
    for (k, ch) in n.to_string().chars().enumerate() {
        let glyph = DIGITS[ch.to_digit(10).unwrap_or(0) as usize];
        let x0 = x + k as Real * 8.0;
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..3 {
                if bits & (4 >> col) != 0 {
                    for (sx, sy) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
                        put(img, x0 + col as Real * 2.0 + sx, y + row as Real * 2.0 + sy, c);
                    }
                }
            }
        }
    }
}

/// The grey of a depth between `lo` and `hi` in overlays: near is bright.
pub fn depth_grey(z: Real, lo: Real, hi: Real) -> u8 {
    (40.0 + 200.0 * (hi - z) / (hi - lo).max(1e-6)).clamp(0.0, 255.0) as u8
}

/// A depth image drawn in grey (near bright), black where there is no return.
pub fn depth_picture(depth: &DepthImage) -> RgbImage {
    let mut img = RgbImage::new(depth.width(), depth.height());
    if let Some((lo, hi)) = depth.range() {
        for v in 0..depth.height() {
            for u in 0..depth.width() {
                if let Some(z) = depth.get(u, v) {
                    let g = depth_grey(z, lo, hi);
                    img.put_pixel(u, v, Rgb([g, g, g]));
                }
            }
        }
    }
    img
}
