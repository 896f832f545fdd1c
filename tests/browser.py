"""A headless Chromium driven over the Chrome DevTools Protocol, for the slow UI test (tests/test_ui_browser.py).

Debian's ``chromium`` package (``make test-ui`` installs it) started with ``--remote-debugging-port=0``; one
page, driven through its DevTools websocket (``websockets``, a Prefect dependency): navigate, read the
rendered text, click an element by its text, take a screenshot. The browser runs in its own process group
with a throw-away profile and is killed on :meth:`HeadlessChromium.close` (also on a failed test).
"""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import signal
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Self

from websockets.sync.client import connect

CHROMIUM = "chromium"


def chromium_path() -> str | None:
    """The chromium executable on PATH, or None."""
    return shutil.which(CHROMIUM)


class HeadlessChromium:
    """One headless browser page; ``width`` x ``height`` pixels."""

    def __init__(self, width: int = 1600, height: int = 1000, timeout_s: float = 60.0):
        executable = chromium_path()
        if executable is None:
            raise RuntimeError("chromium is not installed: `make test-ui` installs Debian's chromium package")
        self.profile = tempfile.mkdtemp(prefix="codesign-chromium-")
        self.process = subprocess.Popen(
            [executable, "--headless", "--no-sandbox", "--disable-dev-shm-usage", "--no-first-run",
             "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--hide-scrollbars",
             f"--window-size={width},{height}", "--remote-debugging-address=127.0.0.1",
             "--remote-debugging-port=0", f"--user-data-dir={self.profile}", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True)
        self._next_id = 0
        try:
            port = self._devtools_port(timeout_s)
            page = self._page_target(port, timeout_s)
            self.socket = connect(page["webSocketDebuggerUrl"], max_size=64 * 2**20, open_timeout=timeout_s)
        except BaseException:
            self.close()
            raise

    def _devtools_port(self, timeout_s: float) -> int:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:  # chromium prints "DevTools listening on ws://127.0.0.1:PORT/..."
            line = self.process.stderr.readline()
            if match := re.search(r"DevTools listening on ws://127\.0\.0\.1:(\d+)/", line):
                return int(match.group(1))
            if not line and self.process.poll() is not None:
                break
        raise RuntimeError("chromium did not start its DevTools server")

    @staticmethod
    def _page_target(port: int, timeout_s: float) -> dict:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as response:
                pages = [t for t in json.load(response) if t.get("type") == "page"]
            if pages:
                return pages[0]
            time.sleep(0.2)
        raise RuntimeError("chromium opened no page")

    def command(self, method: str, **params) -> dict:
        """Send one DevTools command and return its result (events in between are skipped)."""
        self._next_id += 1
        self.socket.send(json.dumps({"id": self._next_id, "method": method, "params": params}))
        while True:
            message = json.loads(self.socket.recv(timeout=120))
            if message.get("id") == self._next_id:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return message["result"]

    def evaluate(self, expression: str):
        """The value of a JavaScript expression in the page."""
        result = self.command("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        return result["result"].get("value")

    def navigate(self, url: str) -> None:
        self.command("Page.navigate", url=url)

    def text(self) -> str:
        """The page's rendered text (``document.body.innerText``)."""
        return self.evaluate("document.body ? document.body.innerText : ''") or ""

    def wait_for_text(self, *needles: str, timeout_s: float = 60.0) -> str:
        """Poll the page's text until it holds every needle; returns that text (``TimeoutError`` if not)."""
        deadline = time.monotonic() + timeout_s
        text = ""
        while time.monotonic() < deadline:
            text = self.text()
            if all(needle in text for needle in needles):
                return text
            time.sleep(0.5)
        missing = [needle for needle in needles if needle not in text]
        raise TimeoutError(f"the page never showed {missing}; it showed: {text[:2000]!r}")

    def click_text(self, label: str) -> None:
        """Click the first button, link or tab (Prefect's ``li.p-tab``) whose own text is ``label``."""
        clicked = self.evaluate(
            "(() => { const e = [...document.querySelectorAll('button, a, [role=tab], .p-tab')]"
            f".find(x => x.textContent.trim() === {json.dumps(label)}); if (e) e.click(); return !!e; }})()")
        if not clicked:
            raise RuntimeError(f"nothing labelled {label!r} to click")

    def screenshot(self, path: Path) -> Path:
        data = self.command("Page.captureScreenshot", format="png")["data"]
        path = Path(path)
        path.write_bytes(base64.b64decode(data))
        return path

    def close(self) -> None:
        if getattr(self, "socket", None) is not None:
            self.socket.close()
        if self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait(timeout=30)
        shutil.rmtree(self.profile, ignore_errors=True)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
