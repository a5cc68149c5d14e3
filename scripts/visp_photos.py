#!/usr/bin/env python3
"""A development set of real photographs of dots: binpick beside OpenCV's EdgeDrawing by the
ellipses' size and shape.

The photographs come from Debian's `visp-images-data` package (version 3.5.0-1: the
reference images of ViSP, the visual servoing platform; Inria, GPL-2). They are not copied
into binpick's tree; this script takes them from the package:
- `calibration/grid36-0{1..4}.pgm`: a printed 6x6 grid of black dots on white paper, seen
  from four viewpoints through a 640x480 camera (144 dots, semi-minor axes 15-22 px, turned
  up to about 35 degrees);
- `cube/image.00{00,10,...,70}.pgm`: a black cube with 12 white dots on its face, moved in
  front of a collage of comic pages (384x288; dots of 3-6 px in semi-minor axis, in clutter);
- `mire-2/image.0{001,051,...,451}.pgm`: a black plate with four white dots and one white
  disc, seen obliquely from a moving camera (384x288; b/a down to about 0.4).

Truth, independent of binpick: each dot is seeded by a connected component of OpenCV's
adaptive threshold whose contour OpenCV's `fitEllipse` follows, then refitted to sub-pixel:
the dot's window is upsampled 4x (cubic), thresholded halfway between the dot's own grey level
and its surround's (medians inside and in a ring outside the seed), and the component's
contour is fitted by `cv2.fitEllipse`. A dot counts when its surround is plain (the ring's
spread under a quarter of the contrast: a dot of the pattern, not a blob of the clutter), its
contrast is at least 40 grey levels, and it lies wholly inside the image; other seeds are
"don't care". In the mire-2 frames the toy alien at the bottom right (its head and eyes are
ellipses too, but no dots of the pattern) is not scored: detections there are neither right
nor wrong. The truth is written to scripts/visp_truth/ (the JSON files only)
with a review overlay per photograph (counting ellipses red, don't care blue), which was
checked by eye: `--review DIR`.

    apt-get download visp-images-data && dpkg -x visp-images-data_3.5.0-1_all.deb /tmp/visp
    pip install opencv-contrib-python-headless numpy
    python3 scripts/visp_photos.py --visp /tmp/visp --truth     # (re)make the truth
    cargo build --release -p binpick
    python3 scripts/visp_photos.py --visp /tmp/visp             # score binpick and EdgeDrawing

With `--bars N`, N bars are painted over each photograph (a seeded random grey, 0.2-0.5 of a
dot's semi-minor axis wide, antialiased, each laid through the centre of a random counting dot
at a random angle): every such rim is cut into two arcs of under half its perimeter, which no
single curve passes, so grouping decides. A dot counts then only while at most 30 % of its
rim is hidden; `BINPICK_ARGS=--no-grouping` makes every binpick candidate a single curve.
Real photographs with painted occluders, not photographs of occluded dots.

Scoring as in scripts/compare_detectors.py (greedy matching at IoU >= 0.8); recall per band
of the semi-minor axis b (px) and of b/a; time: median of 15 runs per photograph, one thread.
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

TRUTH = os.path.join(os.path.dirname(os.path.abspath(__file__)), "visp_truth")
IMAGES = (
    [f"calibration/grid36-0{k}.pgm" for k in range(1, 5)]
    + [f"cube/image.{k:04d}.pgm" for k in range(0, 80, 10)]
    + [f"mire-2/image.{k:04d}.pgm" for k in range(1, 500, 50)]
)
# The patterns' plates, boxes (x0, y0, x1, y1) typed in by eye from the review overlays: a seed
# outside is a blob of the clutter (an eye in the comics, a galaxy, a lamp) and is don't care.
CUBE_BOX = (125, 70, 255, 195)
PLATES = {
    "mire-2/image.0001.pgm": (65, 147, 262, 286), "mire-2/image.0051.pgm": (79, 120, 270, 256),
    "mire-2/image.0101.pgm": (77, 114, 272, 265), "mire-2/image.0151.pgm": (82, 128, 274, 258),
    "mire-2/image.0201.pgm": (75, 100, 292, 215), "mire-2/image.0251.pgm": (63, 94, 287, 188),
    "mire-2/image.0301.pgm": (47, 82, 272, 211), "mire-2/image.0351.pgm": (75, 82, 270, 217),
    "mire-2/image.0401.pgm": (81, 39, 252, 157), "mire-2/image.0451.pgm": (90, 24, 254, 128),
}
# Regions not scored (detections there are neither right nor wrong, truths there don't
# care): in the mire-2 frames, the toy alien at the bottom right, whose head and eyes are
# ellipses themselves but not dots of the pattern.
IGNORE = {rel: (295, 185, 384, 288) for rel in PLATES}


def name_of(rel):
    return rel.replace("/", "_").replace(".pgm", "").replace(".", "_")


def ellipse_mask(shape, e, scale=1.0, offset=(0.0, 0.0)):
    m = np.zeros(shape, np.uint8)
    cx, cy, a, b, t = e
    box = (((cx - offset[0]) * scale, (cy - offset[1]) * scale), (2 * a * scale, 2 * b * scale), math.degrees(t))
    cv2.ellipse(m, box, 1, -1)
    return m.astype(bool)


def seeds(image):
    """Elliptical components of the adaptive threshold, dark and bright: (ellipse, polarity)."""
    out = []
    for polarity, kind in ((1, cv2.THRESH_BINARY), (-1, cv2.THRESH_BINARY_INV)):
        mask = cv2.adaptiveThreshold(image, 1, cv2.ADAPTIVE_THRESH_MEAN_C, kind, 51, -15 if polarity > 0 else 15)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        for k in range(1, n):
            x, y, w, h, area = stats[k]
            if area < 6 or area > 60000:
                continue
            comp = (labels[y:y + h, x:x + w] == k).astype(np.uint8)
            contours, _ = cv2.findContours(comp, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
            c = max(contours, key=len)
            if len(c) < 6:
                continue
            (ex, ey), (ew, eh), deg = cv2.fitEllipse(c.astype(np.float32))
            e = cd.to_ellipse(ex + x, ey + y, ew / 2, eh / 2, deg)
            # (The contour runs through the border pixels' centres, half a pixel inside.)
            if not (e[3] >= 0.75 and e[3] / e[2] >= 0.1):
                continue
            # The component fills its ellipse (a dot, not a stroke or a corner).
            box = comp.astype(bool)
            fit = ellipse_mask(box.shape, e, offset=(x, y))
            inter = np.logical_and(box, fit).sum()
            union = np.logical_or(box, fit).sum()
            # (Loosely for a few pixels, where the rasterised ellipse is coarse.)
            if union and inter / union >= (0.8 if area >= 60 else 0.6):
                out.append((e, polarity))
    return out


def refine(image, e, polarity):
    """Sub-pixel: the half-contrast contour of the dot at 4x. -> (ellipse, contrast, spread)."""
    h, w = image.shape
    cx, cy, a, b, t = e
    r = a * 2.2 + 4
    x0, y0 = int(max(0, math.floor(cx - r))), int(max(0, math.floor(cy - r)))
    x1, y1 = int(min(w, math.ceil(cx + r) + 1)), int(min(h, math.ceil(cy + r) + 1))
    win = image[y0:y1, x0:x1].astype(np.float32)
    inside = ellipse_mask(win.shape, (cx, cy, a * 0.6, b * 0.6, t), offset=(x0, y0))
    ring = ellipse_mask(win.shape, (cx, cy, a * 1.3 + 2, b * 1.3 + 2, t), offset=(x0, y0)) & ~ellipse_mask(
        win.shape, (cx, cy, a * 1.1 + 1, b * 1.1 + 1, t), offset=(x0, y0))
    if inside.sum() == 0 or ring.sum() == 0:
        return None
    fg, bg = float(np.median(win[inside])), float(np.median(win[ring]))
    contrast = (fg - bg) * polarity
    spread = float(np.subtract(*np.percentile(win[ring], [90, 10])))
    s = 4
    up = cv2.resize(win, None, fx=s, fy=s, interpolation=cv2.INTER_CUBIC)
    level = (fg + bg) / 2
    binary = ((up - level) * polarity > 0).astype(np.uint8)
    n, labels = cv2.connectedComponents(binary, connectivity=8)
    # The component under the seed's centre (resize maps x -> (x + 0.5) s - 0.5).
    px = int(round((cx - x0 + 0.5) * s - 0.5))
    py = int(round((cy - y0 + 0.5) * s - 0.5))
    if not (0 <= py < up.shape[0] and 0 <= px < up.shape[1]) or labels[py, px] == 0:
        return None
    comp = (labels == labels[py, px]).astype(np.uint8)
    contours, _ = cv2.findContours(comp, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    c = max(contours, key=len).reshape(-1, 2).astype(np.float32)
    # Back to image pixels; findContours traces pixel centres of the component's border,
    # half an upsampled pixel inside the half-contrast line.
    (ux, uy), (uw, uh), deg = cv2.fitEllipse(c)
    fx = (ux + 0.5) / s - 0.5 + x0
    fy = (uy + 0.5) / s - 0.5 + y0
    e = cd.to_ellipse(fx, fy, (uw + 1) / (2 * s), (uh + 1) / (2 * s), deg)
    return e, contrast, spread


def make_truth(image, box=None):
    out = []
    h, w = image.shape
    for e, polarity in seeds(image):
        got = refine(image, e, polarity)
        if got is None:
            continue
        f, contrast, spread = got
        hx, hy = cd.half_extents(f)
        inside = f[0] - hx >= 1 and f[1] - hy >= 1 and f[0] + hx <= w - 2 and f[1] + hy <= h - 2
        counts = inside and contrast >= 40 and spread < 0.25 * contrast and f[3] >= 1.5
        if box is not None:
            counts = counts and box[0] <= f[0] <= box[2] and box[1] <= f[1] <= box[3]
        if any(cd.iou(f, (g["cx"], g["cy"], g["a"], g["b"], g["angle"])) >= 0.5 for g in out):
            continue
        out.append({"cx": f[0], "cy": f[1], "a": f[2], "b": f[3], "angle": f[4], "score": 1.0 if counts else 0.0})
    return out


def load(visp, rel):
    path = os.path.join(visp, "usr", "share", "visp-images-data", "ViSP-images", rel)
    image = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    if image is None:
        sys.exit(f"{path}: not found (extract Debian's visp-images-data and give --visp)")
    return image


def paint_bars(image, truth, count, seed):
    """`count` bars through the centres of random counting dots -> (image, truth with dots
    more than 30 % hidden made don't care)."""
    rng = np.random.default_rng(seed)
    counting = [e for e, c in truth if c]
    if not counting:
        return image, truth
    out = image.copy()
    hidden = np.zeros(image.shape, np.uint8)
    s = 4  # the bars are drawn at 1/4 px (cv2's shift) and antialiased
    for k in rng.choice(len(counting), size=min(count, len(counting)), replace=False):
        cx, cy, a, b, _ = counting[k]
        t = rng.uniform(0, math.pi)
        half = 2.5 * a
        p0 = (cx - half * math.cos(t), cy - half * math.sin(t))
        p1 = (cx + half * math.cos(t), cy + half * math.sin(t))
        width = max(1, int(round(rng.uniform(0.2, 0.5) * b)))
        grey = int(rng.integers(0, 256))
        pts = [tuple(int(round(v * (1 << s))) for v in p) for p in (p0, p1)]
        cv2.line(out, pts[0], pts[1], grey, width, cv2.LINE_AA, s)
        cv2.line(hidden, pts[0], pts[1], 1, width, cv2.LINE_8, s)
    kept = []
    for e, c in truth:
        if c:
            n = max(int(2 * math.pi * e[2]), 16)
            tt = np.linspace(0, 2 * math.pi, n, endpoint=False)
            co, si = math.cos(e[4]), math.sin(e[4])
            x = np.clip(np.rint(e[0] + e[2] * np.cos(tt) * co - e[3] * np.sin(tt) * si).astype(int), 0, image.shape[1] - 1)
            y = np.clip(np.rint(e[1] + e[2] * np.cos(tt) * si + e[3] * np.sin(tt) * co).astype(int), 0, image.shape[0] - 1)
            c = hidden[y, x].mean() <= 0.3
        kept.append((e, c))
    return out, kept


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--visp", required=True, help="where visp-images-data_*.deb was extracted (dpkg -x)")
    ap.add_argument("--truth", action="store_true", help="(re)make the truth files")
    ap.add_argument("--review", help="with --truth: write review overlays here")
    ap.add_argument("--per-image", action="store_true")
    ap.add_argument("--bars", type=int, default=0, help="paint this many bars through dots' centres on each photograph")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    if args.truth:
        os.makedirs(TRUTH, exist_ok=True)
        for rel in IMAGES:
            image = load(args.visp, rel)
            box = CUBE_BOX if rel.startswith("cube/") else PLATES.get(rel)
            ellipses = make_truth(image, box)
            with open(os.path.join(TRUTH, name_of(rel) + ".json"), "w") as f:
                json.dump([{k: (round(v, 4) if isinstance(v, float) else v) for k, v in e.items()} for e in ellipses], f, indent=1)
            if args.review:
                os.makedirs(args.review, exist_ok=True)
                review = cv2.resize(cv2.cvtColor(image, cv2.COLOR_GRAY2BGR), None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST)
                for e in ellipses:
                    colour = (0, 0, 255) if e["score"] > 0 else (255, 0, 0)
                    box = ((e["cx"] * 2 + 0.5, e["cy"] * 2 + 0.5), (4 * e["a"], 4 * e["b"]), math.degrees(e["angle"]))
                    cv2.ellipse(review, box, colour, 1)
                cv2.imwrite(os.path.join(args.review, name_of(rel) + ".png"), review)
            counted = sum(1 for e in ellipses if e["score"] > 0)
            print(f"{rel}: {counted} ellipses, {len(ellipses) - counted} don't care")
        return
    stats = {d: cd.BandScore() for d in ("binpick", "EdgeDrawing")}
    with tempfile.TemporaryDirectory() as tmp:
        for rel in IMAGES:
            image = load(args.visp, rel)
            with open(os.path.join(TRUTH, name_of(rel) + ".json")) as f:
                truth = [((e["cx"], e["cy"], e["a"], e["b"], e["angle"]), e["score"] > 0) for e in json.load(f)]
            if args.bars:
                image, truth = paint_bars(image, truth, args.bars, seed=IMAGES.index(rel))
            path = os.path.join(tmp, name_of(rel) + ".png")
            cv2.imwrite(path, image)
            found = {"binpick": cd.binpick(path, cd.EXTRA), "EdgeDrawing": cd.edge_drawing(image)}
            if rel in IGNORE:
                x0, y0, x1, y1 = IGNORE[rel]
                keep = lambda e: not (x0 <= e[0] <= x1 and y0 <= e[1] <= y1)  # noqa: E731
                found = {d: ([e for e in ells if keep(e)], ms) for d, (ells, ms) in found.items()}
                truth = [(e, c and keep(e)) for e, c in truth]
            line, _ = cd.score_image(stats, truth, found)
            if args.per_image:
                print(f"{rel}: {sum(c for _, c in truth)} true; {line}")
    cd.print_summaries(stats, len(IMAGES), "photographs")


if __name__ == "__main__":
    main()
