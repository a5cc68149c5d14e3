#!/usr/bin/env python3
"""Printed calibration patterns seen in perspective: binpick beside OpenCV's EdgeDrawing by the
ellipses' size and shape, with exact truth.

A development set for the case a cell's calibration meets: circle grids, asymmetric circle
grids and ring grids (each ring two concentric rims), dark on light and light on dark, printed
on a flat board and seen by a 1024x768 camera from 0.2-2.5 m, tilted 0-72 degrees about a
random axis, so that the dots' semi-minor axes run from about 2 to 30 px and their aspect ratios
down to about 0.3. Rendered, not photographed: each pixel averages 4x4 samples of the board
mapped through the homography, then the lens's blur (Gaussian, sigma 0.6-1.2 px), uneven light
(a linear ramp and a vignette), sensor noise (sigma 2-6 grey levels) and 8-bit rounding. The
truth is exact: a circle of the board maps to the conic H^-T C H^-1. An ellipse counts when it
lies wholly inside the image and its semi-minor axis is at least 2 px; smaller ones are "don't
care". Synthetic images, so a figure here is a check of the geometry (small and oblique rims,
concentric rims close together), not a substitute for real photographs.

    pip install opencv-contrib-python-headless numpy
    cargo build --release -p binpick
    python3 scripts/pattern_photos.py --count 24 --seed 1 [--per-image] [--keep DIR]

Scoring as in scripts/compare_detectors.py (greedy matching at IoU >= 0.8); recall per band
of b (px) and of b/a; time: median of 15 runs per image, one thread.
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

W, H = 1024, 768


def rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def board(rng):
    """A pattern: (kind, circles [(x, y, r_outer, r_inner or 0)] in mm, size (w, h) mm, dark)."""
    kind = rng.choice(["grid", "asym", "rings"])
    cols, rows = int(rng.integers(5, 15)), int(rng.integers(4, 11))
    pitch = float(rng.uniform(8, 30))
    # An asymmetric grid's neighbours in adjacent rows lie 0.71 pitches apart.
    r = pitch * float(rng.uniform(0.18, 0.3) if kind == "asym" else rng.uniform(0.22, 0.36))
    circles = []
    for j in range(rows):
        for i in range(cols):
            x = i * pitch + (pitch / 2 if kind == "asym" and j % 2 else 0.0)
            y = j * pitch * (0.5 if kind == "asym" else 1.0)
            circles.append((x, y, r, r * float(rng.uniform(0.45, 0.65)) if kind == "rings" else 0.0))
    xs = [c[0] for c in circles]
    ys = [c[1] for c in circles]
    margin = pitch
    offset = (min(xs) - margin, min(ys) - margin)
    circles = [(x - offset[0], y - offset[1], ro, ri) for x, y, ro, ri in circles]
    size = (max(xs) - min(xs) + 2 * margin, max(ys) - min(ys) + 2 * margin)
    return kind, circles, size, bool(rng.random() < 0.75), pitch


def camera(rng, size):
    """K and the board-to-camera homography (board mm -> pixels) of a random, tilted view."""
    f = float(rng.uniform(800, 1400))
    k = np.array([[f, 0, W / 2 - 0.5 + rng.uniform(-20, 20)], [0, f, H / 2 - 0.5 + rng.uniform(-20, 20)], [0, 0, 1]])
    tilt = math.radians(float(rng.uniform(0, 72)))
    axis = [math.cos(rng.uniform(0, math.pi)), math.sin(rng.uniform(0, math.pi)), 0.0]
    rot = rotation(axis, tilt) @ rotation([0, 0, 1], float(rng.uniform(-math.pi, math.pi)))
    diag = math.hypot(*size)
    # Far enough that the board's diagonal spans 20-95 % of the image's width face on.
    dist = f * diag / (W * float(rng.uniform(0.2, 0.95)))
    centre = np.array([size[0] / 2, size[1] / 2, 0.0])
    t = np.array([rng.uniform(-0.15, 0.15) * dist, rng.uniform(-0.1, 0.1) * dist, dist]) - rot @ centre
    return k @ np.column_stack([rot[:, 0], rot[:, 1], t])


def render(rng, circles, pitch, dark, hom):
    """The image: 4x4 samples per pixel of the board, blur, light, noise."""
    ss = 4
    u = (np.arange(W * ss) + 0.5) / ss - 0.5
    v = (np.arange(H * ss) + 0.5) / ss - 0.5
    uu, vv = np.meshgrid(u, v)
    inv = np.linalg.inv(hom)
    den = inv[2, 0] * uu + inv[2, 1] * vv + inv[2, 2]
    bx = (inv[0, 0] * uu + inv[0, 1] * vv + inv[0, 2]) / den
    by = (inv[1, 0] * uu + inv[1, 1] * vv + inv[1, 2]) / den
    del uu, vv
    ink = np.zeros(bx.shape, bool)
    for x, y, ro, ri in circles:
        # Only the samples in the box of the circle's image (its exact ellipse, 2 px more).
        e = conic_to_ellipse(inv.T @ circle_conic(x, y, ro) @ inv)
        if e is None:
            rows, cols = slice(None), slice(None)
        else:
            hx, hy = cd.half_extents(e)
            lo = lambda c, h: max(0, int(math.floor((c - h - 2 + 0.5) * ss)))  # noqa: E731
            hi = lambda c, h, n: min(n, int(math.ceil((c + h + 2 + 0.5) * ss)))  # noqa: E731
            rows, cols = slice(lo(e[1], hy), hi(e[1], hy, H * ss)), slice(lo(e[0], hx), hi(e[0], hx, W * ss))
        d2 = (bx[rows, cols] - x) ** 2 + (by[rows, cols] - y) ** 2
        ink[rows, cols] |= (d2 <= ro * ro) & (d2 >= ri * ri)
    xs = [c[0] for c in circles]
    ys = [c[1] for c in circles]
    on_board = (bx > min(xs) - pitch) & (bx < max(xs) + pitch) & (by > min(ys) - pitch) & (by < max(ys) + pitch)
    paper, print_, back = (210.0, 35.0, 90.0) if dark else (40.0, 215.0, 120.0)
    img = np.where(on_board, np.where(ink, print_, paper), back)
    img = img.reshape(H, ss, W, ss).mean(axis=(1, 3))
    img = cv2.GaussianBlur(img, (0, 0), float(rng.uniform(0.6, 1.2)))
    yy, xx = np.mgrid[0:H, 0:W]
    ramp = 1 + float(rng.uniform(-0.25, 0.25)) * (xx / W - 0.5) + float(rng.uniform(-0.25, 0.25)) * (yy / H - 0.5)
    vignette = 1 - float(rng.uniform(0, 0.3)) * (((xx - W / 2) / W) ** 2 + ((yy - H / 2) / H) ** 2) * 2
    img = img * ramp * vignette + rng.normal(0, float(rng.uniform(2, 6)), img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def conic_to_ellipse(c):
    """(cx, cy, a, b, angle) of a real ellipse's conic matrix, or None."""
    a, b, cc = c[0, 0], 2 * c[0, 1], c[1, 1]
    d, e, f = 2 * c[0, 2], 2 * c[1, 2], c[2, 2]
    den = b * b - 4 * a * cc
    if den >= 0:
        return None
    x0 = (2 * cc * d - b * e) / den
    y0 = (2 * a * e - b * d) / den
    f0 = a * x0 * x0 + b * x0 * y0 + cc * y0 * y0 + d * x0 + e * y0 + f
    m = np.array([[a, b / 2], [b / 2, cc]])
    w, vec = np.linalg.eigh(m)
    if f0 * w[0] >= 0 or f0 * w[1] >= 0:
        return None
    axes = np.sqrt(-f0 / w)
    # eigh sorts ascending: the larger axis belongs to the smaller eigenvalue.
    major = vec[:, 0]
    ang = math.atan2(major[1], major[0])
    ang = (ang + math.pi / 2) % math.pi - math.pi / 2
    return (float(x0), float(y0), float(axes[0]), float(axes[1]), ang)


