#!/usr/bin/env python3
"""binpick's rerun recordings read back by rerun's own reader: runs `binpick demo --rerun`
(a bin of gears and a belt of pistons), opens the `.rrd` with the rerun SDK for Python and
checks it against the demo's report.json, capture by capture:

- every capture of the report is in the recording, in order, with its stage times and counts;
- a bin capture has its scan as a cloud (at most 100 000 points), as many located poses as the
  report found parts, each on the scan (a scan point within the part's radius of its origin),
  the part's mesh, a label per part, and the gripper's boxes at the grasp handed out (none
  when nothing had a grasp), the gripper next to the first part;
- a belt capture has its ellipses, a point per piston found and the pistons on the belt, and
  the first one after a bin clears the bin's scan, parts, labels, gripper and grasps;
- every capture has the camera's pinhole and the overlay picture.

    cargo build --release -p binpick --features rerun
    python3 -m venv /tmp/rrvenv && /tmp/rrvenv/bin/pip install 'rerun-sdk==0.36.*'
    /tmp/rrvenv/bin/python scripts/rerun_check.py [--binpick target/release/binpick] [--out /tmp/rerun-check]

It also runs the same demo without a recording and prints both runs' capture times (the
recording is written on its own thread: the captures should not be slower). Exit status 0
when every check passes.
"""

import argparse
import json
import os
import subprocess
import sys
import time
from collections import defaultdict

import numpy as np
from rerun.experimental import RrdReader


def run_demo(binpick, out, rrd, seed, count):
    args = [binpick, "demo", "--count", str(count), "--seed", str(seed), "--overlays", "0", "--no-web",
            "--out", out]
    if rrd:
        args += ["--rerun", rrd]
    t = time.time()
    p = subprocess.run(args, capture_output=True, text=True)
    wall = time.time() - t
    if p.returncode != 0:
        sys.exit(f"binpick demo failed ({p.returncode}):\n{p.stderr}")
    with open(os.path.join(out, "report.json")) as f:
        return json.load(f), wall, p.stdout


def read_rows(path):
    """entity -> component column -> [(capture, value)] over every chunk, by capture."""
    rows = defaultdict(lambda: defaultdict(list))
    store = RrdReader(path).stream().collect()
    for chunk in store.stream():
        rb = chunk.to_record_batch()
        names = rb.schema.names
        if "capture" not in names:
            continue
        caps = rb.column(names.index("capture")).to_pylist()
        for name in names:
            if ":" not in name:
                continue
            for cap, v in zip(caps, rb.column(names.index(name)).to_pylist()):
                if v is not None:
                    rows[chunk.entity_path][name].append((cap, v))
    for e in rows.values():
        for col in e.values():
            col.sort(key=lambda r: r[0])
    return rows


