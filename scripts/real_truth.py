#!/usr/bin/env python3
"""Ground truth for the real photographs in crates/vision/tests/fixtures/real/.

The photographs:
- scikit-image's `coins` (Greek coins from Pompeii, Brooklyn Museum Collection, no known
  copyright restrictions) and `coffee` (a coffee cup, CC0), from the scikit-image wheel;
- OpenCV's `smarties` (sweets on white paper), `stuff` (a lid, a ball, a coin and other things
  on a desk, through a webcam) and `dualCircles` (two asymmetric circle-grid calibration
  patterns on cardboard, photographed under a tape measure, with green lines drawn over one
  column of each), from Debian's `opencv-doc` package (OpenCV's samples, Apache-2.0/BSD):
      apt-get download opencv-doc && dpkg -x opencv-doc_*.deb /tmp/opencv-doc
  The colour ones are stored gray (OpenCV's conversion), so every detector reads the same
  pixels.

Each true ellipse starts from a seed that only chooses which edge pixels belong to which
ellipse: typed in by hand after looking at the image (centre and semi-axes rounded to about
5 px), or, for the sweets and the calibration dots, OpenCV's Hough circles and thresholded
blobs. The ellipse itself comes from OpenCV, independently of binpick: OpenCV's Canny on the
image smoothed by a 5x5 Gaussian, the edge pixels within a band around the seed, then
`cv2.fitEllipse` (least squares) refitted twice on the pixels within 2 px of the previous fit.

"score" is 1 for an ellipse that counts and 0 for "don't care" (scored neither way): a sweet
more than 30 % outside the image, a calibration dot that a drawn line crosses or that the
tape measure hides in part (Canny's edges along less than 90 % of its rim, or a fit more than
10 % larger or smaller than the dots' median). The result is written with a review overlay (`/tmp/*_truth.png`, counting ellipses
red, don't-care blue) that was checked by eye.

    pip install opencv-contrib-python-headless scikit-image
    python3 scripts/real_truth.py --opencv-doc /tmp/opencv-doc
"""

import argparse
import json
import math
import os
import shutil

import cv2
import numpy as np
import skimage

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "..", "crates", "vision", "tests", "fixtures", "real")

# (cx, cy, a, b, angle in degrees), by eye.
SEEDS = {
    "coins": [
        (45, 55, 22, 20, 0), (100, 55, 20, 18, 0), (155, 50, 24, 22, 0), (215, 50, 24, 22, 0),
        (275, 50, 21, 19, 0), (335, 45, 30, 28, 0),
        (45, 125, 21, 20, 0), (100, 125, 19, 18, 0), (155, 125, 20, 18, 0), (205, 125, 20, 19, 0),
        (270, 120, 26, 24, 0), (335, 125, 20, 19, 0),
        (45, 195, 19, 19, 0), (100, 195, 22, 21, 0), (155, 200, 20, 19, 0), (210, 195, 24, 23, 0),
        (275, 195, 23, 22, 0), (345, 185, 32, 31, 0),
        (45, 260, 29, 28, 0), (115, 265, 22, 21, 0), (170, 260, 29, 26, 0), (245, 265, 24, 23, 0),
        (300, 265, 27, 24, 0), (360, 270, 23, 21, 0),
    ],
    "coffee": [
        # The cup's outer and inner rims, the saucer's rim (the cup hides its back).
        (290, 113, 117, 95, 6), (291, 113, 98, 81, 7), (277, 239, 200, 151, -2),
    ],
}

# stuff: the lid's top, the ball, the coin (by eye).
STUFF = [(228, 57, 37, 35, 0), (395, 185, 59, 58, 0), (209, 307, 20, 19, 0)]


def implicit(e, x, y):
    cx, cy, a, b, t = e
    c, s = math.cos(t), math.sin(t)
    dx, dy = x - cx, y - cy
    u, v = (c * dx + s * dy) / a, (-s * dx + c * dy) / b
    return u * u + v * v - 1.0


def fit(points):
    (cx, cy), (w, h), ang = cv2.fitEllipse(points.astype(np.float32))
    a, b, t = w / 2, h / 2, math.radians(ang)
    if b > a:
        a, b, t = b, a, t + math.pi / 2
    t = (t + math.pi / 2) % math.pi - math.pi / 2
    return (cx, cy, a, b, t)


def refine(edges_xy, e, min_band):
    """OpenCV's fit on the Canny pixels near a seed ellipse, refitted twice."""
    xs, ys = edges_xy
    # Band: ±6 % of the size around the seed (at least `min_band` px: an automatic seed of a
    # small dot may be off by a pixel), then ±2 px around each refit. Distance ≈
    # |implicit| · r / 2 near the ellipse.
    r = (e[2] + e[3]) / 2
    band = np.abs(implicit(e, xs, ys)) < max(0.12, 4 * min_band / r)
    e = fit(np.stack([xs[band], ys[band]], 1))
    for _ in range(2):
        r = (e[2] + e[3]) / 2
        near = np.abs(implicit(e, xs, ys)) * r / 2 < 2.0
        e = fit(np.stack([xs[near], ys[near]], 1))
    return e


def rim_support(edges, e):
    """Share of the ellipse's rim (one sample a pixel) with a Canny pixel within one pixel."""
    h, w = edges.shape
    n = max(int(2 * math.pi * max(e[2], e[3])), 16)
    t = np.linspace(0, 2 * math.pi, n, endpoint=False)
    c, s = math.cos(e[4]), math.sin(e[4])
    x = e[0] + e[2] * np.cos(t) * c - e[3] * np.sin(t) * s
    y = e[1] + e[2] * np.cos(t) * s + e[3] * np.sin(t) * c
    hit = 0
    for px, py in zip(np.rint(x).astype(int), np.rint(y).astype(int)):
        hit += edges[max(py - 1, 0):min(py + 2, h), max(px - 1, 0):min(px + 2, w)].any()
    return hit / n


