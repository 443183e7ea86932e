"""A headless Debian ``chromium`` driven over the DevTools protocol on a pipe
(``--remote-debugging-pipe``: JSON messages separated by NUL on file descriptors 3 and 4), with
the standard library only: no browser download, no websocket package.

:func:`open_page` loads a ``file://`` page, waits for its images and videos, and returns a
:class:`PageReport`: what the console and the browser's log said (errors included: a missing
image, a blocked request, a script exception), every image's natural size, every video's ready
state and size, the result of an extra expression, and a full-page PNG screenshot.
"""

from __future__ import annotations

import base64
import contextlib
import fcntl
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

PACKAGE = "chromium"
INSTALL_HINT = (
    f"install Debian's `{PACKAGE}` package (as root: apt-get update && apt-get install -y "
    f"{PACKAGE}); .ci/run installs it when missing"
)
CANDIDATES = ("chromium", "chromium-browser")
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--no-default-browser-check",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-extensions",
    "--disable-dev-shm-usage",
    "--mute-audio",
    "--autoplay-policy=no-user-gesture-required",
    "--remote-debugging-pipe",
)

MEDIA_STATE_JS = """
(() => {
  const images = Array.from(document.images).map(i => ({
    src: i.getAttribute("src"), complete: i.complete, naturalWidth: i.naturalWidth,
    naturalHeight: i.naturalHeight}));
  const videos = Array.from(document.querySelectorAll("video")).map(v => ({
    src: v.getAttribute("src"), readyState: v.readyState, videoWidth: v.videoWidth,
    videoHeight: v.videoHeight, duration: v.duration, error: v.error ? v.error.code : null}));
  return {images, videos};
})()
"""

WAIT_MEDIA_JS = """
new Promise(resolve => {
  const deadline = Date.now() + %d;
  const done = () => Array.from(document.images).every(i => i.complete) &&
    Array.from(document.querySelectorAll("video")).every(v => v.readyState >= 2 || v.error);
  const poll = () => (done() || Date.now() > deadline) ? resolve(done()) : setTimeout(poll, 100);
  poll();
})
"""


SHOW_FRAME_JS = """
Promise.all(Array.from(document.querySelectorAll("video")).filter(v => !v.error && v.duration)
  .map(v => new Promise(resolve => {
    v.addEventListener("seeked", resolve, {once: true});
    setTimeout(resolve, 3000);
    v.currentTime = Math.min(1.0, v.duration / 2);
  })))
"""


class BrowserError(RuntimeError):
    """Chromium could not be found, started or driven (the message names the package)."""


def find_chromium() -> str:
    for name in CANDIDATES:
        path = shutil.which(name)
        if path:
            return path
    raise BrowserError(f"no chromium executable on PATH ({', '.join(CANDIDATES)}): {INSTALL_HINT}")


@dataclass
class PageReport:
    url: str
    console: list[dict[str, Any]] = field(default_factory=list)
    images: list[dict[str, Any]] = field(default_factory=list)
    videos: list[dict[str, Any]] = field(default_factory=list)
    media_ready: bool = False
    value: Any = None
    dialogs: list[str] = field(default_factory=list)
    screenshot: Path | None = None
    version: str = ""

    @property
    def errors(self) -> list[dict[str, Any]]:
        """Console errors, uncaught exceptions and error entries of the browser's log."""
        return [m for m in self.console if m.get("level") == "error"]


