#!/usr/bin/env python3
"""The operator's web view in a real browser: starts `binpick demo` with its web view, waits for
the first capture, loads the page in headless Chromium (Debian's `chromium` package) and checks
what it drew — the capture's number, a score label per located part on the image, the table
of located parts, the pick statistics, the stage-time plot, the journal — in the DOM, and that
the screenshot shows the capture (many colours where the image is, not a blank page).

Before that, one browser watches the running demo for `--alone` captures (default 10), then
`--browsers N` in all (default 20, one headless Chromium each) watch it until it stops
capturing. Each page says, through the DevTools protocol, how long after its end every capture
was on it (the page measures from the capture's end time to its picture's `load`;
`window.binpickShown`). Checks: the lone browser showed every capture within 200 ms of its end,
and each of the N showed every capture made while they watched. Their delays are printed, not
checked: here the browsers share the cell's CPU cores, which a plant's browsers do not.

    apt-get install -y chromium
    cargo build --release -p binpick
    python3 scripts/web_view_check.py [--binpick target/release/binpick] [--out /tmp/web-view] [--browsers 20]

Standard library only. Exit status 0 when every check passes; the DOM and the screenshot are
left in --out.
"""

import argparse
import base64
import html.parser
import json
import os
import shutil
import socket
import statistics
import struct
import subprocess
import sys
import tempfile
import time
import urllib.parse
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


class DevTools:
    """One page's DevTools WebSocket (RFC 6455, text frames only): enough to evaluate a script."""

    def __init__(self, ws_url):
        u = urllib.parse.urlparse(ws_url)
        self.sock = socket.create_connection((u.hostname, u.port), timeout=10)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f"GET {u.path} HTTP/1.1\r\nHost: {u.hostname}:{u.port}\r\nUpgrade: websocket\r\n"
                           f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = self.sock.recv(1)
            if not chunk:
                raise OSError("DevTools closed the connection")
            head += chunk
        if b" 101 " not in head.split(b"\r\n")[0]:
            raise OSError(f"DevTools refused the WebSocket: {head[:80]!r}")
        self.next_id = 0

    def _exact(self, n):
        data = b""
        while len(data) < n:
            chunk = self.sock.recv(n - len(data))
            if not chunk:
                raise OSError("DevTools closed the connection")
            data += chunk
        return data

    def _send(self, text):
        payload, mask = text.encode(), os.urandom(4)
        n = len(payload)
        head = bytes([0x81]) + (bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + struct.pack(">H", n)
                                if n < 65536 else bytes([0x80 | 127]) + struct.pack(">Q", n))
        self.sock.sendall(head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))

    def _recv(self):
        message = b""
        while True:
            b0, b1 = self._exact(2)
            n = b1 & 0x7F
            if n == 126:
                n = struct.unpack(">H", self._exact(2))[0]
            elif n == 127:
                n = struct.unpack(">Q", self._exact(8))[0]
            payload = self._exact(n)
            if b0 & 0x0F in (0x1, 0x0):
                message += payload
                if b0 & 0x80:
                    return json.loads(message)

    def evaluate(self, expression):
        self.next_id += 1
        self._send(json.dumps({"id": self.next_id, "method": "Runtime.evaluate",
                               "params": {"expression": expression, "returnByValue": True}}))
        while True:
            m = self._recv()
            if m.get("id") == self.next_id:
                return m.get("result", {}).get("result", {}).get("value")