def truth(image, seeds, min_band, min_rim=0.0):
    """seeds: [(cx, cy, a, b, angle in degrees, counts)] -> the truth list. With `min_rim`, an
    ellipse whose rim the edges support along less than that share (partly hidden) is
    don't-care."""
    edges = cv2.Canny(cv2.GaussianBlur(image, (5, 5), 0), 40, 120)
    ys, xs = np.nonzero(edges)
    xy = (xs.astype(float), ys.astype(float))
    out = []
    for seed in seeds:
        cx, cy, a, b, deg = seed[:5]
        counts = seed[5] if len(seed) > 5 else True
        e = (cx, cy, a, b, math.radians(deg))
        if counts:
            e = refine(xy, e, min_band)
            counts = rim_support(edges, e) >= min_rim
        e = [float(v) for v in e]
        out.append({"cx": e[0], "cy": e[1], "a": e[2], "b": e[3], "angle": e[4], "score": 1.0 if counts else 0.0})
    return out


def smarties_seeds(image):
    """OpenCV's Hough circles, and by eye the two sweets the bottom edge cuts in half."""
    found = cv2.HoughCircles(cv2.medianBlur(image, 5), cv2.HOUGH_GRADIENT, 1, 30,
                             param1=100, param2=30, minRadius=15, maxRadius=40)[0]
    h, w = image.shape
    seeds = []
    for cx, cy, r in found:
        # Share of the rim inside the image.
        t = np.linspace(0, 2 * math.pi, 360, endpoint=False)
        px, py = cx + r * np.cos(t), cy + r * np.sin(t)
        inside = np.mean((px >= 0) & (px < w) & (py >= 0) & (py < h))
        seeds.append((cx, cy, r, r, 0.0, bool(inside >= 0.7)))
    seeds += [(12, 348, 27, 27, 0, False), (78, 355, 27, 27, 0, False)]
    return seeds


def dot_seeds(image, colour):
    """The calibration dots: OpenCV's Hough circles inside the two patterns. A dot that the
    green lines touch is don't-care (and, in `truth`, one the tape measure hides in part)."""
    b, g, r = [colour[:, :, i].astype(int) for i in range(3)]
    green = (g > r + 40) & (g > b + 40)
    found = cv2.HoughCircles(cv2.GaussianBlur(image, (5, 5), 0), cv2.HOUGH_GRADIENT, 1, 12,
                             param1=100, param2=12, minRadius=4, maxRadius=10)[0]
    # The two patterns (white paper on the left, black on the right).
    patterns = [(75, 75, 295, 375), (495, 85, 710, 370)]
    seeds = []
    for cx, cy, rad in found:
        if not any(x0 <= cx <= x1 and y0 <= cy <= y1 for x0, y0, x1, y1 in patterns):
            continue
        m = int(rad) + 4
        near_green = green[int(cy) - m:int(cy) + m + 1, int(cx) - m:int(cx) + m + 1].any()
        seeds.append((cx, cy, rad, rad, 0.0, bool(not near_green)))
    return seeds


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--opencv-doc", help="extracted usr/share/doc/opencv-doc of Debian's opencv-doc package")
    args = ap.parse_args()
    data = os.path.join(os.path.dirname(skimage.__file__), "data")
    os.makedirs(OUT, exist_ok=True)
    jobs = [(name, os.path.join(data, name + ".png"), seeds) for name, seeds in SEEDS.items()]
    if args.opencv_doc:
        doc = args.opencv_doc
        jobs += [
            ("smarties", os.path.join(doc, "examples", "data", "smarties.png"), smarties_seeds),
            ("stuff", os.path.join(doc, "examples", "data", "stuff.jpg"), STUFF),
            ("dualCircles", os.path.join(doc, "opencv4", "html", "dualCircles.jpg"), dot_seeds),
        ]
    for name, src, seeds in jobs:
        dst = os.path.join(OUT, name + ".png")
        colour = cv2.imread(src, cv2.IMREAD_COLOR)
        if name in SEEDS:
            # scikit-image's files are copied as they are (coffee stays in colour).
            shutil.copyfile(src, dst)
            image = cv2.imread(dst, cv2.IMREAD_GRAYSCALE)
        else:
            image = cv2.cvtColor(colour, cv2.COLOR_BGR2GRAY)
            cv2.imwrite(dst, image)
        min_band, min_rim = 0.0, 0.0
        if callable(seeds):
            seeds = seeds(image) if seeds is smarties_seeds else seeds(image, colour)
            min_band = 1.5
        if name == "dualCircles":
            min_rim = 0.9
        ellipses = truth(image, seeds, min_band, min_rim)
        if name == "dualCircles":
            # All dots have one size: a fit far from it took in the tape's edge.
            size = np.median([e["a"] for e in ellipses if e["score"] > 0])
            for e in ellipses:
                if abs(e["a"] / size - 1) > 0.1:
                    e["score"] = 0.0
        with open(os.path.join(OUT, name + ".json"), "w") as f:
            json.dump(ellipses, f, indent=1)
        review = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
        for e in ellipses:
            colour = (0, 0, 255) if e["score"] > 0 else (255, 0, 0)
            cv2.ellipse(review, ((e["cx"], e["cy"]), (2 * e["a"], 2 * e["b"]), math.degrees(e["angle"])), colour, 1)
        cv2.imwrite(os.path.join("/tmp", name + "_truth.png"), review)
        counted = sum(1 for e in ellipses if e["score"] > 0)
        print(f"{name}: {counted} ellipses, {len(ellipses) - counted} don't care")


if __name__ == "__main__":
    main()