class _Pipe:
    """The DevTools protocol over chromium's pipe: commands and their replies, events kept."""

    def __init__(self, process: subprocess.Popen, to_browser: int, from_browser: int) -> None:
        self.process = process
        self.to_browser = to_browser
        self.from_browser = from_browser
        self.buffer = b""
        self.next_id = 0
        self.events: list[dict[str, Any]] = []

    def _read_message(self, deadline: float) -> dict[str, Any]:
        while b"\0" not in self.buffer:
            left = deadline - time.monotonic()
            if left <= 0:
                raise BrowserError("chromium did not answer over the DevTools pipe in time")
            ready, _, _ = select.select([self.from_browser], [], [], min(left, 0.5))
            if not ready:
                if self.process.poll() is not None:
                    raise BrowserError(f"chromium exited (status {self.process.returncode})")
                continue
            chunk = os.read(self.from_browser, 1 << 20)
            if not chunk:
                raise BrowserError(
                    f"chromium closed the DevTools pipe (status {self.process.poll()})"
                )
            self.buffer += chunk
        message, self.buffer = self.buffer.split(b"\0", 1)
        return json.loads(message)

    def send(
        self,
        method: str,
        params: dict | None = None,
        session: str | None = None,
        timeout_s: float = 30.0,
    ) -> dict[str, Any]:
        self.next_id += 1
        command: dict[str, Any] = {"id": self.next_id, "method": method, "params": params or {}}
        if session:
            command["sessionId"] = session
        try:
            os.write(self.to_browser, json.dumps(command).encode() + b"\0")
        except OSError as error:
            raise BrowserError(f"chromium closed the DevTools pipe ({error})") from error
        deadline = time.monotonic() + timeout_s
        while True:
            message = self._read_message(deadline)
            if message.get("id") == self.next_id:
                if "error" in message:
                    raise BrowserError(f"{method}: {message['error']}")
                return message.get("result", {})
            self.events.append(message)

    def wait_event(self, method: str, timeout_s: float = 30.0) -> dict[str, Any]:
        deadline = time.monotonic() + timeout_s
        for i, event in enumerate(self.events):
            if event.get("method") == method:
                return self.events.pop(i)
        while True:
            message = self._read_message(deadline)
            if message.get("method") == method:
                return message
            self.events.append(message)


def _console(events: list[dict[str, Any]]) -> list[dict[str, Any]]:
    out = []
    for event in events:
        method, params = event.get("method"), event.get("params", {})
        if method == "Runtime.consoleAPICalled":
            level = "error" if params.get("type") in ("error", "assert") else params.get("type")
            text = " ".join(
                str(a.get("value", a.get("description", ""))) for a in params.get("args", [])
            )
            out.append({"source": "console", "level": level, "text": text})
        elif method == "Runtime.exceptionThrown":
            details = params.get("exceptionDetails", {})
            text = details.get("exception", {}).get("description") or details.get("text")
            out.append({"source": "exception", "level": "error", "text": text})
        elif method == "Log.entryAdded":
            entry = params.get("entry", {})
            out.append(
                {
                    "source": entry.get("source"),
                    "level": entry.get("level"),
                    "text": entry.get("text"),
                    "url": entry.get("url"),
                }
            )
    return out


