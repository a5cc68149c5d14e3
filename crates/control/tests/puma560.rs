//! binpick's Puma 560 against roboticstoolbox-python's (`scripts/make_kinematics_fixture.py`).

use binpick_control::Chain;

#[test]
fn forward_kinematics_and_jacobians_match_the_toolbox_to_1e9() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/puma560.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let c = Chain::puma560();
    // The same DH table.
    for (j, l) in c.joints.iter().zip(v["links"].as_array().unwrap()) {
        let lim = l["qlim"].as_array().unwrap();
        assert!(
            (j.limits[0] - lim[0].as_f64().unwrap()).abs() < 1e-7
                && (j.limits[1] - lim[1].as_f64().unwrap()).abs() < 1e-7
        );
    }
    let cases = v["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 40);
    let (mut worst_t, mut worst_j) = (0.0f64, 0.0f64);
    for case in cases {
        let q: Vec<f64> = case["q"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        let t = c.fk(&q).unwrap().to_homogeneous();
        let j = c.jacobian(&q).unwrap();
        for r in 0..4 {
            for k in 0..4 {
                worst_t = worst_t.max((t[(r, k)] - case["pose"][r][k].as_f64().unwrap()).abs());
            }
        }
        for r in 0..6 {
            for k in 0..6 {
                worst_j = worst_j.max((j[(r, k)] - case["jacobian"][r][k].as_f64().unwrap()).abs());
            }
        }
    }
    assert!(worst_t < 1e-9, "pose differs by {worst_t:e}");
    assert!(worst_j < 1e-9, "jacobian differs by {worst_j:e}");
}

#[test]
fn inverse_kinematics_recovers_the_fixture_poses() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/puma560.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let c = Chain::puma560();
    let mut solved = 0;
    for case in v["cases"].as_array().unwrap().iter().take(20) {
        let q: Vec<f64> = case["q"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        let goal = c.fk(&q).unwrap();
        let s = c.ik(&goal, None, &Default::default()).unwrap();
        let back = c.fk(&s.q).unwrap();
        assert!((back.translation.vector - goal.translation.vector).norm() < 1e-9);
        assert!(back.rotation.angle_to(&goal.rotation) < 1e-8);
        assert!(c.within_limits(&s.q));
        solved += 1;
    }
    assert_eq!(solved, 20);
}
