#!/usr/bin/env python3
"""binpick's calibration side by side with OpenCV's (dev-only; OpenCV is never a dependency).

    python -m venv /tmp/cvenv && /tmp/cvenv/bin/pip install opencv-contrib-python-headless numpy
    cargo build --release -p binpick
    /tmp/cvenv/bin/python scripts/calib_opencv_compare.py [--photos DIR] [--seeds 3]

1. Simulated boards (`binpick sim calibration`, 15 views, noise σ 2, robot noise 0.1 mm /
   0.01°) of each pattern: intrinsics against the truth from
   - binpick (`calibrate camera`),
   - OpenCV's calibrateCamera on binpick's detections (the same points: for circle grids the
     ellipse centres, which OpenCV takes as the circles' centres),
   - OpenCV's own detector (findChessboardCorners + cornerSubPix 11x11 / findCirclesGrid)
     and calibrateCamera;
   hand-eye against the truth from binpick (`calibrate hand-eye`) and OpenCV's
   calibrateHandEye with each method on the same board poses (solvePnP with OpenCV's
   intrinsics from the same detections).
2. Photographs (default: OpenCV's own left01–14 chessboards, 9x6, from Debian's opencv-doc,
   copied to crates/calib/tests/fixtures/opencv): binpick's intrinsics against OpenCV's
   calibrateCameraExtended, in units of OpenCV's reported standard deviations.
3. With `--visp DIR`: the four photographs of ViSP's printed 6x6 dot grid, the same way.
"""
import argparse
import glob
import json
import math
import os
import subprocess
import sys
import tempfile

import cv2
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "release", "binpick")

PATTERNS = [
    ("chessboard", (9, 6), 0.025, None),
    ("circles", (7, 6), 0.03, 0.009),
    ("asymmetric-circles", (4, 11), 0.02, None),
]


def run(args):
    out = subprocess.run([BIN] + args, capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(f"binpick {' '.join(args)}: {out.stderr}")
    return out.stdout


def board_points(pattern, grid, spacing):
    cols, rows = grid
    pts = []
    for j in range(rows):
        for i in range(cols):
            u = 2 * i + j % 2 if pattern == "asymmetric-circles" else i
            pts.append((u * spacing, j * spacing, 0.0))
    return np.array(pts, np.float32)


def board_args(pattern, grid, spacing, radius):
    a = ["--pattern", pattern, "--grid", f"{grid[0]}x{grid[1]}", "--spacing", str(spacing)]
    if radius:
        a += ["--radius", str(radius)]
    return a


def cam_err(fx, fy, cx, cy, t):
    return (
        max(abs(fx - t["fx"]) / t["fx"], abs(fy - t["fy"]) / t["fy"]) * 100,
        max(abs(cx - t["cx"]) / t["cx"], abs(cy - t["cy"]) / t["cy"]) * 100,
    )


def opencv_detect(path, pattern, grid):
    img = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    if pattern == "chessboard":
        ok, c = cv2.findChessboardCorners(img, grid, cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
        if ok:
            c = cv2.cornerSubPix(img, c, (11, 11), (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.001))
        return ok, c
    flags = cv2.CALIB_CB_ASYMMETRIC_GRID if pattern == "asymmetric-circles" else cv2.CALIB_CB_SYMMETRIC_GRID
    return cv2.findCirclesGrid(img, grid, flags=flags)


def pose_err(a, b):
    d = np.linalg.inv(np.array(a)) @ np.array(b)
    ang = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(d[:3, :3]) - 1) / 2))))
    return np.linalg.norm(d[:3, 3]) * 1e3, ang


