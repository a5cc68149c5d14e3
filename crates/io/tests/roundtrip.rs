//! Write-then-read round trips of every format binpick-io writes.

mod common;

use binpick_core::{BrownConrady, Ellipse, Mesh, Pose, Vector3};
use binpick_io::ply::{read_ply, read_ply_cloud, write_ply, write_ply_mesh, PlyEncoding};
use binpick_io::stl::{read_stl, write_stl, StlEncoding};
use binpick_io::{depth, image, json, mesh, obj};
use common::*;

/// Same triangles up to vertex renumbering (STL merges and reorders vertices).
fn same_triangles(a: &Mesh, b: &Mesh, tol: f64) {
    assert_eq!(a.faces().len(), b.faces().len());
    for i in 0..a.faces().len() {
        let ta = a.triangle(i);
        let tb = b.triangle(i);
        for k in 0..3 {
            assert!((ta[k] - tb[k]).norm() <= tol, "face {i} corner {k}: {} vs {}", ta[k], tb[k]);
        }
    }
}

#[test]
fn ply_cloud_both_encodings() {
    let dir = tempfile::tempdir().unwrap();
    let (pts, nrm) = cloud_points(500);
    for enc in [PlyEncoding::Ascii, PlyEncoding::BinaryLittleEndian] {
        let p = dir.path().join(format!("c-{enc:?}.ply"));
        write_ply(&p, &pts, Some(&nrm), &[], enc).unwrap();
        let back = read_ply(&p).unwrap();
        assert_eq!(back.encoding, if enc == PlyEncoding::Ascii { "ascii" } else { "binary_little_endian" });
        assert_eq!(back.points.len(), 500);
        for (a, b) in pts.iter().zip(&back.points) {
            assert!((a - b).norm() < 1e-6, "{a} {b}");
        }
        for (a, b) in nrm.iter().zip(back.normals.as_ref().unwrap()) {
            assert!((a - b).norm() < 1e-6);
        }
        let cloud = read_ply_cloud(&p).unwrap();
        assert!(cloud.normals().is_some());
        // Without normals.
        write_ply(&p, &pts, None, &[], enc).unwrap();
        assert!(read_ply(&p).unwrap().normals.is_none());
    }
}

#[test]
fn ply_mesh_both_encodings() {
    let dir = tempfile::tempdir().unwrap();
    let m = skewed_box();
    for enc in [PlyEncoding::Ascii, PlyEncoding::BinaryLittleEndian] {
        let p = dir.path().join("m.ply");
        write_ply_mesh(&p, &m, enc).unwrap();
        let back = mesh::read_mesh(&p).unwrap();
        assert_eq!(back.faces(), m.faces());
        same_triangles(&m, &back, 1e-7);
    }
}

#[test]
fn ply_reads_quads_other_elements_and_big_endian() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("q.ply");
    std::fs::write(
        &p,
        "ply\nformat ascii 1.0\ncomment a quad and an edge element\nelement vertex 4\nproperty double x\nproperty double y\n\
         property double z\nproperty uchar red\nelement face 1\nproperty list uchar uint vertex_index\n\
         element edge 1\nproperty int vertex1\nproperty int vertex2\nend_header\n\
         0 0 0 255\n1 0 0 0\n1 1 0 0\n0 1 0 9\n4 0 1 2 3\n0 1\n",
    )
    .unwrap();
    let c = read_ply(&p).unwrap();
    assert_eq!(c.faces, vec![[0, 1, 2], [0, 2, 3]]);
    assert_eq!(c.points[2], binpick_core::Point3::new(1.0, 1.0, 0.0));
    // Big-endian binary, written by hand.
    let mut bytes =
        b"ply\nformat binary_big_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
element face 1\nproperty list uchar int vertex_indices\nend_header\n"
            .to_vec();
    for v in [[0.0f32, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 2.5, 1.0]] {
        for c in v {
            bytes.extend_from_slice(&c.to_be_bytes());
        }
    }
    bytes.push(3);
    for i in [0i32, 1, 2] {
        bytes.extend_from_slice(&i.to_be_bytes());
    }
    std::fs::write(&p, &bytes).unwrap();
    let c = read_ply(&p).unwrap();
    assert_eq!(c.encoding, "binary_big_endian");
    assert_eq!(c.points[2].y, 2.5);
    assert_eq!(c.faces, vec![[0, 1, 2]]);
}

#[test]
fn stl_both_encodings() {
    let dir = tempfile::tempdir().unwrap();
    let m = skewed_box();
    for enc in [StlEncoding::Ascii, StlEncoding::Binary] {
        let p = dir.path().join("m.stl");
        write_stl(&p, &m, enc).unwrap();
        let back = read_stl(&p).unwrap();
        assert_eq!(back.vertices().len(), 8, "{enc:?}: shared vertices merged");
        same_triangles(&m, &back, 1e-7);
    }
}

