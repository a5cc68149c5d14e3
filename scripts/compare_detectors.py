#!/usr/bin/env python3
"""binpick's ellipse detector beside OpenCV's, on the same images, scored the same way.

Detectors:
- binpick: `binpick detect ellipses --json --timings --repeat 15` (time: the median of the
  detector's own totals over 15 runs with its buffers kept, image loading excluded);
- OpenCV EdgeDrawing (EDCircles ellipses, `cv2.ximgproc`): detectEdges + detectEllipses, the
  median of 15 runs on one EdgeDrawing object;
- OpenCV Canny + findContours + fitEllipseDirect on each contour of 20+ points, kept when the
  contour follows its fit (RMS distance under 1.5 px): the direct fit on curves, without
  grouping;
- scikit-image's Hough ellipse transform (`--hough`, very slow: minutes per image even at
  quarter scale), run at quarter scale and scaled back.
All run on one thread.

Images: simulated conveyor scenes (`binpick sim conveyor`, 8 pistons, 4 lying, 3 bars, noise
σ 8, blur σ 1) and the real photographs in crates/vision/tests/fixtures/real/ (coins, a cup,
sweets, a desk, two circle-grid calibration patterns; truth from scripts/real_truth.py, where a
score of 0 marks "don't care"). Scoring: greedy matching at IoU ≥ 0.8; on the simulated scenes a true ellipse counts when at most 30 % of it
is occluded and at most 30 % faint (no contrast in the noise-free image), it is at least 10 px
in semi-minor axis and it is not the crown band's seam (others are "don't care"), as in
crates/vision/examples/conveyor_eval.rs.

    cargo build --release -p binpick
    pip install opencv-contrib-python-headless scikit-image
    python3 scripts/compare_detectors.py [--scenes 10] [--hough] [--per-image]
"""

import argparse
import json
import math
import os
import re
import statistics
import subprocess
import tempfile
import time

import cv2
import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
# The binpick binary scored (BINPICK=PATH to score another build beside this one).
BINPICK = os.environ.get("BINPICK", os.path.join(ROOT, "target", "release", "binpick"))
REAL = os.path.join(ROOT, "crates", "vision", "tests", "fixtures", "real")
# The real photographs (scripts/real_truth.py).
REAL_PHOTOS = ("coins", "coffee", "smarties", "stuff", "dualCircles")
# Extra arguments for `binpick detect ellipses` in the derived and ViSP photographs' scripts
# (experiments): BINPICK_ARGS="--min-axis 6" or "--no-grouping".
EXTRA = os.environ.get("BINPICK_ARGS", "").split()
# Each detector runs this many times per image; the median time is reported.
REPEAT = 15


def iou(e1, e2):
    """IoU of two filled ellipses (cx, cy, a, b, angle rad), rasterised at 8x."""
    if math.hypot(e1[0] - e2[0], e1[1] - e2[1]) > max(e1[2], e2[2]):
        return 0.0
    x0 = min(e1[0] - e1[2], e2[0] - e2[2]) - 2
    y0 = min(e1[1] - e1[2], e2[1] - e2[2]) - 2
    size = int(math.ceil(2 * max(e1[2], e2[2]) + abs(e1[0] - e2[0]) + abs(e1[1] - e2[1]) + 4))
    s = 8
    masks = []
    for e in (e1, e2):
        m = np.zeros((size * s, size * s), np.uint8)
        box = (((e[0] - x0) * s, (e[1] - y0) * s), (2 * e[2] * s, 2 * e[3] * s), math.degrees(e[4]))
        cv2.ellipse(m, box, 1, -1)
        masks.append(m.astype(bool))
    inter = np.logical_and(*masks).sum()
    union = np.logical_or(*masks).sum()
    return inter / union if union else 0.0


def match(truth, found):
    """truth: [(ellipse, counts)], found: [ellipse] -> (tp, fp, fn)."""
    pairs = []
    for i, (t, _) in enumerate(truth):
        for j, d in enumerate(found):
            v = iou(t, d)
            if v >= 0.8:
                pairs.append((v, i, j))
    pairs.sort(reverse=True)
    tu, du, tp = set(), set(), 0
    for _, i, j in pairs:
        if i in tu or j in du:
            continue
        tu.add(i)
        du.add(j)
        tp += truth[i][1]
    fp = len(found) - len(du)
    fn = sum(1 for i, (_, c) in enumerate(truth) if c and i not in tu)
    return tp, fp, fn


# Bands of the semi-minor axis b (px) and of b/a, for recall by size and shape.
B_BANDS = [(0, 3), (3, 5), (5, 8), (8, 1e9)]
Q_BANDS = [(0, 0.3), (0.3, 0.5), (0.5, 0.7), (0.7, 1.01)]


def band(v, bands):
    for k, (lo, hi) in enumerate(bands):
        if lo <= v < hi:
            return k
    return len(bands) - 1


