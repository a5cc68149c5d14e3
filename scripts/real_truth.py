#!/usr/bin/env python3
"""Ground truth for the real photographs in crates/vision/tests/fixtures/real/.

The photographs are scikit-image's `coins` (Greek coins from Pompeii, Brooklyn Museum
Collection, no known copyright restrictions) and `coffee` (a coffee cup, CC0), copied from the
scikit-image wheel.

Each true ellipse starts from a rough seed typed in by hand after looking at the image (centre
and semi-axes rounded to about 5 px); the seed only chooses which edge pixels belong to which
ellipse. The ellipse itself comes from OpenCV, independently of binpick: OpenCV's Canny on the
image smoothed by a 5x5 Gaussian, the edge pixels within a band around the seed, then
`cv2.fitEllipse` (least squares) refitted twice on the pixels within 2 px of the previous fit.
The result is written with a review overlay (`*_truth.png`) that was checked by eye.

    pip install opencv-contrib-python-headless scikit-image
    python3 scripts/real_truth.py
"""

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


def truth(image, seeds):
    edges = cv2.Canny(cv2.GaussianBlur(image, (5, 5), 0), 40, 120)
    ys, xs = np.nonzero(edges)
    xs, ys = xs.astype(float), ys.astype(float)
    out = []
    for cx, cy, a, b, deg in seeds:
        e = (cx, cy, a, b, math.radians(deg))
        # Band: ±6 % of the size around the seed, then ±2 px around each refit.
        band = np.abs(implicit(e, xs, ys)) < 0.12
        e = fit(np.stack([xs[band], ys[band]], 1))
        for _ in range(2):
            # Distance ≈ |implicit| · r / 2 near the ellipse.
            r = (e[2] + e[3]) / 2
            near = np.abs(implicit(e, xs, ys)) * r / 2 < 2.0
            e = fit(np.stack([xs[near], ys[near]], 1))
        out.append({"cx": e[0], "cy": e[1], "a": e[2], "b": e[3], "angle": e[4], "score": 1.0})
    return out


def main():
    data = os.path.join(os.path.dirname(skimage.__file__), "data")
    os.makedirs(OUT, exist_ok=True)
    for name, seeds in SEEDS.items():
        src = os.path.join(data, name + ".png")
        dst = os.path.join(OUT, name + ".png")
        shutil.copyfile(src, dst)
        image = cv2.imread(dst, cv2.IMREAD_GRAYSCALE)
        ellipses = truth(image, seeds)
        with open(os.path.join(OUT, name + ".json"), "w") as f:
            json.dump(ellipses, f, indent=1)
        review = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
        for e in ellipses:
            cv2.ellipse(review, ((e["cx"], e["cy"]), (2 * e["a"], 2 * e["b"]), math.degrees(e["angle"])), (0, 0, 255), 1)
        cv2.imwrite(os.path.join("/tmp", name + "_truth.png"), review)
        print(f"{name}: {len(ellipses)} ellipses")


if __name__ == "__main__":
    main()