def open_browser(a):
    """A headless Chromium with its own profile and a DevTools port: (process, profile, DevTools URL)."""
    profile = tempfile.mkdtemp(prefix="binpick-chromium-")
    browser = subprocess.Popen([a.chromium, "--headless=new", "--no-sandbox", "--disable-gpu",
                                "--remote-debugging-port=0", f"--user-data-dir={profile}", "about:blank"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    port_file, start = os.path.join(profile, "DevToolsActivePort"), time.time()
    while not os.path.exists(port_file) or not open(port_file).read().strip():
        if time.time() - start > 60:
            sys.exit("Chromium did not open its DevTools port within 60 s")
        time.sleep(0.1)
    return browser, profile, f"http://127.0.0.1:{open(port_file).read().split()[0]}"


def shown_latencies(a, base, demo):
    """One browser watches the demo for `a.alone` captures, then `a.browsers - 1` more join (one
    Chromium each) and all watch until the demo has stopped capturing. A page's captures are
    `{"capture", "ms", "event_ms"}`: how long after its end its event arrived and its picture was
    on the page (`ms` null when a newer capture came first). Returns the first page's captures
    while alone, each page's while all watched, and how many captures the cell made then.

    One browser opens at most six connections to a host over HTTP/1.1 and each page's event
    stream holds one, so watchers are separate browsers, as they are in a plant."""
    browsers, pages = [], []

    def watch(browser):
        _, _, devtools = browser
        req = urllib.request.Request(devtools + "/json/new?" + urllib.parse.quote(base + "/", safe=":/"),
                                     method="PUT")
        with urllib.request.urlopen(req, timeout=10) as r:
            pages.append(DevTools(json.load(r)["webSocketDebuggerUrl"]))

    def captures():
        return get_json(base + "/api/stats")["captures"]

    try:
        browsers.append(open_browser(a))
        watch(browsers[0])
        time.sleep(2)  # the page loads and connects
        count = "window.binpickShown.length"
        alone_from, alone_at = captures(), pages[0].evaluate(count)
        while captures() < alone_from + a.alone and demo.poll() is None:
            time.sleep(0.2)
        alone_to = pages[0].evaluate(count)
        others = [open_browser(a) for _ in range(a.browsers - 1)]
        browsers += others
        for b in others:
            watch(b)
        start = time.time()  # until every page is connected
        while not all(p.evaluate("document.getElementById('live').className") == "on" for p in pages):
            if time.time() - start > 60:
                sys.exit("the pages did not connect within 60 s")
            time.sleep(0.2)
        # All watch until the demo's capture count stops moving for 5 s.
        first, at = captures(), [p.evaluate(count) for p in pages]
        last, still = None, time.time()
        while time.time() - still < 5 and demo.poll() is None:
            count = captures()
            if count != last:
                last, still = count, time.time()
            time.sleep(0.5)
        shown = [json.loads(p.evaluate("JSON.stringify(window.binpickShown)") or "[]") for p in pages]
        return shown[0][alone_at:alone_to], [page[i:] for page, i in zip(shown, at)], (last or first) - first
    finally:
        for browser, profile, _ in browsers:
            browser.terminate()
        for browser, profile, _ in browsers:
            try:
                browser.wait(timeout=10)
            except subprocess.TimeoutExpired:
                browser.kill()
            shutil.rmtree(profile, ignore_errors=True)


def latency_checks(a, alone, together, made):
    """The checks on what the pages measured: (name, ok) pairs."""
    def line(what, entries):
        ms = [e["ms"] for e in entries if e["ms"] is not None]
        if not ms:
            return f"{what}: none shown"
        return (f"{what}: {len(entries)} captures arrived, {len(ms)} drawn "
                f"{statistics.median(ms):.0f} ms after the capture's end (median), {max(ms)} ms at most "
                f"(the others had a newer one before their picture loaded); "
                f"their event {statistics.median(e['event_ms'] for e in entries):.0f} ms (median)")

    print(line("one browser", alone))
    print(line(f"{a.browsers} browsers on this machine", [e for page in together for e in page]))
    return [
        (f"one browser draws each capture within 200 ms of its end ({len(alone)} captures)",
         len(alone) >= 1 and all(e["ms"] is not None and e["ms"] < 200 for e in alone)),
        (f"each of {a.browsers} browsers hears of every capture made while they watched ({made})",
         made >= 1 and all(len(page) == made for page in together)),
    ]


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
    ap.add_argument("--browsers", type=int, default=20, help="browsers watching the demo at once (0: none)")
    ap.add_argument("--alone", type=int, default=10, help="captures the first browser watches alone")
    ap.add_argument("--bins", type=int, default=4, help="bins the demo picks")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    demo = subprocess.Popen(
        [a.binpick, "demo", "--bins", str(a.bins), "--out", os.path.join(a.out, "demo-report"),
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
        if a.browsers:
            for name, ok in latency_checks(a, *shown_latencies(a, base, demo)):
                print(("ok   " if ok else "FAIL ") + name)
                if not ok:
                    failures.append(name)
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