def simulated(seeds):
    rows = []
    he_rows = []
    for pattern, grid, spacing, radius in PATTERNS:
        for seed in range(seeds):
            for mount in (["eye-in-hand", "eye-to-hand"] if pattern == "chessboard" else ["eye-in-hand"]):
                d = tempfile.mkdtemp(prefix="bpcal")
                ba = board_args(pattern, grid, spacing, radius)
                run(["sim", "calibration", *ba, "--mount", mount, "--seed", str(seed), "--out", d])
                truth = json.load(open(os.path.join(d, "truth.json")))
                tc = json.load(open(os.path.join(d, "camera_truth.json")))
                images = sorted(glob.glob(os.path.join(d, "view_*.png")))
                size = (tc["width"], tc["height"])
                rep = json.loads(run(["calibrate", "camera", *images, *ba, "--json"]))
                c = rep["camera"]
                b = cam_err(c["fx"], c["fy"], c["cx"], c["cy"], tc)
                obj = board_points(pattern, grid, spacing)
                found = [im for im in rep["images"] if im["found"]]
                img_pts = [np.array(im["points"], np.float32).reshape(-1, 1, 2) for im in found]
                rms_cv, K, dist, rv, tv = cv2.calibrateCamera([obj] * len(img_pts), img_pts, size, None, None)
                same = cam_err(K[0, 0], K[1, 1], K[0, 2], K[1, 2], tc)
                own_pts = []
                for p in images:
                    ok, cpts = opencv_detect(p, pattern, grid)
                    if ok:
                        own_pts.append(cpts.astype(np.float32))
                if len(own_pts) >= 3:
                    _, K2, _, _, _ = cv2.calibrateCamera([obj] * len(own_pts), own_pts, size, None, None)
                    own = cam_err(K2[0, 0], K2[1, 1], K2[0, 2], K2[1, 2], tc)
                else:
                    own = (float("nan"), float("nan"))
                if mount == "eye-in-hand" or pattern == "chessboard":
                    rows.append((pattern, mount, seed, len(found), len(own_pts), b, same, own, rep["rms_px"], rms_cv))
                if pattern != "chessboard":
                    continue
                # Hand-eye.
                xname = "t_flange_cam" if mount == "eye-in-hand" else "t_base_cam"
                he = json.loads(run(["calibrate", "hand-eye", *images, *ba, "--mode", mount, "--robot-poses", os.path.join(d, "stations.json"), "--json"]))
                res = {"binpick (refined)": pose_err(truth[xname], he[xname])}
                for m, x in he["closed_forms"].items():
                    res[f"binpick {m}"] = pose_err(truth[xname], x)
                st = json.load(open(os.path.join(d, "stations.json")))["stations"]
                by_name = {s["image"]: np.array(s["t_base_flange"]) for s in st}
                rg, tg, rt, tt = [], [], [], []
                for k, im in enumerate(found):
                    g = by_name[os.path.basename(im["image"])]
                    if mount == "eye-to-hand":
                        g = np.linalg.inv(g)
                    rg.append(g[:3, :3])
                    tg.append(g[:3, 3])
                    R, _ = cv2.Rodrigues(rv[k])
                    rt.append(R)
                    tt.append(tv[k].ravel())
                for name, m in [("TSAI", cv2.CALIB_HAND_EYE_TSAI), ("PARK", cv2.CALIB_HAND_EYE_PARK), ("HORAUD", cv2.CALIB_HAND_EYE_HORAUD),
                                ("ANDREFF", cv2.CALIB_HAND_EYE_ANDREFF), ("DANIILIDIS", cv2.CALIB_HAND_EYE_DANIILIDIS)]:
                    R, t = cv2.calibrateHandEye(rg, tg, rt, tt, method=m)
                    X = np.eye(4)
                    X[:3, :3] = R
                    X[:3, 3] = t.ravel()
                    res[f"OpenCV {name}"] = pose_err(truth[xname], X)
                he_rows.append((mount, seed, res))
    print("## Simulated boards: intrinsics (error against the truth, %; worst of x/y)\n")
    print("| pattern | mount | seed | found (binpick/OpenCV) | binpick focal / pp | OpenCV on binpick's points | OpenCV own detector | RMS px binpick / OpenCV |")
    print("|---|---|---|---|---|---|---|---|")
    for p, m, s, nb, no, b, same, own, rb, rc in rows:
        print(f"| {p} | {m} | {s} | {nb}/{no} | {b[0]:.4f} / {b[1]:.4f} | {same[0]:.4f} / {same[1]:.4f} | {own[0]:.4f} / {own[1]:.4f} | {rb:.3f} / {rc:.3f} |")
    print("\n## Simulated boards: hand-eye (error against the truth, mm / degrees)\n")
    names = list(he_rows[0][2].keys()) if he_rows else []
    print("| mount | seed | " + " | ".join(names) + " |")
    print("|---|---|" + "---|" * len(names))
    for m, s, res in he_rows:
        print(f"| {m} | {s} | " + " | ".join(f"{res[n][0]:.3f} / {res[n][1]:.4f}" for n in names) + " |")