#[test]
fn binary_stl_whose_header_says_solid() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("solid.stl");
    write_stl(&p, &skewed_box(), StlEncoding::Binary).unwrap();
    let mut bytes = std::fs::read(&p).unwrap();
    bytes[..12].copy_from_slice(b"solid part 1");
    std::fs::write(&p, &bytes).unwrap();
    same_triangles(&skewed_box(), &read_stl(&p).unwrap(), 1e-7);
}

#[test]
fn obj_with_and_without_normals() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("m.obj");
    let m = skewed_box();
    obj::write_obj(&p, &m).unwrap();
    let back = obj::read_obj(&p).unwrap();
    // tobj renumbers vertices by first use; the triangles come back in full f64 precision.
    same_triangles(&m, &back, 0.0);
    let with_n = m.clone().with_vertex_normals(m.computed_vertex_normals()).unwrap();
    obj::write_obj(&p, &with_n).unwrap();
    let back = mesh::read_mesh(&p).unwrap();
    let (a, b) = (with_n.vertex_normals().unwrap(), back.vertex_normals().unwrap());
    for (fa, fb) in with_n.faces().iter().zip(back.faces()) {
        for k in 0..3 {
            assert!((a[fa[k] as usize] - b[fb[k] as usize]).norm() < 1e-12);
        }
    }
    // Millimetre CAD files scale to metres.
    let mm = mesh::read_mesh_scaled(&p, 0.001).unwrap();
    assert!((mm.diameter() - m.diameter() * 0.001).abs() < 1e-12);
}

#[test]
fn depth_png_and_tiff() {
    let dir = tempfile::tempdir().unwrap();
    let d = depth();
    for name in ["d.png", "d.tif"] {
        let p = dir.path().join(name);
        depth::write_depth(&p, &d, 0.001).unwrap();
        let back = depth::read_depth(&p, 0.001).unwrap();
        assert_eq!(back.width(), d.width());
        assert_eq!(back.valid_count(), d.valid_count());
        for (a, b) in d.data().iter().zip(back.data()) {
            assert!((a - b).abs() < 1e-6, "{a} {b}");
        }
    }
    // The unit matters: 0.1 mm counts hold 0.8 m as 8000.
    let p = dir.path().join("fine.png");
    depth::write_depth(&p, &d, 0.0001).unwrap();
    assert!((depth::read_depth(&p, 0.0001).unwrap().data()[0] - 0.8).abs() < 1e-6);
    // Out of range is refused, not clipped, and no file is left.
    let far = binpick_core::DepthImage::new(1, 1, vec![70.0]).unwrap();
    let q = dir.path().join("far.png");
    assert!(depth::write_depth(&q, &far, 0.001).is_err());
    assert!(!q.exists());
    // An 8-bit image is not a depth image.
    let g = dir.path().join("g.png");
    image::write_gray8(&g, &image::GrayImage::new(4, 4)).unwrap();
    let err = depth::read_depth(&g, 0.001).unwrap_err().to_string();
    assert!(err.contains("16-bit"), "{err}");
}

#[test]
fn float_tiff_depth_is_metres_and_bad_values_are_holes() {
    let dir = tempfile::tempdir().unwrap();
    let mut data = depth().data().to_vec();
    let (w, h) = (depth().width(), depth().height());
    let d = binpick_core::DepthImage::new(w, h, data.clone()).unwrap();
    let p = dir.path().join("f.tif");
    depth::write_depth_f32(&p, &d).unwrap();
    // The camera's 16-bit unit does not apply: floats are metres.
    let back = depth::read_depth(&p, 0.0001).unwrap();
    assert_eq!(back, d, "float depth reads back bit for bit");
    // A sensor's NaN and negative pixels are no return. (The core type refuses them, so the
    // file is written by hand through the tiff encoder.)
    data[0] = f32::NAN;
    data[1] = -1.0;
    data[2] = f32::INFINITY;
    let mut buf = std::io::Cursor::new(Vec::new());
    tiff::encoder::TiffEncoder::new(&mut buf)
        .unwrap()
        .write_image::<tiff::encoder::colortype::Gray32Float>(w, h, &data)
        .unwrap();
    let q = dir.path().join("nan.tif");
    std::fs::write(&q, buf.get_ref()).unwrap();
    let back = depth::read_depth(&q, 0.001).unwrap();
    assert_eq!(&back.data()[..3], &[0.0, 0.0, 0.0]);
    assert_eq!(back.data()[3], data[3]);
    assert!(depth::write_depth_f32(&dir.path().join("f.png"), &d).is_err());
}

