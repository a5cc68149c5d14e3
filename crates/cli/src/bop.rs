//! `binpick bench bop`: every target of a BOP split located, the BOP results CSV written, and
//! recall scored against the split's ground truth with the BOP toolkit's definitions.
//!
//! Scored per object: the ground-truth instances of each target image that are at least 10 %
//! visible (BOP 2019's rule; all of them when the split has no `scene_gt_info.json`), matched
//! greedily to the estimates in order of score ([`binpick_locate::eval::matched_at`]).
//! - ADD-S recall: errors below 0.1 × diameter.
//! - AR_MSSD: the mean recall over MSSD thresholds 0.05 … 0.5 × diameter, with the model's
//!   symmetries from `models_info.json`.
//! - AR_MSPD: the mean recall over MSPD thresholds 5 … 50 px × image width / 640.
//!
//! VSD, the third BOP metric, needs the models rendered at both poses; it is not computed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use binpick_core::{Point3, Pose, Real};
use binpick_io::bop::{self, ResultRow, Target};
use binpick_locate::eval::{self, Symmetries};
use binpick_locate::{locate, LocateOptions, Model, Scan};
use serde::Serialize;

use crate::bad_input;
use crate::cli::BenchBopArgs;

/// What is known of one object: its model, eval points and symmetries.
struct Object {
    model: Model,
    vertices: Vec<Point3>,
    symmetries: Vec<Pose>,
    diameter: Real,
}

fn load_object(
    models: &Path,
    infos: &BTreeMap<u32, bop::ModelInfo>,
    obj: u32,
    info_path: &Path,
) -> anyhow::Result<Object> {
    let info = infos.get(&obj).ok_or_else(|| {
        bad_input(anyhow::anyhow!(
            "{}: no object {obj} (it lists {:?})",
            info_path.display(),
            infos.keys().collect::<Vec<_>>()
        ))
    })?;
    let path = bop::model_path(models, obj);
    let mesh = crate::locate::read_part(&path, 0.001)?;
    // A model in metres (or in a unit other than models_info's millimetres) is a mix-up.
    let ratio = mesh.diameter() * 1e3 / info.diameter;
    if !(0.9..=1.1).contains(&ratio) {
        return Err(bad_input(anyhow::anyhow!(
            "{}: the mesh is {:.1} mm across read as millimetres, but models_info.json gives {:.1} mm (a model in another unit?)",
            path.display(),
            mesh.diameter() * 1e3,
            info.diameter
        )));
    }
    let model = Model::build(&mesh, &binpick_locate::ModelOptions::default())
        .map_err(|e| bad_input(anyhow::anyhow!("{}: {e}", path.display())))?;
    // Mesh vertices give MSSD's maximum exactly (a rigid motion's largest displacement over a
    // surface is at a vertex of its hull); a welded copy drops duplicates.
    let vertices = mesh.welded(1e-6).vertices().to_vec();
    let sym = Symmetries { discrete: info.discrete_poses(), continuous: info.continuous_axes() };
    Ok(Object { model, vertices, symmetries: sym.transforms(0.01), diameter: info.diameter * 1e-3 })
}

#[derive(Debug, Default, Serialize)]
struct ObjectScore {
    obj_id: u32,
    targets: usize,
    instances: usize,
    estimates: usize,
    adds_recall: Real,
    ar_mssd: Real,
    ar_mspd: Real,
    /// The BOP average of the two (VSD not computed).
    ar_mssd_mspd: Real,
    median_time_s: Real,
}

#[derive(Debug, Serialize)]
struct Summary {
    split: PathBuf,
    results: PathBuf,
    objects: Vec<ObjectScore>,
    vsd: &'static str,
}