class BandScore:
    """One detector's matches over a set of images, with recall per band of b and of b/a."""

    def __init__(self):
        self.tp = self.fp = self.fn = 0
        self.ms = []
        self.b = [[0, 0] for _ in B_BANDS]
        self.q = [[0, 0] for _ in Q_BANDS]

    def add(self, truth, found, ms=None):
        """truth: [(ellipse, counts)], found: [ellipse] -> (tp, fp, fn) of this image."""
        tp, fp, fn = match(truth, found)
        self.tp, self.fp, self.fn = self.tp + tp, self.fp + fp, self.fn + fn
        if ms is not None:
            self.ms.append(ms)
        for e, c in truth:
            if not c:
                continue
            hit = any(iou(e, x) >= 0.8 for x in found)
            for counts, v, bands in ((self.b, e[3], B_BANDS), (self.q, e[3] / e[2], Q_BANDS)):
                k = band(v, bands)
                counts[k][0] += 1
                counts[k][1] += hit
        return tp, fp, fn

    def summary(self, name):
        p = self.tp / max(1, self.tp + self.fp)
        r = self.tp / max(1, self.tp + self.fn)
        f = 2 * p * r / max(1e-9, p + r)
        sizes = "; ".join(f"b {lo}-{hi if hi < 1e9 else ''}: {h}/{n}" for (lo, hi), (n, h) in zip(B_BANDS, self.b))
        shapes = "; ".join(f"b/a {lo}-{hi:.1f}: {h}/{n}" for (lo, hi), (n, h) in zip(Q_BANDS, self.q))
        head = f"{name}: P {p:.3f} R {r:.3f} F {f:.3f}"
        if self.ms:
            head += (f" (TP {self.tp} FP {self.fp} FN {self.fn}), median {statistics.median(self.ms):.2f} ms, "
                     f"total {sum(self.ms):.1f} ms")
        return f"{head}\n  {sizes}\n  {shapes}"


def half_extents(e):
    """Half the width and height of the ellipse's bounding box."""
    c, s = math.cos(e[4]), math.sin(e[4])
    return math.hypot(e[2] * c, e[3] * s), math.hypot(e[2] * s, e[3] * c)


def score_image(stats, truth, found):
    """Adds each detector's `(ellipses, ms)` of one image to its BandScore in `stats`: the
    image's line ("name TP .. FP .. FN .. ms; ...") and {name: (tp, fp, fn)}."""
    counts, line = {}, []
    for d, (ells, ms) in found.items():
        counts[d] = stats[d].add(truth, ells, ms)
        tp, fp, fn = counts[d]
        line.append(f"{d} TP {tp} FP {fp} FN {fn} {ms:.2f} ms")
    return "; ".join(line), counts


def print_summaries(stats, n_images, what):
    """The totals line and each detector's summary."""
    n_true = stats["binpick"].tp + stats["binpick"].fn
    print(f"{n_images} {what}, {n_true} counting ellipses")
    for d, s in stats.items():
        print(s.summary(d))


def binpick(path, extra=()):
    """binpick's ellipses on an image (`extra`: more `detect ellipses` arguments) and its time."""
    out = subprocess.run([BINPICK, "detect", "ellipses", "--json", "--timings", "--repeat", str(REPEAT), *extra, path],
                         capture_output=True, text=True, check=True)
    total = float(re.search(r"total\s+([0-9.]+) ms", out.stderr).group(1))
    return [(e["cx"], e["cy"], e["a"], e["b"], e["angle"]) for e in json.loads(out.stdout)], total


def to_ellipse(cx, cy, a, b, deg):
    t = math.radians(deg)
    if b > a:
        a, b, t = b, a, t + math.pi / 2
    return (cx, cy, a, b, (t + math.pi / 2) % math.pi - math.pi / 2)


def edge_drawing(image):
    ed = cv2.ximgproc.createEdgeDrawing()
    p = cv2.ximgproc_EdgeDrawing_Params()
    p.PFmode = False
    ed.setParams(p)
    times = []
    for _ in range(REPEAT):
        t = time.perf_counter()
        ed.detectEdges(image)
        found = ed.detectEllipses()
        times.append((time.perf_counter() - t) * 1e3)
    ms = statistics.median(times)
    out = []
    for cx, cy, r, a, b, deg in ([] if found is None else found.reshape(-1, 6)):
        out.append((cx, cy, r, r, 0.0) if r > 0 else to_ellipse(cx, cy, a, b, deg))
    return out, ms


