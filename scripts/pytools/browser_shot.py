#!/usr/bin/env python3
"""Open a page in headless Chromium over its DevTools protocol and take a screenshot.

Chromium runs with SwiftShader (software WebGL, for the Rerun web viewer), bound to 127.0.0.1
(its DevTools port is chosen by Chromium and read from DevToolsActivePort). The page is opened
in a new tab; then, every --every-s seconds of real time until --wait-s, a screenshot is taken
and its pixels counted: it stops early once each colour of --until-colors covers at least
--min-pixels pixels (within a small distance in RGB) — inside --region when one is given.
The colours of --count-colors are counted too, not waited for. Optionally a JavaScript expression is evaluated on the page at the end (--eval). Prints one
JSON object:

  {"ok": bool (every wanted colour found), "elapsed_s", "width", "height",
   "distinct_colors" (after quantizing to 16 levels per channel), "color_pixels": {hex: count}
   (the whole screen), "region_pixels": {hex: count} (inside --region, else null),
   "eval": value or null, "png": path}

Usage: browser_shot.py URL OUT.png [--wait-s 60] [--every-s 3] [--size 1600x900]
                      [--until-colors 1f77b4,ff7f0e] [--min-pixels 50] [--eval JS]
                      [--region X0,Y0,X1,Y1] [--count-colors HEX,…] [--port P]
       browser_shot.py --serve [--size 1600x900]
--serve starts one Chromium, prints {"port": P} and keeps it until its standard input closes
(the test process that started it ends): then Chromium is stopped. --port P takes the
screenshot in that Chromium (a tab of its own, closed after) instead of starting one.
Needs `chromium` on PATH (scripts/setup-test-tools.sh installs it) and the venv's websocket-client
and Pillow.
"""

import argparse
import base64
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import urllib.request

import websocket
from PIL import Image


def chromium_binary():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    sys.exit("browser_shot: no chromium on PATH (run scripts/setup-test-tools.sh as root)")


def start_chromium(profile, size):
    width, height = size
    args = [
        chromium_binary(),
        "--headless=new",
        "--no-sandbox",
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        "--remote-debugging-address=127.0.0.1",
        "--remote-debugging-port=0",
        f"--user-data-dir={profile}",
        f"--window-size={width},{height}",
        "--no-first-run",
        "--no-default-browser-check",
        "--hide-scrollbars",
        "about:blank",
    ]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    port_file = os.path.join(profile, "DevToolsActivePort")
    deadline = time.time() + 30
    while time.time() < deadline:
        if os.path.exists(port_file):
            with open(port_file) as f:
                first = f.readline().strip()
            if first:
                return proc, int(first)
        if proc.poll() is not None:
            sys.exit(f"browser_shot: chromium exited with {proc.returncode}")
        time.sleep(0.1)
    proc.kill()
    sys.exit("browser_shot: chromium did not open its DevTools port within 30 s")


class Page:
    """A tab of its own, over a DevTools websocket; closed by close()."""

    def __init__(self, port):
        self.port = port
        request = urllib.request.Request(
            f"http://127.0.0.1:{port}/json/new?about:blank", method="PUT"
        )
        with urllib.request.urlopen(request, timeout=30) as r:
            target = json.load(r)
        self.target_id = target["id"]
        self.ws = websocket.create_connection(
            target["webSocketDebuggerUrl"], suppress_origin=True, timeout=60
        )
        self.next_id = 0

    def close(self):
        self.ws.close()
        with urllib.request.urlopen(
            f"http://127.0.0.1:{self.port}/json/close/{self.target_id}", timeout=30
        ):
            pass

    def call(self, method, **params):
        self.next_id += 1
        self.ws.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == self.next_id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})


def hex_rgb(text):
    text = text.strip().lstrip("#")
    return tuple(int(text[i : i + 2], 16) for i in (0, 2, 4))


def histogram(image):
    """(count, (r, g, b)) of every colour of the image (counted by Pillow, in C)."""
    return image.getcolors(image.width * image.height)


def count_colors(hist, colors):
    counts = {}
    for color in colors:
        cr, cg, cb = hex_rgb(color)
        counts[color] = sum(
            n for n, (r, g, b) in hist if abs(r - cr) + abs(g - cg) + abs(b - cb) <= 40
        )
    return counts


def analyse(png, colors, region):
    image = Image.open(io.BytesIO(png)).convert("RGB")
    hist = histogram(image)
    quantized = {(r >> 4, g >> 4, b >> 4) for _, (r, g, b) in hist}
    counts = count_colors(hist, colors)
    region_counts = None
    if region:
        region_counts = count_colors(histogram(image.crop(region)), colors)
    return image.size, len(quantized), counts, region_counts


def serve(size):
    """One Chromium for many screenshots, until standard input closes."""
    profile = tempfile.mkdtemp(prefix="browser-shot-")
    proc, port = start_chromium(profile, size)
    try:
        print(json.dumps({"port": port}), flush=True)
        sys.stdin.read()
    finally:
        proc.kill()
        proc.wait()
        shutil.rmtree(profile, ignore_errors=True)
    return 0


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("url", nargs="?")
    parser.add_argument("out", nargs="?")
    parser.add_argument("--serve", action="store_true")
    parser.add_argument("--port", type=int)
    parser.add_argument("--wait-s", type=float, default=60.0)
    parser.add_argument("--every-s", type=float, default=3.0)
    parser.add_argument("--size", default="1600x900")
    parser.add_argument("--until-colors", default="")
    parser.add_argument("--min-pixels", type=int, default=50)
    parser.add_argument("--count-colors", default="")
    parser.add_argument("--region")
    parser.add_argument("--eval", dest="expression")
    args = parser.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    if args.serve:
        return serve(size)
    if not (args.url and args.out):
        parser.error("URL and OUT.png are needed")
    colors = [c for c in args.until_colors.split(",") if c]
    counted = [c for c in args.count_colors.split(",") if c]
    region = tuple(int(v) for v in args.region.split(",")) if args.region else None

    started = time.time()
    proc, profile, port = None, None, args.port
    if port is None:
        profile = tempfile.mkdtemp(prefix="browser-shot-")
        proc, port = start_chromium(profile, size)
    page = None
    try:
        page = Page(port)
        page.call("Page.enable")
        page.call(
            "Emulation.setDeviceMetricsOverride",
            width=size[0],
            height=size[1],
            deviceScaleFactor=1,
            mobile=False,
        )
        page.call("Page.navigate", url=args.url)
        while True:
            time.sleep(args.every_s)
            png = base64.b64decode(page.call("Page.captureScreenshot", format="png")["data"])
            (width, height), distinct, counts, region_counts = analyse(
                png, colors + counted, region
            )
            wanted = region_counts if region else counts
            ok = all(wanted[c] >= args.min_pixels for c in colors)
            if ok or time.time() - started > args.wait_s:
                break
        value = None
        if args.expression:
            result = page.call("Runtime.evaluate", expression=args.expression, returnByValue=True)
            value = result.get("result", {}).get("value")
        with open(args.out, "wb") as f:
            f.write(png)
    finally:
        if page is not None:
            page.close()
        if proc is not None:
            proc.kill()
            proc.wait()
            shutil.rmtree(profile, ignore_errors=True)
    json.dump(
        {
            "ok": ok,
            "elapsed_s": round(time.time() - started, 1),
            "width": width,
            "height": height,
            "distinct_colors": distinct,
            "color_pixels": counts,
            "region_pixels": region_counts,
            "eval": value,
            "png": args.out,
        },
        sys.stdout,
    )
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
