"""Screenshot of the Rerun web viewer showing a recording, headless (no display needed).

    .venv/bin/python paper/screenshot_viewer.py RUN.rrd paper/rerun_viewer.png [--wait 25]

Serves RUN.rrd with ``rerun --serve-web`` on free ports, loads it in headless Chromium
(Debian's ``chromium``; WebGL on the SwiftShader software rasterizer) driven over the DevTools
protocol, waits ``--wait`` real seconds for the viewer to compile its shaders and draw, and
saves a PNG. Chromium's own ``--screenshot`` flag does not work here: it fires before the
viewer's WebAssembly has started, even with ``--virtual-time-budget``.

Measured on the 2-core build machine: a small recording draws within ~30 s; the default
recording of a paper-scale run (43 MB, ~2,500 entities) needs ``--wait 300`` before the
software-rendered viewer has ingested everything (paper/rerun_viewer.png). ``--renderer
webgpu`` (with ``--flag=--enable-unsafe-webgpu --flag=--use-webgpu-adapter=swiftshader``)
crashes the viewer: SwiftShader's WebGPU refuses its 32 MiB mapped-at-creation buffers.
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import contextlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path
from urllib.parse import quote

CHROMIUM_FLAGS = [
    "--headless", "--no-sandbox", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_http(url: str, timeout: float) -> bytes:
    t0 = time.monotonic()
    while True:
        try:
            with urllib.request.urlopen(url, timeout=2) as r:
                return r.read()
        except OSError:
            if time.monotonic() - t0 > timeout:
                raise TimeoutError(f"{url} did not answer within {timeout:.0f} s") from None
            time.sleep(0.2)


async def capture(ws_url: str, page_url: str, width: int, height: int, wait: float) -> bytes:
    from tornado.websocket import websocket_connect  # ships with the notebook extras

    ws = await websocket_connect(ws_url, max_message_size=1 << 28)
    counter = 0

    async def call(method: str, **params):
        nonlocal counter
        counter += 1
        ws.write_message(json.dumps({"id": counter, "method": method, "params": params}))
        while True:  # skip events until our answer arrives
            msg = json.loads(await ws.read_message())
            if msg.get("id") == counter:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})

    await call("Emulation.setDeviceMetricsOverride", width=width, height=height,
               deviceScaleFactor=1, mobile=False)
    await call("Page.navigate", url=page_url)
    # The viewer repaints only on input or new data: nudge the mouse (over the top bar) so the
    # last frame reflects everything that has streamed in by then.
    t_end = time.monotonic() + wait
    k = 0
    while time.monotonic() < t_end:
        await asyncio.sleep(1.0)
        k += 1
        await call("Input.dispatchMouseEvent", type="mouseMoved", x=width // 2 + k % 2 * 4, y=4)
    shot = await call("Page.captureScreenshot", format="png")
    ws.close()
    return base64.b64decode(shot["data"])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rrd", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--wait", type=float, default=25.0, help="seconds to let the viewer draw")
    ap.add_argument("--size", default="1600x1000", help="window size WxH")
    ap.add_argument("--chromium", default=shutil.which("chromium") or "chromium")
    ap.add_argument("--renderer", choices=("webgl", "webgpu"), default="webgl")
    ap.add_argument("--flag", action="append", default=[], help="extra Chromium flag")
    args = ap.parse_args(argv)
    width, height = (int(v) for v in args.size.split("x"))
    rerun = Path(sys.executable).with_name("rerun")
    web, grpc, devtools = free_port(), free_port(), free_port()
    procs = []
    try:
        procs.append(subprocess.Popen(
            [str(rerun), "--serve-web", "--web-viewer-port", str(web), "--port", str(grpc),
             str(args.rrd)],  # --serve-web: unlike --web-viewer it opens no browser itself
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True))
        wait_http(f"http://127.0.0.1:{web}/", 30)
        profile = tempfile.mkdtemp(prefix="chromium-profile-")
        procs.append(subprocess.Popen(
            [args.chromium, *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
             f"--remote-debugging-port={devtools}", f"--window-size={width},{height}", *args.flag,
             "about:blank"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True))
        tabs = json.loads(wait_http(f"http://127.0.0.1:{devtools}/json", 30))
        ws_url = next(t["webSocketDebuggerUrl"] for t in tabs if t["type"] == "page")
        page = (f"http://127.0.0.1:{web}/?renderer={args.renderer}&url="
                + quote(f"rerun+http://127.0.0.1:{grpc}/proxy", safe=""))
        png = asyncio.run(capture(ws_url, page, width, height, args.wait))
        args.out.write_bytes(png)
        print(f"wrote {args.out} ({len(png) / 1e3:.0f} kB)")
        shutil.rmtree(profile, ignore_errors=True)
    finally:
        for p in reversed(procs):  # each in its own process group: the wrapper and its children
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGTERM)
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, signal.SIGKILL)
                p.wait()
    return 0


if __name__ == "__main__":
    sys.exit(main())