/// The targets: a file's, or every image with the object (or with any object when `obj` is
/// `None`), counting instances at least 10 % visible.
fn targets(a: &BenchBopArgs, dataset: &Path) -> anyhow::Result<Vec<Target>> {
    let file = a.targets.clone().or_else(|| Some(dataset.join("test_targets_bop19.json")).filter(|p| p.is_file()));
    let mut list = match file {
        Some(f) => bop::read_targets(&f).map_err(bad_input)?,
        None => {
            let mut list = Vec::new();
            for scene in bop::scene_ids(&a.split).map_err(bad_input)? {
                let dir = bop::scene_dir(&a.split, scene);
                let gt = bop::read_scene_gt(&dir.join("scene_gt.json")).map_err(bad_input)?;
                let info_path = dir.join("scene_gt_info.json");
                let info = if info_path.is_file() {
                    Some(bop::read_scene_gt_info(&info_path).map_err(bad_input)?)
                } else {
                    None
                };
                for (im, entries) in &gt {
                    let mut counts: BTreeMap<u32, u32> = BTreeMap::new();
                    for (k, e) in entries.iter().enumerate() {
                        let visib =
                            info.as_ref().and_then(|i| i.get(im)).and_then(|v| v.get(k)).map_or(1.0, |v| v.visib_fract);
                        if visib >= 0.1 {
                            *counts.entry(e.obj_id).or_default() += 1;
                        }
                    }
                    for (obj, n) in counts {
                        list.push(Target { scene_id: scene, im_id: *im, obj_id: obj, inst_count: n });
                    }
                }
            }
            list
        }
    };
    if let Some(obj) = a.obj {
        list.retain(|t| t.obj_id == obj);
    }
    if let Some(n) = a.limit {
        list.truncate(n);
    }
    if list.is_empty() {
        return Err(bad_input(anyhow::anyhow!(
            "{}: no target{}",
            a.split.display(),
            a.obj.map_or(String::new(), |o| format!(" for object {o}"))
        )));
    }
    Ok(list)
}

/// One target's estimates scored against each of its instances.
struct Scored {
    scores: Vec<Real>,
    adds: Vec<Vec<Real>>,
    mssd: Vec<Vec<Real>>,
    mspd: Vec<Vec<Real>>,
    instances: usize,
    width: u32,
}

/// Per target: the errors to score and the thresholds to score them at.
type Pick<'a> = dyn Fn(&Scored) -> (&Vec<Vec<Real>>, Vec<Real>) + 'a;

/// Runs `binpick bench bop`.
pub fn run(a: &BenchBopArgs) -> anyhow::Result<()> {
    if !a.split.is_dir() {
        return Err(bad_input(anyhow::anyhow!(
            "{}: no such folder (give a split such as DATASET/test)",
            a.split.display()
        )));
    }
    bop::scene_ids(&a.split).map_err(bad_input)?;
    let split_abs = a.split.canonicalize().unwrap_or_else(|_| a.split.clone());
    let dataset = split_abs.parent().map(Path::to_path_buf).unwrap_or_default();
    let models = a.models.clone().unwrap_or_else(|| crate::locate::bop_models_dir(&split_abs));
    let info_path = models.join("models_info.json");
    let infos = bop::read_models_info(&info_path).map_err(bad_input)?;
    let targets = targets(a, &dataset)?;
    let name = |p: &Path| p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "dataset".into());
    let out =
        a.out.clone().unwrap_or_else(|| PathBuf::from(format!("binpick_{}-{}.csv", name(&dataset), name(&split_abs))));
    let mut objects: BTreeMap<u32, Object> = BTreeMap::new();
    for t in &targets {
        if let std::collections::btree_map::Entry::Vacant(e) = objects.entry(t.obj_id) {
            e.insert(load_object(&models, &infos, t.obj_id, &info_path)?);
        }
    }
    // Per object: per target, the errors of each estimate against each scored instance.
    let mut scored: BTreeMap<u32, Vec<Scored>> = BTreeMap::new();
    let mut times: BTreeMap<u32, Vec<Real>> = BTreeMap::new();
    let mut rows = Vec::new();
    let bar = crate::sim::progress(targets.len(), "bench bop");
    let mut scene: Option<bop::Scene> = None;
    for t in &targets {
        // Targets come scene by scene: each scene's annotation files are read once.
        if scene.as_ref().map(bop::Scene::id) != Some(t.scene_id) {
            scene = Some(bop::Scene::open(&a.split, t.scene_id).map_err(bad_input)?);
        }
        let Some(sc) = &scene else { continue };
        let (s, secs) = run_target(a, sc, t, &objects[&t.obj_id], &mut rows)?;
        times.entry(t.obj_id).or_default().push(secs);
        scored.entry(t.obj_id).or_default().push(s);
        bar.inc(1);
    }
    bar.finish_and_clear();
    binpick_io::write::write_bytes(&out, bop::results_csv(&rows).as_bytes())
        .with_context(|| format!("writing {}", out.display()))?;
    let summary = Summary {
        split: a.split.clone(),
        results: out.clone(),
        objects: scored.iter().map(|(id, list)| score_object(*id, &objects[id], list, &times[id])).collect(),
        vsd: "not computed (needs rendering)",
    };
    let text = if a.json {
        format!("{}\n", serde_json::to_string_pretty(&summary)?)
    } else {
        let mut s = format!("{}: wrote {} estimates to {}\n", a.split.display(), rows.len(), out.display());
        s.push_str("obj  targets  instances  estimates  ADD-S<0.1d  AR_MSSD  AR_MSPD  median s/image\n");
        for o in &summary.objects {
            s.push_str(&format!(
                "{:3}  {:7}  {:9}  {:9}  {:10.3}  {:7.3}  {:7.3}  {:14.3}\n",
                o.obj_id, o.targets, o.instances, o.estimates, o.adds_recall, o.ar_mssd, o.ar_mspd, o.median_time_s
            ));
        }
        s.push_str("(VSD is not computed: it needs the models rendered.)\n");
        s
    };
    crate::emit(&text)
}

