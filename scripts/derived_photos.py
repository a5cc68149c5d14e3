#!/usr/bin/env python3
"""Small and oblique ellipses from the real photographs, with exact truth: binpick beside
OpenCV's EdgeDrawing by the ellipses' size and shape.

The real photographs of crates/vision/tests/fixtures/real (scripts/real_truth.py) hold few
ellipses under 8 px in semi-minor axis or flatter than b/a 0.5. This script derives more from
them: each photograph shrunk (cv2.INTER_AREA, to 1/2 and 1/3 of its size) and squashed (turned
by 30°, then its height scaled by 0.45 and 0.3: a pattern seen obliquely), and the truth mapped
by the same affine transform — an ellipse maps to an ellipse exactly, so the derived truth is as
independent of binpick as the photographs' own. These are transformed real photographs, not new
ones: resampling smooths edges as optics would, but real small dots also carry the sensor's
noise at their own scale, which shrinking averages away.

    pip install opencv-contrib-python-headless numpy
    cargo build --release -p binpick
    python3 scripts/derived_photos.py [--keep DIR]

Prints recall per band of the semi-minor axis b (px) and of b/a, and P, R, F overall.
"""

import argparse
import json
import math
import os
import sys
import tempfile

import cv2
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import compare_detectors as cd  # noqa: E402

cd.REPEAT = 1


def transform(e, A, t):
    """The ellipse (cx, cy, a, b, angle) under x -> A x + t."""
    cx, cy, a, b, th = e
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    M = A @ R @ np.diag([a, b])
    U, S, _ = np.linalg.svd(M)
    c = A @ np.array([cx, cy]) + t
    ang = math.atan2(U[1, 0], U[0, 0])
    ang = (ang + math.pi / 2) % math.pi - math.pi / 2
    return (float(c[0]), float(c[1]), float(S[0]), float(S[1]), ang)


def variants(image):
    """(name, image, A, t) for each derived image."""
    h, w = image.shape
    out = []
    for s in (0.5, 1 / 3):
        A = np.diag([s, s])
        img = cv2.resize(image, (round(w * s), round(h * s)), interpolation=cv2.INTER_AREA)
        # INTER_AREA maps pixel centres x -> (x + 0.5) s - 0.5.
        out.append((f"shrunk {s:.2f}", img, A, np.array([0.5 * s - 0.5] * 2)))
    for squash in (0.45, 0.3):
        th = math.radians(30)
        R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
        A = np.diag([1.0, squash]) @ R
        corners = np.array([[0, 0], [w, 0], [0, h], [w, h]], float) @ A.T
        lo, hi = corners.min(0), corners.max(0)
        t = -lo
        size = (int(math.ceil(hi[0] - lo[0])), int(math.ceil(hi[1] - lo[1])))
        M = np.hstack([A, t[:, None]])
        img = cv2.warpAffine(image, M, size, flags=cv2.INTER_AREA, borderMode=cv2.BORDER_REPLICATE)
        out.append((f"oblique {squash:.2f}", img, A, t))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--keep", help="write the derived images and truth here")
    args = ap.parse_args()
    tmp = args.keep or tempfile.mkdtemp()
    os.makedirs(tmp, exist_ok=True)
    stats = {d: cd.BandScore() for d in ("binpick", "EdgeDrawing")}
    for name in cd.REAL_PHOTOS:
        image = cv2.imread(os.path.join(cd.REAL, f"{name}.png"), cv2.IMREAD_GRAYSCALE)
        with open(os.path.join(cd.REAL, f"{name}.json")) as f:
            truth0 = [((e["cx"], e["cy"], e["a"], e["b"], e["angle"]), e.get("score", 1.0) > 0)
                      for e in json.load(f)]
        for vname, img, A, t in variants(image):
            path = os.path.join(tmp, f"{name} {vname}.png".replace(" ", "_"))
            cv2.imwrite(path, img)
            truth = [(transform(e, A, t), c) for e, c in truth0]
            with open(path[:-4] + ".json", "w") as f:
                json.dump([dict(zip(("cx", "cy", "a", "b", "angle"), e), score=float(c)) for e, c in truth], f)
            found = {"binpick": cd.binpick(path, cd.EXTRA)[0], "EdgeDrawing": cd.edge_drawing(img)[0]}
            for d, ells in found.items():
                stats[d].add(truth, ells)
            print(f"{name} {vname}: {sum(c for _, c in truth)} true;", ", ".join(
                f"{d} {len(v)} found" for d, v in found.items()), file=sys.stderr)
    for d, s in stats.items():
        print(s.summary(d))

if __name__ == "__main__":
    main()
