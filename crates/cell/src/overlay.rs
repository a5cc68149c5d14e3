//! A capture drawn for people: the overlays of the demo's report and of the web view.

use image::{Rgb, RgbImage};

use crate::server::{CaptureRecord, CaptureView, Cell};

/// The colour of the located part ranked `rank`: the one handed out next in green, others with
/// a grasp in blue, without one in red (the overlays and the recordings alike).
pub fn rank_colour(rank: usize, has_grasp: bool) -> [u8; 3] {
    match (rank, has_grasp) {
        (0, true) => [40, 230, 40],
        (_, true) => [60, 140, 255],
        _ => [240, 60, 40],
    }
}

/// The colour of the gripper at the grasp handed out.
pub const GRIPPER_COLOUR: [u8; 3] = [255, 220, 0];

/// A bin capture: the depth image in grey, each located part's visible model points in a colour
/// (the first, the one handed out next, in green; others with a grasp in blue, without one in
/// red) with its rank, and the gripper of the first grasp in yellow. A belt capture: the image
/// with each piston's ellipse and plan. `None` when the capture's part is not the cell's.
pub fn capture_overlay(c: &CaptureRecord, cell: &Cell) -> Option<RgbImage> {
    Some(match &c.view {
        CaptureView::Belt { look, perception } => {
            crate::piston::draw_plans(&look.image, perception, &look.camera, &look.t_belt_cam)
        }
        CaptureView::Bin { scan, perception } => {
            let cam = &scan.camera;
            let mut img = binpick_io::draw::depth_picture(&scan.depth);
            let part = cell.parts().get(c.selected.0)?.bin()?;
            let gripper = &cell.grippers().get(c.selected.1)?.gripper;
            let project = |p: &binpick_core::Point3| cam.project(p).map(|q| (q.x, q.y));
            for (k, o) in perception.objects.iter().enumerate() {
                let colour = Rgb(rank_colour(k, o.grasp.is_some()));
                let m = &part.model;
                binpick_io::draw::located_part(
                    &mut img,
                    cam,
                    &o.t_cam_part,
                    m.points(),
                    m.normals(),
                    &m.centre(),
                    k,
                    colour,
                );
            }
            if let Some(g) = perception.objects.first().and_then(|o| o.grasp) {
                for (a, b) in gripper.outline(&g.pose, g.opening) {
                    if let (Some(p), Some(q)) = (project(&a), project(&b)) {
                        binpick_io::draw::line(&mut img, p, q, Rgb(GRIPPER_COLOUR));
                    }
                }
            }
            img
        }
    })
}

/// `img` as PNG, compressed fast: a viewer on the plant's network gains nothing from a smaller
/// file that took longer to make. `None` if encoding failed.
pub fn fast_png(img: &RgbImage) -> Option<Vec<u8>> {
    use image::ImageEncoder as _;
    let mut buf = Vec::new();
    image::codecs::png::PngEncoder::new_with_quality(
        &mut buf,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Sub,
    )
    .write_image(img.as_raw(), img.width(), img.height(), image::ExtendedColorType::Rgb8)
    .ok()?;
    Some(buf)
}