def contour_fits(image):
    t = time.perf_counter()
    edges = cv2.Canny(cv2.GaussianBlur(image, (5, 5), 1.4), 40, 120)
    contours, _ = cv2.findContours(edges, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    out = []
    for c in contours:
        if len(c) < 20:
            continue
        (cx, cy), (w, h), deg = cv2.fitEllipseDirect(c)
        e = to_ellipse(cx, cy, w / 2, h / 2, deg)
        if not (e[3] >= 6 and e[2] < 2000):
            continue
        pts = c.reshape(-1, 2).astype(float)
        co, si = math.cos(e[4]), math.sin(e[4])
        dx, dy = pts[:, 0] - e[0], pts[:, 1] - e[1]
        u, v = (co * dx + si * dy) / e[2], (-si * dx + co * dy) / e[3]
        r = np.sqrt(u * u + v * v)
        dist = np.abs(r - 1) * (e[2] + e[3]) / 2
        if np.sqrt(np.mean(dist ** 2)) < 1.5:
            out.append(e)
    # Closed contours come out twice (both sides of a one-pixel edge): keep one of each pair.
    kept = []
    for e in out:
        if all(iou(e, k) < 0.8 for k in kept):
            kept.append(e)
    return kept, (time.perf_counter() - t) * 1e3


def hough(image):
    from skimage import feature, transform

    small = transform.rescale(image, 0.25, anti_aliasing=True)
    edges = feature.canny(small, sigma=1.0)
    t = time.perf_counter()
    acc = transform.hough_ellipse(edges, accuracy=6, threshold=12, min_size=4)
    ms = (time.perf_counter() - t) * 1e3
    acc.sort(order="accumulator")
    out = []
    for row in acc[::-1][:2000]:
        _, yc, xc, a, b, orient = row
        if a <= 0 or b <= 0:
            continue
        e = to_ellipse(xc * 4, yc * 4, a * 4, b * 4, math.degrees(orient))
        if all(iou(e, k) < 0.5 for k in out):
            out.append(e)
        if len(out) >= 40:
            break
    return out, ms


def datasets(scenes, tmp):
    sim = []
    subprocess.run(
        [BINPICK, "sim", "conveyor", "--pistons", "8", "--facing-forward", "4", "--occluders", "3",
         "--scenes", str(scenes), "--seed", "1000", "--out", tmp],
        check=True, capture_output=True)
    for k in range(scenes):
        d = os.path.join(tmp, f"scene-{k:04d}") if scenes > 1 else tmp
        truth = json.load(open(os.path.join(d, "truth.json")))
        t = []
        for p in truth["pistons"]:
            for e in p["ellipses"]:
                counts = (e["occluded_fraction"] <= 0.3 and e["faint_fraction"] <= 0.3
                          and e["kind"] != "shoulder" and e["b"] >= 10)
                t.append(((e["cx"], e["cy"], e["a"], e["b"], e["angle"]), counts))
        sim.append((os.path.join(d, "image.png"), t))
    real = []
    for name in REAL_PHOTOS:
        # score 0 marks a "don't care" ellipse (scripts/real_truth.py).
        t = [((e["cx"], e["cy"], e["a"], e["b"], e["angle"]), e["score"] > 0)
             for e in json.load(open(os.path.join(REAL, name + ".json")))]
        real.append((os.path.join(REAL, name + ".png"), t))
    return [("simulated conveyor", sim), ("real photographs", real)]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", type=int, default=10)
    ap.add_argument("--hough", action="store_true")
    ap.add_argument("--per-image", action="store_true", help="also a line for each real photograph")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    detectors = [("binpick", None), ("opencv EdgeDrawing", edge_drawing), ("opencv contours+fitEllipseDirect", contour_fits)]
    if args.hough:
        detectors.append(("skimage hough_ellipse (1/4 scale)", hough))
    with tempfile.TemporaryDirectory() as tmp:
        sets = datasets(args.scenes, tmp)
        print(f"{'detector':36} {'images':20} {'TP':>4} {'FP':>4} {'FN':>4} {'P':>6} {'R':>6} {'F':>6} {'median ms':>10}")
        for name, fn in detectors:
            for set_name, items in sets:
                tp = fp = fnn = 0
                times = []
                for path, truth in items:
                    if fn is None:
                        found, ms = binpick(path)
                    else:
                        found, ms = fn(cv2.imread(path, cv2.IMREAD_GRAYSCALE))
                    a, b, c = match(truth, found)
                    tp, fp, fnn = tp + a, fp + b, fnn + c
                    times.append(ms)
                    if args.per_image and set_name == "real photographs":
                        image = os.path.splitext(os.path.basename(path))[0]
                        print(f"{'':36} {'  ' + image:20} {a:4} {b:4} {c:4} {'':6} {'':6} {'':6} {ms:10.2f}")
                p = tp / (tp + fp) if tp + fp else 1.0
                r = tp / (tp + fnn) if tp + fnn else 1.0
                f = 2 * p * r / (p + r) if p + r else 0.0
                print(f"{name:36} {set_name:20} {tp:4} {fp:4} {fnn:4} {p:6.3f} {r:6.3f} {f:6.3f} {statistics.median(times):10.2f}")


if __name__ == "__main__":
    main()