/// One target located (its estimates added to `rows`) and scored; with the seconds it took.
fn run_target(
    a: &BenchBopArgs,
    sc: &bop::Scene,
    t: &Target,
    obj: &Object,
    rows: &mut Vec<ResultRow>,
) -> anyhow::Result<(Scored, Real)> {
    let img = sc.image(t.im_id).map_err(bad_input)?;
    let start = Instant::now();
    let mut scan = Scan::from_depth(&img.depth, &img.camera, None, &obj.model)
        .map_err(|e| anyhow::anyhow!("scene {} image {}: {e}", t.scene_id, t.im_id))?;
    scan.remove_support_planes(obj.model.diameter(), a.seed, 6);
    let options = LocateOptions { max_parts: t.inst_count.max(1) as usize, seed: a.seed, ..Default::default() };
    let report =
        locate(&obj.model, &scan, &options).with_context(|| format!("scene {} image {}", t.scene_id, t.im_id))?;
    let secs = start.elapsed().as_secs_f64();
    for l in &report.poses {
        rows.push(ResultRow {
            scene_id: t.scene_id,
            im_id: t.im_id,
            obj_id: t.obj_id,
            score: l.score,
            pose: l.pose,
            time: secs,
        });
    }
    let truth: Vec<Pose> = img
        .instances
        .iter()
        .filter(|(id, _, visib)| *id == t.obj_id && visib.is_none_or(|v| v >= 0.1))
        .map(|(_, p, _)| *p)
        .collect();
    let errs = |f: &dyn Fn(&Pose, &Pose) -> Real| -> Vec<Vec<Real>> {
        report.poses.iter().map(|l| truth.iter().map(|g| f(&l.pose, g)).collect()).collect()
    };
    let scored = Scored {
        scores: report.poses.iter().map(|l| l.score).collect(),
        adds: errs(&|e, g| eval::add_s(&obj.model, e, g)),
        mssd: errs(&|e, g| eval::mssd(&obj.vertices, &obj.symmetries, e, g)),
        mspd: errs(&|e, g| eval::mspd(&obj.vertices, &obj.symmetries, &img.camera, e, g)),
        instances: truth.len(),
        width: img.camera.width,
    };
    Ok((scored, secs))
}

/// One object's recalls over its targets.
fn score_object(obj_id: u32, o: &Object, list: &[Scored], times: &[Real]) -> ObjectScore {
    let n: usize = list.iter().map(|s| s.instances).sum();
    let recall = |pick: &Pick<'_>| -> Real {
        // Mean over the thresholds of the share of instances matched.
        let thresholds = pick(&list[0]).1.len();
        (0..thresholds)
            .map(|k| {
                let m: usize = list
                    .iter()
                    .map(|s| {
                        let (e, th) = pick(s);
                        eval::matched_at(e, &s.scores, th[k])
                    })
                    .sum();
                m as Real / n.max(1) as Real
            })
            .sum::<Real>()
            / thresholds as Real
    };
    let adds = recall(&|s| (&s.adds, vec![0.1 * o.diameter]));
    let ar_mssd = recall(&|s| (&s.mssd, eval::mssd_thresholds(o.diameter)));
    let ar_mspd = recall(&|s| (&s.mspd, eval::mspd_thresholds(s.width)));
    let mut t = times.to_vec();
    t.sort_by(Real::total_cmp);
    ObjectScore {
        obj_id,
        targets: list.len(),
        instances: n,
        estimates: list.iter().map(|s| s.scores.len()).sum(),
        adds_recall: adds,
        ar_mssd,
        ar_mspd,
        ar_mssd_mspd: (ar_mssd + ar_mspd) / 2.0,
        median_time_s: t[t.len() / 2],
    }
}
