//! Localisation figures on simulated bins: top-1 correctness, recall of instances at least
//! half visible, precision, translation error, times.
//!
//! `cargo run --release -p binpick-locate --example locate_eval -- SCENES COUNT [SEED]`
//! (environment: `MESH` — any STL/OBJ/PLY, binpick's gear by default — with `MESH_UNIT`
//! (metres per file unit, 0.001 for the corpus in `samples/corpus`); `PILE` (parts dropped
//! from a heap, in a bin sized to the part: 8 diameters long, at least 30 cm, seen from at
//! least 0.7 m); `NOISE` (sensor noise factor); `DIPOLES`, `PER_CELL`, `MIN_INLIERS`,
//! `MIN_QUALITY`, `MAX_MISSES`, `ICP_ITERATIONS`, `RANK_TIE`, `RANK_LEVEL`, `VERBOSE`; `SEEDS=k`
//! locates each scan again with k − 1 other seeds and
//! reports how often the top pose and the found instances stay the same).

use std::time::Instant;

use binpick_core::{bin::BIN_MARGIN, pose_from_rows, Pose, Real};
use binpick_locate::eval::match_poses;
use binpick_locate::{locate, LocateOptions, Model, ModelOptions, Scan};
use binpick_sim::scene::{make_bin_scene, BinSceneOptions};
use binpick_sim::shapes::{gear, GearParams};

