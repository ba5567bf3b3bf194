"""A minimal Chrome DevTools Protocol client over ``--remote-debugging-pipe`` (no extra packages).

Used by the browser test to load a page in Debian's headless chromium, record every request that
failed (``Network.loadingFailed``, or an HTTP status >= 400), read the DOM and take a screenshot.
"""

from __future__ import annotations

import base64
import json
import os
import select
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def chromium_path() -> str | None:
    """The browser binary, or None when it is not installed."""
    return CHROMIUM if os.access(CHROMIUM, os.X_OK) else shutil.which("chromium")


@dataclass
class PageLoad:
    """What loading one page produced."""

    failed: list[str] = field(default_factory=list)      # "url: reason" per failed request
    requested: list[str] = field(default_factory=list)   # every URL requested (data: shortened)
    tables: int = 0                                      # <table> elements in the DOM
    table_ids: list[str] = field(default_factory=list)
    urls: dict[str, str] = field(default_factory=dict)   # requestId → URL
    title: str = ""
    loaded: bool = False                                 # the load event fired


class _Pipe:
    def __init__(self, write_fd: int, read_fd: int) -> None:
        self.w, self.r = write_fd, read_fd
        self.buf = b""
        self.next_id = 0
        self.events: list[dict[str, Any]] = []

    def send(self, method: str, params: dict[str, Any] | None = None,
             session: str | None = None) -> int:
        self.next_id += 1
        msg: dict[str, Any] = {"id": self.next_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self.w, json.dumps(msg).encode() + b"\0")
        return self.next_id

    def read(self, deadline: float) -> dict[str, Any]:
        while b"\0" not in self.buf:
            left = deadline - time.monotonic()
            # select, so a browser that hangs without closing the pipe cannot hang the test.
            if left <= 0 or not select.select([self.r], [], [], left)[0]:
                raise TimeoutError("chromium did not answer in time")
            chunk = os.read(self.r, 1 << 16)
            if not chunk:
                raise RuntimeError("chromium closed the DevTools pipe")
            self.buf += chunk
        raw, self.buf = self.buf.split(b"\0", 1)
        return json.loads(raw)  # type: ignore[no-any-return]

    def call(self, method: str, params: dict[str, Any] | None = None,
             session: str | None = None, timeout: float = 30.0) -> dict[str, Any]:
        i = self.send(method, params, session)
        deadline = time.monotonic() + timeout
        while True:
            msg = self.read(deadline)
            if msg.get("id") == i:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})  # type: ignore[no-any-return]
            self.events.append(msg)


def load_page(url: str, screenshot: Path | None = None, *, timeout: float = 60.0,
              width: int = 1280, height: int = 900) -> PageLoad:
    """Open ``url`` in a fresh headless chromium profile and report what happened."""
    binary = chromium_path()
    if binary is None:
        raise FileNotFoundError("chromium is not installed")
    out = PageLoad()
    with tempfile.TemporaryDirectory(prefix="adrl-chromium-") as profile:
        to_browser_r, to_browser_w = os.pipe()
        from_browser_r, from_browser_w = os.pipe()

        def child_fds() -> None:  # the browser reads fd 3 and writes fd 4
            os.dup2(to_browser_r, 3)
            os.dup2(from_browser_w, 4)
            os.set_inheritable(3, True)
            os.set_inheritable(4, True)

        proc = subprocess.Popen(
            [binary, *FLAGS, f"--user-data-dir={profile}", "--remote-debugging-pipe",
             f"--window-size={width},{height}", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            # close_fds would close 3 and 4 after preexec_fn has placed the pipe ends there.
            close_fds=False, preexec_fn=child_fds)
        os.close(to_browser_r)
        os.close(from_browser_w)
        pipe = _Pipe(to_browser_w, from_browser_r)
        try:
            target = pipe.call("Target.createTarget", {"url": "about:blank"})["targetId"]
            sid = pipe.call("Target.attachToTarget", {"targetId": target, "flatten": True})[
                "sessionId"]
            pipe.call("Network.enable", session=sid)
            pipe.call("Page.enable", session=sid)
            pipe.call("Emulation.setDeviceMetricsOverride",
                      {"width": width, "height": height, "deviceScaleFactor": 1,
                       "mobile": False}, session=sid)
            pipe.events.clear()
            pipe.call("Page.navigate", {"url": url}, session=sid)
            deadline = time.monotonic() + timeout
            while not out.loaded:
                ev = pipe.events.pop(0) if pipe.events else pipe.read(deadline)
                _record(ev, out)
            time.sleep(0.3)  # let late failures (e.g. images) arrive
            pipe.call("Runtime.evaluate", {"expression": "1"}, session=sid)
            for ev in pipe.events:
                _record(ev, out)
            dom = pipe.call("Runtime.evaluate", {
                "expression": "JSON.stringify({n: document.querySelectorAll('table').length,"
                              " ids: [...document.querySelectorAll('table')].map(t => t.id),"
                              " title: document.title})",
                "returnByValue": True}, session=sid)
            info = json.loads(dom["result"]["value"])
            out.tables, out.table_ids, out.title = info["n"], info["ids"], info["title"]
            if screenshot is not None:
                shot = pipe.call("Page.captureScreenshot",
                                 {"format": "png"}, session=sid)
                screenshot.write_bytes(base64.b64decode(shot["data"]))
            pipe.send("Browser.close")
        finally:
            os.close(to_browser_w)
            os.close(from_browser_r)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    return out


def _record(ev: dict[str, Any], out: PageLoad) -> None:
    method, p = ev.get("method"), ev.get("params", {})
    if method == "Network.requestWillBeSent":
        u = p["request"]["url"]
        out.urls[p["requestId"]] = u[:40] if u.startswith("data:") else u
        out.requested.append(out.urls[p["requestId"]])
    elif method == "Network.loadingFailed":
        url = out.urls.get(p.get("requestId", ""), "?")
        out.failed.append(f"{url}: {p.get('errorText')}")
    elif method == "Network.responseReceived" and int(p["response"].get("status", 0)) >= 400:
        out.failed.append(f"{p['response']['url']}: HTTP {p['response']['status']}")
    elif method == "Page.loadEventFired":
        out.loaded = True
