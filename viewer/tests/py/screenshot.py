"""Screenshots of a page in headless Chromium, as often as the caller asks.

usage: screenshot.py CHROMIUM URL OUT.png WIDTH HEIGHT

Drives Chromium over the DevTools protocol on a pipe (--remote-debugging-pipe:
JSON messages, NUL-terminated, on file descriptors 3 and 4; standard
library only). A single `--screenshot` is taken when the page looks idle,
which for the rerun web viewer can be before its WebAssembly has even
started. Here the page is captured every 2 s into OUT.png, each time
followed by a line `captured K` on stdout; the caller answers `again` or
`done` on stdin (it judges whether the plots are drawn).
"""

import base64
import json
import os
import subprocess
import sys
import tempfile
import time


class Pipe:
    """The DevTools protocol on Chromium's debugging pipe."""

    def __init__(self, proc, w, r):
        self.proc, self.w, self.r, self.buf, self.next_id = proc, w, r, b"", 0

    def call(self, method, params=None, session=None, timeout=60.0):
        self.next_id += 1
        msg = {"id": self.next_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self.w, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            while b"\0" in self.buf:
                raw, self.buf = self.buf.split(b"\0", 1)
                m = json.loads(raw)
                if m.get("id") == self.next_id:
                    if "error" in m:
                        raise RuntimeError(f"{method}: {m['error']}")
                    return m["result"]
            chunk = os.read(self.r, 1 << 20)
            if not chunk:
                raise RuntimeError(f"chromium closed the pipe during {method}")
            self.buf += chunk
        raise TimeoutError(method)


def main() -> None:
    chromium, url, out, width, height = sys.argv[1:6]
    width, height = int(width), int(height)
    # Chromium reads commands on fd 3 and writes on fd 4.
    to_chrome_r, to_chrome_w = os.pipe()
    from_chrome_r, from_chrome_w = os.pipe()

    def fds():
        # Out of the way first: a pipe end may itself be fd 3 or 4.
        a, b = os.dup(to_chrome_r) + 100, os.dup(from_chrome_w) + 100
        os.dup2(to_chrome_r, a)
        os.dup2(from_chrome_w, b)
        os.dup2(a, 3)
        os.dup2(b, 4)

    profile = tempfile.mkdtemp(prefix="fmscope-chromium-")
    proc = subprocess.Popen(
        [
            chromium,
            "--headless",
            "--no-sandbox",
            "--enable-unsafe-swiftshader",
            "--use-angle=swiftshader",
            "--disable-background-networking",
            "--disable-component-update",
            "--no-first-run",
            "--disable-sync",
            "--hide-scrollbars",
            f"--window-size={width},{height}",
            f"--user-data-dir={profile}",
            "--remote-debugging-pipe",
            "about:blank",
        ],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=open(os.path.join(profile, "stderr.txt"), "wb"),
        preexec_fn=fds,
        close_fds=False,
    )
    os.close(to_chrome_r)
    os.close(from_chrome_w)
    p = Pipe(proc, to_chrome_w, from_chrome_r)
    t0 = time.monotonic()
    try:
        target = p.call("Target.createTarget", {"url": "about:blank"})
        sid = p.call("Target.attachToTarget", {"targetId": target["targetId"], "flatten": True})["sessionId"]
        p.call("Emulation.setDeviceMetricsOverride",
               {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False}, sid)
        p.call("Page.enable", {}, sid)
        p.call("Page.navigate", {"url": url}, sid)
        captures = 0
        while True:
            time.sleep(2.0)
            png = base64.b64decode(p.call("Page.captureScreenshot", {"format": "png"}, sid)["data"])
            captures += 1
            with open(out + ".part", "wb") as f:
                f.write(png)
            os.replace(out + ".part", out)
            print(f"captured {captures} {time.monotonic() - t0:.1f}", flush=True)
            if sys.stdin.readline().strip() != "again":
                break
    finally:
        try:
            p.call("Browser.close", timeout=5)
        except Exception:
            pass
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()


if __name__ == "__main__":
    main()