def opencv_photo_calibration(images, grid, win):
    obj = board_points("chessboard", grid, 1.0)
    pts = []
    for p in images:
        img = cv2.imread(p, cv2.IMREAD_GRAYSCALE)
        ok, c = cv2.findChessboardCorners(img, grid, cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
        if ok:
            c = cv2.cornerSubPix(img, c, (win, win), (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.001))
        pts.append(c if ok else None)
    size = cv2.imread(images[0], 0).shape[::-1]
    found = [c for c in pts if c is not None]
    rms, K, dist, _, _, sdi, _, _ = cv2.calibrateCameraExtended([obj] * len(found), found, size, None, None)
    values = [K[0, 0], K[1, 1], K[0, 2], K[1, 2], *dist.ravel()[:5]]
    return rms, values, sdi.ravel()[:9], pts


NAMES = ["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"]


def photos(folder, write_reference):
    images = sorted(glob.glob(os.path.join(folder, "left[0-9]*.jpg")))
    grid = (9, 6)
    obj = board_points("chessboard", grid, 1.0)
    rep = json.loads(run(["calibrate", "camera", *images, "--pattern", "chessboard", "--grid", "9x6", "--spacing", "1", "--json"]))
    c = rep["camera"]
    d = c["distortion"]
    ours = [c["fx"], c["fy"], c["cx"], c["cy"], d["k1"], d["k2"], d["p1"], d["p2"], d["k3"]]
    found = [im for im in rep["images"] if im["found"]]
    bp = [np.array(im["points"], np.float32).reshape(-1, 1, 2) for im in found]
    size = cv2.imread(images[0], 0).shape[::-1]
    rms2, K2, dist2, _, _ = cv2.calibrateCamera([obj] * len(bp), bp, size, None, None)
    same = [K2[0, 0], K2[1, 1], K2[0, 2], K2[1, 2], *dist2.ravel()[:5]]
    print(f"\n## Photographs ({folder}): {len(found)}/{len(images)} boards found by binpick\n")
    print(f"binpick RMS {rep['rms_px']:.3f} px; OpenCV's calibrateCamera on binpick's corners: RMS {rms2:.3f} px, "
          + ", ".join(f"{n} {v:.5g}" for n, v in zip(NAMES, same)) + "\n")
    reference = {"source": "OpenCV 4 findChessboardCorners + cornerSubPix + calibrateCameraExtended on "
                 "crates/calib/tests/fixtures/opencv/left*.jpg", "opencv": cv2.__version__}
    for win in (11, 7):
        rms, cv, sdi, pts = opencv_photo_calibration(images, grid, win)
        print(f"### OpenCV, cornerSubPix {win}x{win}: {sum(p is not None for p in pts)} boards, RMS {rms:.3f} px\n")
        print("| parameter | OpenCV ± σ | binpick | Δ/σ |")
        print("|---|---|---|---|")
        for k, name in enumerate(NAMES):
            print(f"| {name} | {cv[k]:.5g} ± {sdi[k]:.2g} | {ours[k]:.5g} | {(ours[k] - cv[k]) / sdi[k]:+.2f} |")
        dd = np.concatenate([np.linalg.norm(np.array(im["points"]) - p.reshape(-1, 2), axis=1)
                             for im, p in zip(rep["images"], pts) if im["found"] and p is not None])
        print(f"\ncorners, binpick against OpenCV: median {np.median(dd):.3f} px, 95th percentile "
              f"{np.percentile(dd, 95):.3f} px, max {dd.max():.3f} px\n")
        reference[f"window_{win}"] = {
            "rms_px": rms, "values": dict(zip(NAMES, map(float, cv))), "std_dev": dict(zip(NAMES, map(float, sdi))),
            "corners": {os.path.basename(p): (c.reshape(-1, 2).tolist() if c is not None else None) for p, c in zip(images, pts)},
        }
    if write_reference:
        path = os.path.join(folder, "opencv_reference.json")
        with open(path, "w") as f:
            json.dump(reference, f, indent=1)
        print(f"wrote {path}")


def visp_grid(visp):
    """The four photographs of ViSP's printed 6x6 dot grid (Debian's visp-images-data, see
    scripts/visp_photos.py): binpick's intrinsics against OpenCV's findCirclesGrid +
    calibrateCameraExtended, both with k3 fixed at 0 (four views). The spacing only scales the
    board's poses."""
    folder = os.path.join(visp, "usr", "share", "visp-images-data", "ViSP-images", "calibration")
    images = sorted(glob.glob(os.path.join(folder, "grid36-0[1-4].pgm")))
    if len(images) != 4:
        sys.exit(f"{folder}: the four grid36 photographs not found")
    grid, spacing = (6, 6), 0.03
    rep = json.loads(run(["calibrate", "camera", *images, *board_args("circles", grid, spacing, None),
                          "--fix-k3", "--json"]))
    c, d = rep["camera"], rep["camera"]["distortion"]
    ours = [c["fx"], c["fy"], c["cx"], c["cy"], d["k1"], d["k2"], d["p1"], d["p2"], d["k3"]]
    obj = board_points("circles", grid, spacing)
    pts = []
    for p in images:
        ok, centres = cv2.findCirclesGrid(cv2.imread(p, cv2.IMREAD_GRAYSCALE), grid, flags=cv2.CALIB_CB_SYMMETRIC_GRID)
        pts.append(centres if ok else None)
    found = [q for q in pts if q is not None]
    size = cv2.imread(images[0], 0).shape[::-1]
    rms, K, dist, _, _, sdi, _, _ = cv2.calibrateCameraExtended([obj] * len(found), found, size, None, None,
                                                                 flags=cv2.CALIB_FIX_K3)
    cv = [K[0, 0], K[1, 1], K[0, 2], K[1, 2], *dist.ravel()[:5]]
    sdi = sdi.ravel()[:9]
    print(f"\n## ViSP's dot-grid photographs: binpick {sum(im['found'] for im in rep['images'])}/4 boards, "
          f"RMS {rep['rms_px']:.3f} px; OpenCV {len(found)}/4, RMS {rms:.3f} px\n")
    print("| parameter | OpenCV ± σ | binpick ± σ | Δ/σ (OpenCV's σ) |")
    print("|---|---|---|---|")
    for k, name in enumerate(NAMES[:8]):
        print(f"| {name} | {cv[k]:.5g} ± {sdi[k]:.2g} | {ours[k]:.5g} ± {rep['std_dev'][name]:.2g} | "
              f"{(ours[k] - cv[k]) / sdi[k]:+.2f} |")
    dd = []
    for im, q in zip(rep["images"], pts):
        if im["found"] and q is not None:
            a, b = np.array(im["points"]), q.reshape(-1, 2)
            # The two detectors may number the grid from opposite corners.
            dd.append(min((np.linalg.norm(a - b, axis=1) for b in (b, b[::-1])), key=np.median))
    dd = np.concatenate(dd)
    print(f"\ndot centres, binpick against OpenCV: median {np.median(dd):.3f} px, max {dd.max():.3f} px")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--photos", default=os.path.join(ROOT, "crates/calib/tests/fixtures/opencv"))
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--write-reference", action="store_true", help="store OpenCV's results on the photographs for the tests")
    ap.add_argument("--photos-only", action="store_true")
    ap.add_argument("--visp", help="also ViSP's dot-grid photographs, from visp-images-data extracted here")
    a = ap.parse_args()
    if a.visp:
        visp_grid(a.visp)
    if not a.photos_only:
        simulated(a.seeds)
    photos(a.photos, a.write_reference)


if __name__ == "__main__":
    main()
