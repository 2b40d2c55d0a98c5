"""Screenshots of the report and of the rerun viewer for the docs (docs/screenshots.md).

    python scripts/screenshots.py [--out docs/_static/screenshots]

It runs the built-in scenarios into a temporary folder (``testbed check``, which writes
the recordings and the report), then photographs, with headless Chromium driven over
its DevTools protocol:

- ``report.png``: the top of ``report.html``;
- ``rerun.png``: the rerun web viewer (``rerun --serve-web``) on ex3's recording, once
  its WebAssembly has loaded and drawn (Chromium renders WebGL with SwiftShader, no GPU).

It needs ``chromium`` on the PATH and the project installed (``make .venv/.installed``).
Not part of the tests: the images change with the viewer's version and fonts.
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import json
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def free_port() -> int:
    """A TCP port nobody listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_http(url: str, timeout: float = 30.0) -> None:
    """Wait until ``url`` answers."""
    end = time.monotonic() + timeout
    while True:
        try:
            urllib.request.urlopen(url, timeout=2).close()
            return
        except OSError:
            if time.monotonic() > end:
                raise
            time.sleep(0.3)


async def capture(url: str, out: Path, *, width: int, height: int, wait: float) -> None:
    """Open ``url`` in headless Chromium, wait ``wait`` seconds, save a PNG to ``out``."""
    import websockets

    port = free_port()
    profile = tempfile.mkdtemp()
    chrome = subprocess.Popen(
        ["chromium", "--headless=new", "--no-sandbox", "--use-angle=swiftshader",
         "--enable-unsafe-swiftshader", "--hide-scrollbars", f"--window-size={width},{height}",
         f"--remote-debugging-port={port}", f"--user-data-dir={profile}", "about:blank"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_http(f"http://127.0.0.1:{port}/json/version")
        req = urllib.request.Request(f"http://127.0.0.1:{port}/json/new?{url}", method="PUT")
        target = json.loads(urllib.request.urlopen(req, timeout=10).read())
        async with websockets.connect(target["webSocketDebuggerUrl"], max_size=None) as ws:
            await asyncio.sleep(wait)
            await ws.send(json.dumps({"id": 1, "method": "Page.captureScreenshot",
                                      "params": {"format": "png"}}))
            while True:
                reply = json.loads(await ws.recv())
                if reply.get("id") == 1:
                    break
        out.write_bytes(base64.b64decode(reply["result"]["data"]))
        print(f"{out}: {out.stat().st_size} bytes")
    finally:
        chrome.terminate()
        chrome.wait(timeout=10)
        shutil.rmtree(profile, ignore_errors=True)


def main() -> int:
    """Make both screenshots."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default=str(ROOT / "docs" / "_static" / "screenshots"))
    parser.add_argument("--wait", type=float, default=40.0, help="seconds for the viewer to load")
    args = parser.parse_args()
    if shutil.which("chromium") is None:
        print("screenshots: needs chromium on the PATH", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    bin_dir = Path(sys.executable).parent
    with tempfile.TemporaryDirectory() as tmp:
        logs = Path(tmp) / "logs"
        subprocess.run([str(bin_dir / "testbed"), "check", "--logs", str(logs)], check=True,
                       stdout=subprocess.DEVNULL)
        asyncio.run(capture((logs / "report.html").as_uri(), out / "report.png",
                            width=1280, height=1400, wait=5))
        web, grpc = free_port(), free_port()
        viewer = subprocess.Popen(
            [str(bin_dir / "rerun"), "--serve-web", "--web-viewer-port", str(web), "--port",
             str(grpc), str(logs / "ex3.rrd")], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            wait_http(f"http://127.0.0.1:{web}/")
            url = f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
            asyncio.run(capture(url, out / "rerun.png", width=1600, height=900, wait=args.wait))
        finally:
            viewer.terminate()
            viewer.wait(timeout=10)
    return 0


if __name__ == "__main__":
    sys.exit(main())