def open_page(
    path: Path,
    *,
    screenshot: Path | None = None,
    width: int = 1280,
    height: int = 900,
    expression: str | None = None,
    media_timeout_s: float = 20.0,
    timeout_s: float = 60.0,
) -> PageReport:
    """Load ``path`` in headless chromium and report what it rendered (see the module doc)."""
    executable = find_chromium()
    profile = tempfile.mkdtemp(prefix="lightcrew-chromium-")
    to_read, to_browser = os.pipe()  # chromium reads commands on fd 3
    from_browser, to_write = os.pipe()  # and writes replies on fd 4

    def child_fds() -> None:
        # Move both ends above 10 first: either may already sit on 3 or 4.
        read_end = fcntl.fcntl(to_read, fcntl.F_DUPFD, 10)
        write_end = fcntl.fcntl(to_write, fcntl.F_DUPFD, 10)
        os.dup2(read_end, 3, inheritable=True)
        os.dup2(write_end, 4, inheritable=True)

    stderr = tempfile.TemporaryFile()  # noqa: SIM115 - closed in the finally below
    try:
        process = subprocess.Popen(
            [executable, *FLAGS, f"--user-data-dir={profile}", "about:blank"],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=stderr,
            # The child needs the pipe on fds 3 and 4; every other descriptor of ours is
            # non-inheritable (PEP 446), so close_fds=False leaks nothing into chromium.
            preexec_fn=child_fds,
            close_fds=False,
        )
    except OSError as error:
        raise BrowserError(f"{executable} did not start ({error}): {INSTALL_HINT}") from error
    os.close(to_read)
    os.close(to_write)
    pipe = _Pipe(process, to_browser, from_browser)
    url = Path(path).resolve().as_uri()
    report = PageReport(url=url)
    try:
        try:
            report.version = pipe.send("Browser.getVersion", timeout_s=timeout_s).get("product", "")
        except BrowserError as error:
            stderr.seek(0)
            tail = stderr.read().decode(errors="replace")[-2000:]
            raise BrowserError(
                f"{executable} did not start: {error}; {INSTALL_HINT}\n{tail}"
            ) from error
        target = pipe.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        session = pipe.send("Target.attachToTarget", {"targetId": target, "flatten": True})[
            "sessionId"
        ]
        for domain in ("Runtime", "Log", "Page"):
            pipe.send(f"{domain}.enable", session=session)
        pipe.send(
            "Emulation.setDeviceMetricsOverride",
            {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False},
            session=session,
        )
        pipe.send("Page.navigate", {"url": url}, session=session)
        pipe.wait_event("Page.loadEventFired", timeout_s=timeout_s)
        ready = pipe.send(
            "Runtime.evaluate",
            {
                "expression": WAIT_MEDIA_JS % int(media_timeout_s * 1000),
                "awaitPromise": True,
                "returnByValue": True,
            },
            session=session,
            timeout_s=media_timeout_s + 10,
        )
        report.media_ready = bool(ready.get("result", {}).get("value"))
        state = pipe.send(
            "Runtime.evaluate",
            {"expression": MEDIA_STATE_JS, "returnByValue": True},
            session=session,
        )["result"]["value"]
        report.images, report.videos = state["images"], state["videos"]
        if expression:
            result = pipe.send(
                "Runtime.evaluate",
                {"expression": expression, "returnByValue": True, "awaitPromise": True},
                session=session,
            )
            if "exceptionDetails" in result:
                raise BrowserError(f"expression failed: {result['exceptionDetails']}")
            report.value = result["result"].get("value")
        if screenshot is not None:
            # Show each video's first second rather than a loading indicator.
            pipe.send(
                "Runtime.evaluate",
                {"expression": SHOW_FRAME_JS, "awaitPromise": True},
                session=session,
                timeout_s=media_timeout_s + 10,
            )
            metrics = pipe.send("Page.getLayoutMetrics", session=session)
            content = metrics.get("cssContentSize") or metrics["contentSize"]
            full_height = int(min(max(content["height"], height), 16000))
            clip = {"x": 0, "y": 0, "width": width, "height": full_height, "scale": 1}
            shot = pipe.send(
                "Page.captureScreenshot",
                {"format": "png", "captureBeyondViewport": True, "clip": clip},
                session=session,
            )
            screenshot.parent.mkdir(parents=True, exist_ok=True)
            screenshot.write_bytes(base64.b64decode(shot["data"]))
            report.screenshot = screenshot
        time.sleep(0.2)  # let late log entries arrive
        pipe.send("Runtime.evaluate", {"expression": "0"}, session=session)
        report.console = _console(pipe.events)
        report.dialogs = [
            str(e.get("params", {}).get("message"))
            for e in pipe.events
            if e.get("method") == "Page.javascriptDialogOpening"
        ]
        with contextlib.suppress(BrowserError):
            pipe.send("Browser.close", timeout_s=5)
    finally:
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        os.close(to_browser)
        os.close(from_browser)
        stderr.close()
        shutil.rmtree(profile, ignore_errors=True)
    return report
