#!/usr/bin/env python3
"""binpick locate beside Open3D's FPFH + RANSAC + ICP and OpenCV's PPF surface matching on the
same simulated bins.

Dev-only (Open3D is never a runtime dependency). For each scene folder written by
`binpick sim bin --part gear --count N --scenes M --out DIR`, both find the top pose of the part
in `cloud.ply` with the bin removed (`bin.toml`), and the script scores it against
`truth.json` by ADD-S < 0.1 x diameter (BOP's criterion for symmetric parts):

    python3 scripts/compare_locate_open3d.py DIR [--binpick target/release/binpick]
    python3 scripts/compare_locate_open3d.py DIR --make samples/corpus/duck.stl --mesh-unit 0.001 --heaps 5

`--make` first writes `--heaps` piles of `--count` parts (`sim bin --pile`, seeds 100...) in the
bin and camera height that `locate_eval`'s `PILE=1` gives the part (8 diameters long and at
least 30 cm, walls 3 diameters within 10-25 cm, the camera at least 0.7 m above the floor).

Open3D's pipeline is its documented global registration: voxel down-sampling to binpick's
sample spacing, normals, FPFH features (radius 5 voxels), RANSAC on feature matches (3-point,
edge-length and distance checkers, 100k iterations, confidence 0.999) and point-to-plane ICP.
binpick runs `locate --max 1` on the depth image (the organised scan it is meant for) and, as a
second row, on the same cloud.ply Open3D gets. OpenCV's surface matching
(`cv2.ppf_match_3d`, Drost et al.'s point pair features: the model trained once with sampling
step 0.04 of its diameter, the bin-free scan with normals matched with every 5th point as a
reference, the best-voted pose refined by the same point-to-plane ICP) runs on the same bin-free points (`--no-ppf`
to skip it). Times for the peers are the pose search only (models trained outside the timing);
binpick's is the whole process (`locate` reading the cached `.bpm`).
"""
import argparse
import json
import pathlib
import subprocess
import sys
import time

import numpy as np
import open3d as o3d


def load_truth(scene):
    t = json.loads((scene / "truth.json").read_text())
    return [np.array(i["pose"]) for i in t["instances"]], np.array(t["t_cam_bin"]), t["bin"]


def bin_mask(points, t_cam_bin, b, margin=0.004):
    """True for points that are bin or outside it (binpick's CalibratedBin::background)."""
    t_bin_cam = np.linalg.inv(t_cam_bin)
    q = points @ t_bin_cam[:3, :3].T + t_bin_cam[:3, 3]
    grow = np.maximum(q[:, 2], 0.0) * np.tan(b["wall_slope"])
    return (q[:, 2] < margin) | (np.abs(q[:, 0]) > b["length"] / 2 + grow - margin) | (
        np.abs(q[:, 1]) > b["width"] / 2 + grow - margin)


def add_s(model_pts, tree, est, truth):
    rel = np.linalg.inv(truth) @ est
    q = model_pts @ rel[:3, :3].T + rel[:3, 3]
    d = [np.sqrt(tree.search_knn_vector_3d(p, 1)[2][0]) for p in q]
    return float(np.mean(d))


def correct(model_pts, tree, diameter, est, truths):
    c = est[:3, 3]
    near = [t for t in truths if np.linalg.norm(t[:3, 3] - c) < diameter]
    return any(add_s(model_pts, tree, est, t) < 0.1 * diameter for t in near)