def at(rows, entity, column, capture):
    """The value logged at `capture` (the last one if several), or None."""
    vals = [v for c, v in rows.get(entity, {}).get(column, []) if c == capture]
    return vals[-1] if vals else None


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--binpick", default="target/release/binpick")
    ap.add_argument("--out", default="/tmp/rerun-check")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--count", type=int, default=8)
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    rrd = os.path.join(a.out, "demo.rrd")
    if os.path.exists(rrd):
        os.remove(rrd)
    plain, plain_wall, _ = run_demo(a.binpick, os.path.join(a.out, "plain"), None, a.seed, a.count)
    report, wall, stdout = run_demo(a.binpick, os.path.join(a.out, "recorded"), rrd, a.seed, a.count)
    failures = []

    def check(ok, what):
        if not ok:
            failures.append(what)

    check(os.path.isfile(rrd) and not os.path.exists(rrd + ".partial"), "the file has its name, no .partial left")
    rows = read_rows(rrd)
    caps = report["captures"]
    check("recording:" in stdout, "the summary names the recording")
    totals = rows["/times/total_ms"]["Scalars:scalars"]
    check(len(totals) == len(caps), f"{len(totals)} captures recorded, the report has {len(caps)}")
    diameter = 0.070  # binpick's gear
    n_points, n_checked = [], 0
    for k, c in enumerate(caps, start=1):
        t = at(rows, "/times/total_ms", "Scalars:scalars", k)
        check(t is not None and abs(t[0] - c["times"]["total_ms"]) < 1e-6, f"capture {k}: total time {t} vs {c['times']}")
        found = at(rows, "/counts/found", "Scalars:scalars", k)
        check(found is not None and found[0] == c["found"], f"capture {k}: found {found} vs {c['found']}")
        check(at(rows, "/world/camera/image", "Pinhole:image_from_camera", k) is not None, f"capture {k}: pinhole")
        check(at(rows, "/world/camera/image", "EncodedImage:blob", k) is not None, f"capture {k}: overlay")
        if c["cell"] == "bin":
            scan = np.array(at(rows, "/world/camera/scan", "Points3D:positions", k) or [])
            n_points.append(len(scan))
            check(0 < len(scan) <= 100_000, f"capture {k}: {len(scan)} scan points")
            poses = []
            for group in ("first", "with_grasp", "without_grasp"):
                tr = at(rows, f"/world/camera/located/{group}", "InstancePoses3D:translations", k) or []
                mesh = at(rows, f"/world/camera/located/{group}", "Mesh3D:vertex_positions", k) or []
                check((len(tr) > 0) == (len(mesh) > 0), f"capture {k}: {group}: a mesh when poses")
                poses += tr
            check(len(poses) == c["found"], f"capture {k}: {len(poses)} poses vs {c['found']} found")
            labels = at(rows, "/world/camera/labels", "Points3D:labels", k) or []
            check(len(labels) == c["found"], f"capture {k}: {len(labels)} labels")
            for p in poses:
                d = np.min(np.linalg.norm(scan - np.array(p), axis=1)) if len(scan) else 1e9
                check(d < diameter / 2, f"capture {k}: a located part {d * 1e3:.1f} mm from the scan")
                n_checked += 1
            boxes = at(rows, "/world/camera/gripper/boxes", "Boxes3D:half_sizes", k) or []
            check((len(boxes) > 0) == (c["pickable"] > 0), f"capture {k}: {len(boxes)} gripper boxes, {c['pickable']} pickable")
            first = at(rows, "/world/camera/located/first", "InstancePoses3D:translations", k) or []
            tcp = at(rows, "/world/camera/gripper", "Transform3D:translation", k)
            if first and tcp is not None:
                d = np.linalg.norm(np.array(first[0]) - np.array(tcp))
                check(d < diameter, f"capture {k}: the gripper {d * 1e3:.0f} mm from the first part")
        else:
            # The bin's entities go when the belt's captures begin.
            if k > 1 and caps[k - 2]["cell"] == "bin":
                for e in ("scan", "located", "labels", "gripper", "grasps"):
                    cleared = at(rows, f"/world/camera/{e}", "Clear:is_recursive", k)
                    check(cleared == [True], f"capture {k}: /world/camera/{e} cleared ({cleared})")
            strips = at(rows, "/world/camera/image/ellipses", "LineStrips2D:strips", k) or []
            pistons = at(rows, "/world/camera/image/pistons", "Points2D:positions", k) or []
            on_belt = at(rows, "/world/camera/belt/pistons", "Points3D:positions", k) or []
            check(len(pistons) == c["found"] and len(on_belt) == c["found"], f"capture {k}: {len(pistons)} pistons")
            check(len(strips) >= c["found"], f"capture {k}: {len(strips)} ellipses for {c['found']} pistons")
    journal = rows["/journal"]["TextLog:text"]
    check(any("handed out" in str(v) for _, v in journal), "the journal has the objects handed out")

    def med(r):
        v = sorted(c["times"]["total_ms"] for c in r["captures"])
        return v[len(v) // 2]

    size = os.path.getsize(rrd)
    print(f"recording: {rrd}, {size / 1e6:.1f} MB, {len(totals)} captures "
          f"({sum(c['cell'] == 'bin' for c in caps)} bin, {sum(c['cell'] == 'belt' for c in caps)} belt), "
          f"{len(rows)} entities; scan clouds {min(n_points, default=0)}-{max(n_points, default=0)} points; "
          f"{n_checked} located parts checked on their scan")
    print(f"capture time median: {med(plain):.0f} ms without the recording, {med(report):.0f} ms with; "
          f"demo wall {plain_wall:.1f} s without, {wall:.1f} s with")
    for f in failures:
        print("FAIL:", f)
    print("all checks passed" if not failures else f"{len(failures)} checks failed")
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