fn env<T: std::str::FromStr>(name: &str) -> Option<T> {
    std::env::var(name).ok().and_then(|v| v.parse().ok())
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scenes: usize = args.get(1).and_then(|v| v.parse().ok()).unwrap_or(10);
    let count: usize = args.get(2).and_then(|v| v.parse().ok()).unwrap_or(13);
    let seed0: u64 = args.get(3).and_then(|v| v.parse().ok()).unwrap_or(100);
    let verbose = std::env::var("VERBOSE").is_ok();
    let mesh = match std::env::var("MESH") {
        Ok(path) => binpick_io::mesh::read_mesh_scaled(std::path::Path::new(&path), env("MESH_UNIT").unwrap_or(1.0))
            .expect("mesh"),
        Err(_) => gear(&GearParams::default()).expect("gear"),
    };
    let t = Instant::now();
    let model = Model::build(&mesh, &ModelOptions::default()).expect("model");
    println!(
        "model: {} samples, {} pairs, {} tripoles, spacing {:.2} mm, wall {:.2} mm, built in {:.0} ms",
        model.points().len(),
        model.pair_count(),
        model.tripole_count(),
        model.spacing() * 1e3,
        model.wall() * 1e3,
        t.elapsed().as_secs_f64() * 1e3
    );
    let mut o = LocateOptions::default();
    if let Some(v) = env("DIPOLES") {
        o.dipoles = v;
    }
    if let Some(v) = env("DIPOLES_PER_PART") {
        o.dipoles_per_part = v;
    }
    if let Some(v) = env("ROUNDS") {
        o.rounds = v;
    }
    if let Some(v) = env("PER_CELL") {
        o.per_cell = v;
    }
    if let Some(v) = env("MIN_INLIERS") {
        o.min_inliers = v;
    }
    match std::env::var("MODE").as_deref() {
        Ok("tripole") => o.mode = binpick_locate::SearchMode::Tripole,
        Ok("dipole") => o.mode = binpick_locate::SearchMode::Dipole,
        _ => {}
    }
    if let Some(v) = env("ICP_ITERATIONS") {
        o.icp.iterations = v;
    }
    if let Some(v) = env("MAX_MISSES") {
        o.max_misses = v;
    }
    if let Some(v) = env("MIN_QUALITY") {
        o.min_quality = v;
    }
    if let Some(v) = env("RANK_TIE") {
        o.rank_tie = v;
    }
    if let Some(v) = env("RANK_LEVEL") {
        o.rank_level = v;
    }
    let threshold = 0.1 * model.diameter();
    let (mut top1, mut found, mut eligible, mut returned, mut wrong) = (0, 0, 0, 0, 0);
    let mut terr = Vec::new();
    let (mut err_plane, mut err_axis) = (Vec::new(), Vec::new());
    let mut flipped = 0;
    let (mut stable_top, mut found_common, mut found_any) = (0, 0, 0);
    let (mut firsts, mut totals, mut preps) = (Vec::new(), Vec::new(), Vec::new());
    for s in 0..scenes {
        let seed = seed0 + s as u64;
        let mut so = if std::env::var("PILE").is_ok() {
            BinSceneOptions::pile_for(mesh.clone(), count, seed)
        } else {
            BinSceneOptions::new(mesh.clone(), count, seed)
        };
        if let Some(k) = env::<Real>("NOISE") {
            so.sensor.noise_sigma_1m *= k;
        }
        if let Ok(v) = std::env::var("SENSOR") {
            // Experiments: `ideal`, `nomix` (no mixed pixels), `nonoise`.
            match v.as_str() {
                "ideal" => so.sensor = binpick_sim::sensor::DepthSensorModel::ideal(),
                "nomix" => so.sensor.mixed_pixel_probability = 0.0,
                "nonoise" => so.sensor.noise_sigma_1m = 0.0,
                _ => {}
            }
        }
        let scene = make_bin_scene(&so).expect("scene");
        let truth: Vec<Pose> = scene.truth.instances.iter().map(|i| pose_from_rows(&i.pose).unwrap()).collect();
        let bp = scene.truth.bin;
        let bin = model.bin_for_part(&bp.calibrated(pose_from_rows(&scene.truth.t_cam_bin).unwrap(), BIN_MARGIN));
        let t0 = Instant::now();
        let scan = Scan::from_depth(&scene.frame.depth, &scene.camera, Some(&bin), &model).expect("scan");
        let prep = t0.elapsed();
        o.seed = seed;
        let r = locate(&model, &scan, &o).expect("locate");
        let poses: Vec<Pose> = r.poses.iter().map(|l| l.pose).collect();
        let m = match_poses(&model, &poses, &truth, threshold);
        // Seed stability: the same scan located again with other seeds. The top pose is
        // stable when every seed's top pose matches the same true instance (or, for a wrong
        // pose, lies within the threshold of the first seed's).
        if let Some(k) = env::<u64>("SEEDS") {
            let top = |poses: &[Pose]| -> Option<(Option<usize>, Pose)> {
                let p = *poses.first()?;
                Some((match_poses(&model, &[p], &truth, threshold).matched[0], p))
            };
            let first = top(&poses);
            let mut same = true;
            let mut found_sets = vec![m.matched.iter().flatten().copied().collect::<std::collections::BTreeSet<_>>()];
            for j in 1..k {
                let oj = LocateOptions { seed: seed.wrapping_mul(1_000_003).wrapping_add(j), ..o };
                let rj = locate(&model, &scan, &oj).expect("locate");
                let pj: Vec<Pose> = rj.poses.iter().map(|l| l.pose).collect();
                let tj = top(&pj);
                same &= match (&first, &tj) {
                    (Some((Some(a), _)), Some((Some(b), _))) => a == b,
                    (Some((None, a)), Some((None, b))) => binpick_locate::eval::add_s(&model, a, b) < threshold,
                    (None, None) => true,
                    _ => false,
                };
                found_sets
                    .push(match_poses(&model, &pj, &truth, threshold).matched.iter().flatten().copied().collect());
            }
            let common =
                found_sets.iter().skip(1).fold(found_sets[0].clone(), |a, b| a.intersection(b).copied().collect());
            let any = found_sets.iter().fold(std::collections::BTreeSet::new(), |a, b| a.union(b).copied().collect());
            stable_top += usize::from(same);
            (found_common, found_any) = (found_common + common.len(), found_any + any.len());
        }
        if m.matched.first().is_some_and(|x| x.is_some()) {
            top1 += 1;
        }
        let mut scene_found = 0;
        let mut scene_eligible = 0;
        for (k, inst) in scene.truth.instances.iter().enumerate() {
            if inst.visible_fraction >= 0.5 {
                scene_eligible += 1;
                if m.matched.contains(&Some(k)) {
                    scene_found += 1;
                }
            }
        }
        let scene_wrong = m.matched.iter().filter(|x| x.is_none()).count();
        for (r, mk) in poses.iter().zip(&m.matched) {
            if let Some(k) = mk {
                terr.push((r.translation.vector - truth[*k].translation.vector).norm());
                // The error in the true part's frame: in the gear's plane and along its axis.
                let e = truth[*k].rotation.inverse() * (r.translation.vector - truth[*k].translation.vector);
                err_plane.push(e.xy().norm());
                // A gear turned over passes ADD-S (its faces nearly coincide): count it apart.
                let axes =
                    (truth[*k].rotation * binpick_core::Vector3::z()).dot(&(r.rotation * binpick_core::Vector3::z()));
                if axes < 0.0 {
                    flipped += 1;
                }
                if verbose && e.xy().norm() > 0.002 {
                    let axis = truth[*k].rotation * binpick_core::Vector3::z();
                    println!(
                        "   large error {:.2} mm on instance {k}: visible {:.2}, axis tilt {:.0}°, at ({:.0}, {:.0}, {:.0}) mm",
                        e.xy().norm() * 1e3,
                        scene.truth.instances[*k].visible_fraction,
                        axis.z.abs().acos().to_degrees(),
                        truth[*k].translation.x * 1e3,
                        truth[*k].translation.y * 1e3,
                        truth[*k].translation.z * 1e3
                    );
                }
                err_axis.push(e.z.abs());
            }
        }
        found += scene_found;
        eligible += scene_eligible;
        returned += poses.len();
        wrong += scene_wrong;
        let first = r.timings.first_pose.map_or(Real::NAN, |d| d.as_secs_f64() * 1e3);
        let prep_ms = prep.as_secs_f64() * 1e3;
        firsts.push(first + prep_ms);
        totals.push(r.timings.total.as_secs_f64() * 1e3 + prep_ms);
        preps.push(prep_ms);
        println!(
            "seed {seed}: {} poses, top-1 {}, found {scene_found}/{scene_eligible}, wrong {scene_wrong}, scan {} pts ({prep_ms:.0} ms), first {first:.0} ms, total {:.0} ms, {} rounds, {} hyps ({} full)",
            poses.len(),
            if m.matched.first().is_some_and(|x| x.is_some()) { "ok" } else { "WRONG" },
            scan.points().len(),
            r.timings.total.as_secs_f64() * 1e3,
            r.rounds,
            r.hypotheses,
            r.full_scores
        );
        if verbose {
            let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3;
            println!(
                "   setup {:.1} ms, search {:.1} ms, refine {:.1} ms (icp {:.1} ms in {} runs, removal {:.1} ms)",
                ms(r.timings.setup),
                ms(r.timings.search),
                ms(r.timings.refine),
                ms(r.timings.icp),
                r.icp_runs,
                ms(r.timings.removal)
            );
            println!(
                "   rejected {:?}; depth noise {:.3} mm, edge step {:.2} mm",
                r.rejected,
                scan.depth_noise() * 1e3,
                scan.edge_jump() * 1e3
            );
            for (k, inst) in scene.truth.instances.iter().enumerate() {
                if inst.visible_fraction >= 0.5 && !m.matched.contains(&Some(k)) {
                    let c = truth[k] * model.centre();
                    let ch = binpick_locate::check_pose(&model, &scan, &truth[k], &o).expect("check");
                    println!(
                        "   its true pose: contacts {} -> {} of {} visible, violations {}, edges {:.2}, accepted {}, moved {:.1} mm",
                        ch.contacts.0,
                        ch.contacts.1,
                        ch.visible,
                        ch.violations,
                        ch.edge_support,
                        ch.accepted,
                        (ch.refined.translation.vector - truth[k].translation.vector).norm() * 1e3
                    );
                    println!(
                        "   missed instance {k}: visible {:.2} ({} px) at ({:.0}, {:.0}, {:.0}) mm, axis tilt {:.0}°",
                        inst.visible_fraction,
                        inst.visible_pixels,
                        c.x * 1e3,
                        c.y * 1e3,
                        c.z * 1e3,
                        (truth[k].rotation * binpick_core::Vector3::z()).z.abs().acos().to_degrees()
                    );
                }
            }
            for (l, (mk, d)) in r.poses.iter().zip(m.matched.iter().zip(&m.add_s)) {
                if mk.is_none() {
                    // The nearest true part: how far, and turned by how much.
                    if let Some(t) = truth.iter().min_by(|a, b| {
                        let c = l.pose * model.centre();
                        ((*a * model.centre()) - c).norm().total_cmp(&((*b * model.centre()) - c).norm())
                    }) {
                        let rel = t.inverse() * l.pose;
                        println!(
                            "   wrong pose: nearest true centre {:.1} mm away, turned {:.0}° about {:?} (part frame), add-s {:.1} mm",
                            ((t * model.centre()) - (l.pose * model.centre())).norm() * 1e3,
                            rel.rotation.angle().to_degrees(),
                            rel.rotation.axis().map(|a| [a.x, a.y, a.z].map(|v| (v * 100.0).round() / 100.0)),
                            binpick_locate::eval::add_s(&model, &l.pose, t) * 1e3
                        );
                    }
                }
                println!(
                    "   inliers {} vis {} score {:.2} edges {:.2} rms {:.2} mm -> {:?} add-s {:?}",
                    l.inliers,
                    l.visible,
                    l.score,
                    l.edge_support,
                    l.rms * 1e3,
                    mk,
                    d.map(|d| (d * 1e4).round() / 10.0)
                );
            }
        }
    }
    let med = |v: &mut Vec<Real>| {
        v.sort_by(|a, b| a.total_cmp(b));
        v.get(v.len() / 2).copied().unwrap_or(Real::NAN)
    };
    println!("turned over (ADD-S correct, axis reversed): {flipped}");
    let mut sorted = err_plane.clone();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let pct = |q: Real| sorted.get(((sorted.len() as Real - 1.0) * q) as usize).copied().unwrap_or(Real::NAN) * 1e3;
    println!(
        "error in the part frame: in-plane median {:.3} p90 {:.3} max {:.3} mean {:.3} mm, along the axis mean {:.3} mm",
        pct(0.5),
        pct(0.9),
        pct(1.0),
        err_plane.iter().sum::<Real>() / err_plane.len().max(1) as Real * 1e3,
        err_axis.iter().sum::<Real>() / err_axis.len().max(1) as Real * 1e3
    );
    let mean_t = terr.iter().sum::<Real>() / terr.len().max(1) as Real;
    println!(
        "\n{scenes} scenes x {count} parts: top-1 {top1}/{scenes} ({:.1} %), found {found}/{eligible} of >=50 % visible ({:.1} %), wrong {wrong}/{returned} returned ({:.1} %)",
        100.0 * top1 as Real / scenes as Real,
        100.0 * found as Real / eligible.max(1) as Real,
        100.0 * wrong as Real / returned.max(1) as Real
    );
    println!(
        "translation error of correct poses: mean {:.3} mm, max {:.3} mm; median scan prep {:.0} ms, first pose {:.0} ms, all {:.0} ms",
        mean_t * 1e3,
        terr.iter().cloned().fold(0.0, Real::max) * 1e3,
        med(&mut preps),
        med(&mut firsts),
        med(&mut totals)
    );
    if let Some(k) = env::<u64>("SEEDS") {
        println!(
            "seed stability over {k} seeds: top pose the same in {stable_top}/{scenes} scenes; instances found by every seed {found_common}, by any {found_any}"
        );
    }
}