def truth_of(circles, hom):
    inv = np.linalg.inv(hom)
    out = []
    for x, y, ro, ri in circles:
        for r in (ro, ri):
            if r <= 0:
                continue
            e = conic_to_ellipse(inv.T @ circle_conic(x, y, r) @ inv)
            if e is None:
                continue
            hx, hy = cd.half_extents(e)
            inside = e[0] - hx >= 1 and e[0] + hx <= W - 2 and e[1] - hy >= 1 and e[1] + hy <= H - 2
            out.append((e, inside and e[3] >= 2.0))
    return out


def circle_conic(x, y, r):
    return np.array([[1, 0, -x], [0, 1, -y], [-x, -y, x * x + y * y - r * r]])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--count", type=int, default=24)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--per-image", action="store_true")
    ap.add_argument("--keep", help="write the images and their truth here")
    ap.add_argument("--no-edge-drawing", action="store_true")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    detectors = ("binpick",) if args.no_edge_drawing else ("binpick", "EdgeDrawing")
    stats = {d: cd.BandScore() for d in detectors}
    by_kind = {}
    with tempfile.TemporaryDirectory() as tmp:
        out_dir = args.keep or tmp
        os.makedirs(out_dir, exist_ok=True)
        for n in range(args.count):
            rng = np.random.default_rng(args.seed * 1000 + n)
            kind, circles, size, dark, pitch = board(rng)
            hom = camera(rng, size)
            image = render(rng, circles, pitch, dark, hom)
            truth = truth_of(circles, hom)
            path = os.path.join(out_dir, f"pattern_{args.seed}_{n:02}.png")
            cv2.imwrite(path, image)
            if args.keep:
                with open(path[:-4] + ".json", "w") as f:
                    json.dump([{"cx": e[0], "cy": e[1], "a": e[2], "b": e[3], "angle": e[4], "score": int(c)}
                               for e, c in truth], f)
            found = {"binpick": cd.binpick(path, cd.EXTRA)}
            if "EdgeDrawing" in detectors:
                found["EdgeDrawing"] = cd.edge_drawing(image)
            line, counts = cd.score_image(stats, truth, found)
            for d, tp_fp_fn in counts.items():
                total = by_kind.setdefault((d, kind, dark), [0, 0, 0])
                for k, v in enumerate(tp_fp_fn):
                    total[k] += v
            if args.per_image:
                print(f"{n:02} {kind} {'dark' if dark else 'light'}: {sum(c for _, c in truth)} true; {line}")
    cd.print_summaries(stats, args.count, "images")
    for (d, kind, dark), (tp, fp, fn) in sorted(by_kind.items()):
        print(f"  {d} {kind} {'dark' if dark else 'light'}: TP {tp} FP {fp} FN {fn}")


if __name__ == "__main__":
    main()