def open3d_pose(model_pcd, model_fpfh, scan_pcd, voxel):
    t0 = time.perf_counter()
    scan_fpfh = o3d.pipelines.registration.compute_fpfh_feature(
        scan_pcd, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100))
    dist = 1.5 * voxel
    res = o3d.pipelines.registration.registration_ransac_based_on_feature_matching(
        model_pcd, scan_pcd, model_fpfh, scan_fpfh, False, dist,
        o3d.pipelines.registration.TransformationEstimationPointToPoint(False), 3,
        [o3d.pipelines.registration.CorrespondenceCheckerBasedOnEdgeLength(0.9),
         o3d.pipelines.registration.CorrespondenceCheckerBasedOnDistance(dist)],
        o3d.pipelines.registration.RANSACConvergenceCriteria(100000, 0.999))
    icp = o3d.pipelines.registration.registration_icp(
        model_pcd, scan_pcd, voxel, res.transformation,
        o3d.pipelines.registration.TransformationEstimationPointToPlane())
    return icp.transformation, time.perf_counter() - t0


def ppf_train(mesh, model_pcd):
    """OpenCV's PPF detector trained on the model points (normals turned outwards).

    The points are Open3D's voxel-thinned model (0.04 of the diameter): OpenCV's training
    grows faster than quadratically with its input (1,000 points 7 s, 2,000 points 62 s here).
    """
    import cv2
    mesh.compute_vertex_normals()
    mtree = o3d.geometry.KDTreeFlann(mesh)
    vn = np.asarray(mesh.vertex_normals)
    pts = np.asarray(model_pcd.points)
    nrm = np.array(model_pcd.normals)
    for i, p in enumerate(pts):
        j = mtree.search_knn_vector_3d(p, 1)[1][0]
        if np.dot(nrm[i], vn[j]) < 0:
            nrm[i] = -nrm[i]
    det = cv2.ppf_match_3d_PPF3DDetector(0.04, 0.05)
    det.trainModel(np.hstack([pts, nrm]).astype(np.float32))
    return det


def ppf_pose(det, model_pcd, scan_pcd, voxel):
    """The best-voted PPF pose, refined by the same point-to-plane ICP as Open3D's pipeline.

    OpenCV's own ppf_match_3d ICP was tried first: it turned most correct top votes into
    failures (residual 1e13) or wrong poses on these piles, so it is not used.
    """
    t0 = time.perf_counter()
    scene = np.hstack([np.asarray(scan_pcd.points), np.asarray(scan_pcd.normals)]).astype(np.float32)
    results = det.match(scene, 1.0 / 5.0, 0.05)
    if not results:
        return None, time.perf_counter() - t0
    icp = o3d.pipelines.registration.registration_icp(
        model_pcd, scan_pcd, voxel, np.array(results[0].pose, dtype=float),
        o3d.pipelines.registration.TransformationEstimationPointToPlane())
    return icp.transformation, time.perf_counter() - t0


