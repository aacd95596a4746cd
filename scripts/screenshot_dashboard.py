"""Screenshot of a recording in the Rerun web viewer, with headless Chromium (docs' images).

    python scripts/screenshot_dashboard.py uvs-demo.rrd docs/lab-dashboard.jpg [--wait 60]

Serves the .rrd with the rerun CLI on 127.0.0.1 (free ports), opens the web viewer in headless
Chromium (SwiftShader WebGL) driven over the DevTools protocol (tornado's websocket client),
waits for the viewer to load, and writes the screenshot (.jpg or .png). Needs ``chromium``.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_http(url: str, timeout: float = 30.0) -> bytes:
    t0 = time.monotonic()
    while True:
        try:
            with urllib.request.urlopen(url, timeout=2) as r:
                return r.read()
        except OSError:
            if time.monotonic() - t0 > timeout:
                raise
            time.sleep(0.3)


def _cdp_screenshot(ws_url: str, page_url: str, wait: float, size, fmt: str) -> bytes:
    from tornado.ioloop import IOLoop
    from tornado.websocket import websocket_connect

    async def run() -> bytes:
        ws = await websocket_connect(ws_url, max_message_size=256 * 1024 * 1024)
        n = 0

        async def call(method, **params):
            nonlocal n
            n += 1
            ws.write_message(json.dumps({"id": n, "method": method, "params": params}))
            while True:
                msg = json.loads(await ws.read_message())
                if msg.get("id") == n:
                    return msg.get("result", {})

        w, h = size
        await call("Emulation.setDeviceMetricsOverride", width=w, height=h, deviceScaleFactor=1,
                   mobile=False)  # fmt: skip
        await call("Page.navigate", url=page_url)
        end = time.monotonic() + wait
        while time.monotonic() < end:
            await call("Runtime.evaluate", expression="1")  # keep the session alive
            time.sleep(1.0)
        shot = await call("Page.captureScreenshot", format=fmt, quality=90)
        ws.close()
        return base64.b64decode(shot["data"])

    return IOLoop.current().run_sync(run)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("rrd")
    ap.add_argument("out")
    ap.add_argument("--wait", type=float, default=60.0, help="seconds for the viewer to load")
    ap.add_argument("--size", default="1600x1000")
    args = ap.parse_args()
    from uvs.viz.dashboard import _rerun_cli

    grpc, web, dbg = _free_port(), _free_port(), _free_port()
    server = subprocess.Popen(
        [*_rerun_cli(), "--serve-web", "--bind", "127.0.0.1", "--port", str(grpc),
         "--web-viewer-port", str(web), args.rrd],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )  # fmt: skip
    profile = tempfile.mkdtemp(prefix="uvs-chromium-")
    chrome = subprocess.Popen(
        [shutil.which("chromium") or "chromium", "--headless=new", "--no-sandbox",
         "--use-angle=swiftshader", "--enable-unsafe-swiftshader", f"--user-data-dir={profile}",
         "--remote-debugging-address=127.0.0.1", f"--remote-debugging-port={dbg}", "about:blank"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )  # fmt: skip
    try:
        _wait_http(f"http://127.0.0.1:{web}/")
        targets = json.loads(_wait_http(f"http://127.0.0.1:{dbg}/json"))
        ws_url = next(t["webSocketDebuggerUrl"] for t in targets if t["type"] == "page")
        url = f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
        w, h = (int(x) for x in args.size.split("x"))
        fmt = "jpeg" if args.out.lower().endswith((".jpg", ".jpeg")) else "png"
        Path(args.out).write_bytes(_cdp_screenshot(ws_url, url, args.wait, (w, h), fmt))
        print(args.out)
    finally:
        for p in (chrome, server):
            os.killpg(p.pid, signal.SIGTERM)
            p.wait(timeout=10)
        shutil.rmtree(profile, ignore_errors=True)


if __name__ == "__main__":
    main()
