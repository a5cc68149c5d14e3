#!/usr/bin/env python3
"""Writes crates/vision/tests/fixtures/fit_direct_opencv.json: point sets (float32, as OpenCV
takes them) with OpenCV's cv2.fitEllipseDirect result, so that binpick's direct ellipse fit is
checked against the reference implementation without OpenCV at test time.

    pip install opencv-contrib-python-headless numpy
    python3 scripts/fit_direct_fixture.py
"""
import json
import math
import os

import cv2
import numpy as np

rng = np.random.default_rng(20261213)


def arc(cx, cy, a, b, angle, t0, t1, n, noise):
    t = np.linspace(t0, t1, n)
    x = a * np.cos(t)
    y = b * np.sin(t)
    c, s = math.cos(angle), math.sin(angle)
    pts = np.stack([cx + c * x - s * y, cy + s * x + c * y], axis=1)
    pts += rng.normal(0.0, noise, pts.shape)
    return pts.astype(np.float32)


cases = [
    ("full_noisy", arc(512.3, 384.7, 120.0, 70.0, 0.6, 0.0, 2 * math.pi, 400, 0.5)),
    ("half_arc", arc(300.0, 200.0, 80.0, 45.0, -0.3, 0.2, 0.2 + math.pi, 150, 0.3)),
    ("quarter_arc", arc(640.5, 480.5, 60.0, 40.0, 1.2, 1.0, 1.0 + math.pi / 2, 90, 0.2)),
    ("near_circle", arc(100.0, 900.0, 33.0, 32.5, 0.0, 0.0, 2 * math.pi, 200, 0.4)),
    ("elongated", arc(1000.0, 600.0, 300.0, 25.0, 2.5, 0.0, 2 * math.pi, 500, 0.5)),
    ("small", arc(50.2, 40.9, 6.0, 4.0, 0.9, 0.0, 2 * math.pi, 40, 0.1)),
    ("exact", arc(256.0, 256.0, 100.0, 50.0, 0.25, 0.0, 2 * math.pi, 64, 0.0)),
]

out = []
for name, pts in cases:
    (cx, cy), (w, h), ang = cv2.fitEllipseDirect(pts)
    out.append({
        "name": name,
        "points": [[float(x), float(y)] for x, y in pts],
        "opencv": {"cx": cx, "cy": cy, "width": w, "height": h, "angle_deg": ang},
    })

path = os.path.join(os.path.dirname(__file__), "..", "crates", "vision", "tests", "fixtures", "fit_direct_opencv.json")
with open(path, "w") as f:
    json.dump({"opencv_version": cv2.__version__, "cases": out}, f, indent=1)
print("wrote", os.path.normpath(path), "with", len(out), "cases from OpenCV", cv2.__version__)
