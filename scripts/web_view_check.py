#!/usr/bin/env python3
"""The operator's web view in a real browser: starts `binpick demo` with its web view, waits for
the first capture, loads the page in headless Chromium (Debian's `chromium` package) and checks
what it drew — the capture's number, a score label per located part on the image, the table
of located parts, the pick statistics, the stage-time plot, the journal — in the DOM, and that
the screenshot shows the capture (many colours where the image is, not a blank page).

    apt-get install -y chromium
    cargo build --release -p binpick
    python3 scripts/web_view_check.py [--binpick target/release/binpick] [--out /tmp/web-view]

Standard library only. Exit status 0 when every check passes; the DOM and the screenshot are
left in --out.
"""

import argparse
import html.parser
import json
import os
import socket
import struct
import subprocess
import sys
import time
import urllib.request
import zlib


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def get_json(url):
    with urllib.request.urlopen(url, timeout=5) as r:
        return json.load(r)


class Dom(html.parser.HTMLParser):
    """Text by element id, the score labels, the table rows and the plot's lines."""

    def __init__(self):
        super().__init__()
        self.by_id, self.stack, self.scores, self.rows, self.lines, self.stats = {}, [], [], 0, 0, {}
        self._in_score = False
        self._dd_key = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.stack.append(a.get("id"))
        if tag == "text" and a.get("class") == "score":
            self._in_score = True
        if tag == "tr" and "objects" in self.stack:
            self.rows += 1
        if tag == "polyline" and len(a.get("points", "").split()) >= 1:
            self.lines += 1
        if tag == "dd":
            self._dd_key = a.get("data-key")

    def handle_endtag(self, tag):
        if self.stack:
            self.stack.pop()
        if tag == "text":
            self._in_score = False
        if tag == "dd":
            self._dd_key = None

    def handle_data(self, data):
        for i in self.stack:
            if i:
                self.by_id[i] = self.by_id.get(i, "") + data
        if self._in_score:
            self.scores.append(data)
        if self._dd_key:
            self.stats[self._dd_key] = data


def png_pixels(path):
    """Width, height and rows of RGB(A) bytes of an 8-bit PNG (Chromium's screenshots)."""
    data = open(path, "rb").read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    pos, idat, w, h, ctype = 8, b"", 0, 0, 0
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            w, h, depth, ctype = struct.unpack(">IIBB", body[:10])
            assert depth == 8 and ctype in (2, 6), f"PNG colour type {ctype}, depth {depth}"
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    bpp = 3 if ctype == 2 else 4
    raw = zlib.decompress(idat)
    stride, rows, prev = w * bpp, [], bytearray(w * bpp)
    for y in range(h):
        f, line = raw[y * (stride + 1)], bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for x in range(stride):
            a = line[x - bpp] if x >= bpp else 0
            b, c = prev[x], prev[x - bpp] if x >= bpp else 0
            if f == 1:
                line[x] = (line[x] + a) & 255
            elif f == 2:
                line[x] = (line[x] + b) & 255
            elif f == 3:
                line[x] = (line[x] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[x] = (line[x] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        rows.append(line)
        prev = line
    return w, h, bpp, rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--binpick", default="target/release/binpick")
    ap.add_argument("--chromium", default="chromium")
    ap.add_argument("--out", default="/tmp/web-view")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    demo = subprocess.Popen(
        [a.binpick, "demo", "--bins", "2", "--out", os.path.join(a.out, "demo-report"),
         "--web", f"127.0.0.1:{port}", "--web-linger", "15"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    failures = []
    try:
        start = time.time()
        capture = None
        while time.time() - start < 120:
            try:
                capture = get_json(base + "/api/capture")
                if capture:
                    break
            except OSError:
                pass
            time.sleep(0.2)
        if not capture:
            sys.exit("no capture within 120 s")
        print(f"first capture on the page {time.time() - start:.1f} s after the start: capture {capture['capture']}, "
              f"{capture['found']} found")
        common = [a.chromium, "--headless=new", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                  "--window-size=1400,1000", "--virtual-time-budget=3000"]
        shot = os.path.join(a.out, "web-view.png")
        # Both return once the page has settled (its event stream ends when the demo stops).
        dom_p = subprocess.Popen(common + ["--dump-dom", base + "/"], stdout=subprocess.PIPE,
                                 stderr=subprocess.DEVNULL, text=True)
        shot_p = subprocess.Popen(common + [f"--screenshot={shot}", base + "/"], stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL)
        dom_text, _ = dom_p.communicate(timeout=180)
        shot_p.wait(timeout=180)
        open(os.path.join(a.out, "dom.html"), "w").write(dom_text)
        d = Dom()
        d.feed(dom_text)
        cap = d.by_id.get("capture-id", "").strip()
        checks = [
            ("the capture's number is shown", cap.isdigit() and int(cap) >= 1),
            ("a score label on the image per located part", len(d.scores) >= 1
             and all(0.0 <= float(s) <= 1.0 for s in d.scores)),
            ("the table of located parts has rows", d.rows >= 1),
            ("the statistics count attempts", d.stats.get("attempts", "0").isdigit()
             and int(d.stats.get("attempts", "0")) >= 1),
            ("the stage-time plot has its four lines", d.lines >= 4),
            ("the journal has entries", len(d.by_id.get("journal", "").strip()) > 0),
            ("the stage is named", d.by_id.get("stage", "").strip() in
             ("idle", "perceive", "next_object", "execute", "verify")),
        ]
        w, h, bpp, rows = png_pixels(shot)
        # The capture image's area (left two thirds, below the header): a depth picture or belt
        # photograph has many grey levels; a page without it has a handful of flat colours.
        colours = set()
        for y in range(80, min(h, 700), 7):
            row = rows[y]
            for x in range(40, int(w * 0.6), 7):
                colours.add(bytes(row[x * bpp:x * bpp + 3]))
        checks.append((f"the screenshot shows the capture ({len(colours)} colours in its area)", len(colours) > 40))
        for name, ok in checks:
            print(("ok   " if ok else "FAIL ") + name)
            if not ok:
                failures.append(name)
        print(f"DOM: capture {cap}, {len(d.scores)} score labels, {d.rows} rows, attempts {d.stats.get('attempts')}; "
              f"screenshot {w}x{h} in {shot}")
    finally:
        demo.terminate()
        try:
            demo.wait(timeout=10)
        except subprocess.TimeoutExpired:
            demo.kill()
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