def binpick_pose(exe, scene, model, scan_args):
    t0 = time.perf_counter()
    out = subprocess.run([exe, "locate", "--json", "--max", "1", "--model", str(model), *scan_args,
                          "--bin", str(scene / "bin.toml")], capture_output=True, text=True, check=True)
    took = time.perf_counter() - t0
    poses = json.loads(out.stdout)["poses"]
    return (np.array(poses[0]["pose"]) if poses else None), took


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir", type=pathlib.Path)
    ap.add_argument("--binpick", default="target/release/binpick")
    ap.add_argument("--no-ppf", action="store_true", help="skip OpenCV's PPF surface matching")
    ap.add_argument("--make", type=pathlib.Path, help="write piles of this mesh into DIR first")
    ap.add_argument("--mesh-unit", type=float, default=1.0)
    ap.add_argument("--heaps", type=int, default=5)
    ap.add_argument("--count", type=int, default=30)
    a = ap.parse_args()
    if a.make:
        m = o3d.io.read_triangle_mesh(str(a.make))
        v = np.asarray(m.vertices) * a.mesh_unit
        d = float(max(np.linalg.norm(v - p, axis=1).max() for p in v[:: max(1, len(v) // 400)]))
        length = max(8 * d, 0.3)
        height = min(max(3 * d, 0.1), 0.25)
        subprocess.run([a.binpick, "sim", "bin", "--part", str(a.make), "--mesh-unit", str(a.mesh_unit),
                        "--count", str(a.count), "--pile", "--scenes", str(a.heaps), "--seed", "100",
                        "--bin-size", f"{length},{length * 2 / 3},{height}",
                        "--camera-height", str(max(height + 1.1 * length, 0.7)), "--out", str(a.dir)],
                       check=True, capture_output=True)
    scenes = sorted(p for p in a.dir.iterdir() if (p / "truth.json").is_file()) or [a.dir]
    mesh = o3d.io.read_triangle_mesh(str(scenes[0] / "part.stl"))
    verts = np.asarray(mesh.vertices)
    diameter = float(max(np.linalg.norm(verts - v, axis=1).max() for v in verts[:: max(1, len(verts) // 400)]))
    voxel = 0.04 * diameter
    model_pcd = mesh.sample_points_uniformly(20000).voxel_down_sample(voxel)
    model_pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel, max_nn=30))
    model_fpfh = o3d.pipelines.registration.compute_fpfh_feature(
        model_pcd, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100))
    model_pts = np.asarray(model_pcd.points)
    tree = o3d.geometry.KDTreeFlann(model_pcd)
    bpm = scenes[0] / "part.bpm"
    subprocess.run([a.binpick, "model", "build", str(scenes[0] / "part.stl"), "-o", str(bpm)], check=True,
                   capture_output=True)
    rows = {"binpick (depth.png)": [], "binpick (cloud.ply)": [], "Open3D FPFH+RANSAC+ICP (cloud.ply)": []}
    if not a.no_ppf:
        ppf_det = ppf_train(mesh, model_pcd)
        rows["OpenCV PPF+ICP (cloud.ply)"] = []
    for scene in scenes:
        truths, t_cam_bin, b = load_truth(scene)
        est, t = binpick_pose(a.binpick, scene, bpm, ["--scan", str(scene / "depth.png"), "--camera",
                                                      str(scene / "camera.json")])
        rows["binpick (depth.png)"].append((est is not None and correct(model_pts, tree, diameter, est, truths), t))
        est, t = binpick_pose(a.binpick, scene, bpm, ["--scan", str(scene / "cloud.ply")])
        rows["binpick (cloud.ply)"].append((est is not None and correct(model_pts, tree, diameter, est, truths), t))
        pcd = o3d.io.read_point_cloud(str(scene / "cloud.ply"))
        pts = np.asarray(pcd.points)
        keep = ~bin_mask(pts, t_cam_bin, b)
        scan = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts[keep])).voxel_down_sample(voxel)
        scan.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel, max_nn=30))
        scan.orient_normals_towards_camera_location(np.zeros(3))
        est, t = open3d_pose(model_pcd, model_fpfh, scan, voxel)
        rows["Open3D FPFH+RANSAC+ICP (cloud.ply)"].append((correct(model_pts, tree, diameter, np.asarray(est), truths), t))
        if not a.no_ppf:
            est, t = ppf_pose(ppf_det, model_pcd, scan, voxel)
            rows["OpenCV PPF+ICP (cloud.ply)"].append((est is not None and correct(model_pts, tree, diameter, est, truths), t))
        print(f"{scene.name}: " + ", ".join(f"{k.split()[0]} {'ok' if v[-1][0] else 'WRONG'} {v[-1][1]*1e3:.0f} ms"
                                          for k, v in rows.items()), file=sys.stderr)
    print(f"{len(scenes)} scenes, top-1 pose correct (ADD-S < 0.1 d) and median time per scene (process wall clock):")
    for k, v in rows.items():
        ok = sum(1 for c, _ in v if c)
        print(f"  {k:40s} {ok:3d}/{len(v)} ({100 * ok / len(v):5.1f} %)  {1e3 * float(np.median([t for _, t in v])):7.0f} ms")


if __name__ == "__main__":
    main()