#[test]
fn gray_and_rgb_images() {
    let dir = tempfile::tempdir().unwrap();
    let g = image::GrayImage::from_fn(31, 17, |x, y| ::image::Luma([(x * 7 + y * 3) as u8]));
    for name in ["g.png", "g.pgm"] {
        let p = dir.path().join(name);
        image::write_gray8(&p, &g).unwrap();
        assert_eq!(image::read_gray8(&p).unwrap(), g);
    }
    let p = dir.path().join("g.jpg");
    image::write_gray8(&p, &g).unwrap();
    let j = image::read_gray8(&p).unwrap();
    let err: f64 = g.iter().zip(j.iter()).map(|(a, b)| (*a as f64 - *b as f64).abs()).sum::<f64>() / g.len() as f64;
    assert!(err < 4.0, "jpeg mean abs error {err}");
    let rgb = image::RgbImage::from_fn(8, 5, |x, y| ::image::Rgb([x as u8 * 30, y as u8 * 40, 200]));
    let p = dir.path().join("c.png");
    image::write_rgb8(&p, &rgb).unwrap();
    assert_eq!(image::read_rgb8(&p).unwrap(), rgb);
}

#[test]
fn camera_poses_ellipses_json() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("camera.json");
    let cam = camera().with_distortion(Some(BrownConrady { k1: -0.1, k2: 0.02, p1: 0.001, p2: 0.0, k3: 0.0 }));
    json::write_camera(&p, &cam, Some(0.0005)).unwrap();
    let back = json::read_camera(&p).unwrap();
    assert_eq!(back.intrinsics, cam);
    assert_eq!(back.depth_unit_m, Some(0.0005));

    let p = dir.path().join("poses.json");
    let poses = vec![
        json::PoseRecord {
            pose: Pose::new(Vector3::new(0.1, 0.2, 0.9), Vector3::new(0.3, -0.2, 1.0)),
            score: 0.93,
            inliers: Some(812),
        },
        json::PoseRecord { pose: Pose::identity(), score: 0.5, inliers: None },
    ];
    json::write_poses(&p, &poses).unwrap();
    let back = json::read_poses(&p).unwrap();
    for (a, b) in poses.iter().zip(&back) {
        assert!((a.pose.to_homogeneous() - b.pose.to_homogeneous()).abs().max() < 1e-12);
        assert_eq!((a.score, a.inliers), (b.score, b.inliers));
    }
    let text = std::fs::read_to_string(&p).unwrap();
    assert!(text.contains("\"poses\"") && text.contains("\"score\""));

    let p = dir.path().join("ellipses.json");
    let el = vec![(Ellipse::new(10.0, 20.0, 8.0, 3.0, 0.4).unwrap(), 0.9)];
    json::write_ellipses(&p, &el).unwrap();
    assert_eq!(json::read_ellipses(&p).unwrap(), el);
}

#[test]
fn toml_config_with_defaults_and_errors() {
    #[derive(serde::Deserialize, serde::Serialize, Debug, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct Opts {
        radius_m: f64,
        #[serde(default)]
        count: u32,
    }
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("c.toml");
    binpick_io::config::write_toml(&p, &Opts { radius_m: 0.04, count: 3 }).unwrap();
    let o: Opts = binpick_io::config::read_toml(&p).unwrap();
    assert_eq!(o, Opts { radius_m: 0.04, count: 3 });
    std::fs::write(&p, "radius_m = 0.04\n\nradius = 2\n").unwrap();
    let err = binpick_io::config::read_toml::<Opts>(&p).unwrap_err();
    assert!(matches!(err, binpick_io::IoError::Parse { line: 3, .. }), "{err}");
}

#[test]
fn robot_stations_with_poses_or_joints() {
    use json::{RobotStation, StationPose};
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("stations.json");
    let pose = Pose::from_parts(
        nalgebra::Translation3::new(0.4, -0.1, 0.6),
        nalgebra::UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1),
    );
    let stations = vec![
        RobotStation { image: Some("view_00.png".into()), pose: StationPose::Flange(pose) },
        RobotStation { image: None, pose: StationPose::Joints(vec![0.1, -0.5, 0.7, 0.0, 0.3, -1.2]) },
    ];
    json::write_robot_stations(&p, &stations).unwrap();
    let back = json::read_robot_stations(&p).unwrap();
    assert_eq!(back.len(), 2);
    assert_eq!(back[0].image.as_deref(), Some("view_00.png"));
    let StationPose::Flange(q) = &back[0].pose else { panic!("{:?}", back[0].pose) };
    assert!((q.to_homogeneous() - pose.to_homogeneous()).abs().max() < 1e-12);
    assert_eq!(back[1], stations[1]);
    // Both, neither, non-finite joints and a non-rigid matrix are named errors.
    let eye = "[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]";
    for (text, field) in [
        (format!(r#"{{"stations":[{{"t_base_flange":{eye},"joints":[0.1]}}]}}"#), "stations[0]"),
        (r#"{"stations":[{"image":"a.png"}]}"#.to_string(), "stations[0]"),
        (r#"{"stations":[{"joints":[]}]}"#.to_string(), "stations[0].joints"),
        (
            r#"{"stations":[{"t_base_flange":[[2,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}]}"#.to_string(),
            "stations[0].t_base_flange",
        ),
    ] {
        std::fs::write(&p, &text).unwrap();
        let err = json::read_robot_stations(&p).unwrap_err().to_string();
        assert!(err.contains(field), "{text}: {err}");
    }
}
