"""Load a page in headless Chromium and say what a person would get (docs/guide/benchmark.md,
"Report"): the console's messages, the DOM after the scripts ran, a screenshot and the load time.

Chromium is driven over the DevTools protocol on a pipe (``--remote-debugging-pipe``: fd 3
carries commands in, fd 4 answers out, each message JSON ended by a NUL byte), so nothing
listens on a port and no client library is needed. The browser is started with its own
profile folder and stopped by its PID when the page is done, whatever happened.
"""

from __future__ import annotations

import base64
import contextlib
import json
import os
import select
import shutil
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome")
#: what the page reports about itself once loaded (evaluated in the page)
_FACTS = """JSON.stringify({
  tables: document.querySelectorAll("table").length,
  images: document.images.length,
  imagesLoaded: Array.prototype.filter.call(document.images,
    function (i) { return i.complete && i.naturalWidth > 0; }).length,
  steps: document.querySelectorAll(".step").length,
  loadMs: performance.getEntriesByType("navigation")[0].loadEventEnd,
  domMs: performance.getEntriesByType("navigation")[0].domContentLoadedEventEnd
})"""


def find_chromium() -> str | None:
    """The path of a Chromium binary on PATH, or None."""
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


@dataclass
class PageLoad:
    """What loading one page gave: console messages (level, text), the page's own facts,
    the DOM as HTML and the seconds from navigation to the load event."""

    console: list[tuple[str, str]] = field(default_factory=list)
    facts: dict = field(default_factory=dict)
    dom: str = ""

    @property
    def errors(self) -> list[str]:
        """Console messages at error or warning level, uncaught exceptions, failed loads."""
        return [f"{lvl}: {text}" for lvl, text in self.console if lvl in ("error", "warning")]


class _Pipe:
    """The DevTools protocol over Chromium's pipe: send commands, collect events."""

    def __init__(self, write_fd: int, read_fd: int, timeout: float) -> None:
        self.write_fd, self.read_fd, self.timeout = write_fd, read_fd, timeout
        self.buffer = b""
        self.next_id = 0
        self.events: list[dict] = []

    def call(self, method: str, params: dict | None = None, session: str | None = None) -> dict:
        """Send one command and return its result (RuntimeError on a protocol error)."""
        self.next_id += 1
        msg: dict[str, Any] = {"id": self.next_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self.write_fd, json.dumps(msg).encode() + b"\0")
        want = self.next_id
        deadline = time.monotonic() + self.timeout
        while True:
            for m in self._messages(deadline):
                if m.get("id") == want:
                    if "error" in m:
                        raise RuntimeError(f"chromium: {method}: {m['error']}")
                    return m.get("result", {})
                self.events.append(m)

    def wait_for(self, method: str) -> None:
        """Collect events until one named ``method`` arrives."""
        deadline = time.monotonic() + self.timeout
        while not any(e.get("method") == method for e in self.events):
            self.events.extend(self._messages(deadline))

    def _messages(self, deadline: float) -> list[dict]:
        while b"\0" not in self.buffer:
            left = deadline - time.monotonic()
            ready, _, _ = select.select([self.read_fd], [], [], max(0.0, left))
            if not ready:
                raise TimeoutError("chromium did not answer in time")
            chunk = os.read(self.read_fd, 1 << 20)
            if not chunk:
                raise RuntimeError("chromium closed its DevTools pipe")
            self.buffer += chunk
        *done, self.buffer = self.buffer.split(b"\0")
        return [json.loads(raw) for raw in done]


def load_page(
    path: Path | str,
    screenshot: Path | str | None = None,
    width: int = 1280,
    height: int = 1000,
    timeout: float = 30.0,
    chromium: str | None = None,
    script: str | None = None,
    fragment: str = "",
) -> PageLoad:
    """Open ``path`` (a local file) in headless Chromium, wait for its load event and for
    every image in view, and return what it logged, its facts (``settledMs``: ms from
    navigation to every first-screen image loaded) and DOM; then evaluate ``script`` if given
    (its value, a string, is ``facts["script"]``) and write a PNG ``screenshot`` of the first
    screen if asked; ``fragment`` (e.g. ``"steps"``) opens the page at that anchor. Chromium is
    stopped by its PID before this returns. RuntimeError when no Chromium is installed."""
    binary = chromium or find_chromium()
    if binary is None:
        raise RuntimeError("no chromium on PATH (Debian: apt-get install chromium)")
    url = Path(path).resolve().as_uri() + (f"#{fragment}" if fragment else "")
    profile = tempfile.mkdtemp(prefix="legoeca-chromium-")
    to_browser, from_browser = os.pipe(), os.pipe()

    def give_fds() -> None:  # the child's fd 3 reads commands, fd 4 writes answers
        os.dup2(to_browser[0], 3)
        os.dup2(from_browser[1], 4)

    args = [
        binary,
        "--headless",
        "--disable-gpu",
        "--no-first-run",
        "--no-default-browser-check",
        "--disable-extensions",
        "--remote-debugging-pipe",
        f"--user-data-dir={profile}",
        f"--window-size={width},{height}",
    ]
    if os.geteuid() == 0:
        args.append("--no-sandbox")  # Chromium refuses its sandbox as root
    proc = subprocess.Popen(
        [*args, "about:blank"],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        pass_fds=(3, 4),
        preexec_fn=give_fds,
        start_new_session=True,
    )
    os.close(to_browser[0])
    os.close(from_browser[1])
    try:
        pipe = _Pipe(to_browser[1], from_browser[0], timeout)
        target = pipe.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        session = pipe.call("Target.attachToTarget", {"targetId": target, "flatten": True})[
            "sessionId"
        ]
        for domain in ("Runtime", "Log", "Page"):
            pipe.call(f"{domain}.enable", session=session)
        pipe.call(
            "Emulation.setDeviceMetricsOverride",
            {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False},
            session=session,
        )
        pipe.events.clear()
        pipe.call("Page.navigate", {"url": url}, session=session)
        pipe.wait_for("Page.loadEventFired")
        result = PageLoad()
        result.facts = _evaluate(pipe, session, _FACTS)
        waited = time.monotonic() + timeout
        while result.facts["imagesLoaded"] < _in_view(pipe, session) and time.monotonic() < waited:
            time.sleep(0.1)  # lazy images in view load after the load event
            result.facts = _evaluate(pipe, session, _FACTS)
        result.facts["settledMs"] = float(_evaluate(pipe, session, "String(performance.now())"))
        if script is not None:
            result.facts["script"] = _evaluate(pipe, session, script, raw=True)
        result.dom = _evaluate(pipe, session, "document.documentElement.outerHTML", raw=True)
        if screenshot is not None:
            shot = pipe.call("Page.captureScreenshot", {"format": "png"}, session=session)
            Path(screenshot).write_bytes(base64.b64decode(shot["data"]))
        result.console = _console(pipe.events)
        return result
    finally:
        with contextlib.suppress(OSError):  # ask it to close; it is stopped by PID anyway
            os.write(to_browser[1], b'{"id":0,"method":"Browser.close"}\0')
        _stop(proc)
        os.close(to_browser[1])
        os.close(from_browser[0])
        shutil.rmtree(profile, ignore_errors=True)


def _evaluate(pipe: _Pipe, session: str, expression: str, raw: bool = False) -> Any:
    out = pipe.call(
        "Runtime.evaluate", {"expression": expression, "returnByValue": True}, session=session
    )
    if "exceptionDetails" in out:
        raise RuntimeError(f"chromium: evaluating the page failed: {out['exceptionDetails']}")
    value = out["result"]["value"]
    return value if raw else json.loads(value)


def _in_view(pipe: _Pipe, session: str) -> int:
    """How many images lie in the first screen (those a person sees load first)."""
    return int(
        _evaluate(
            pipe,
            session,
            "String(Array.prototype.filter.call(document.images, function (i) {"
            " var r = i.getBoundingClientRect(); return r.top < innerHeight && r.bottom > 0;"
            " }).length)",
        )
    )


def _console(events: list[dict]) -> list[tuple[str, str]]:
    """(level, text) of every console call, uncaught exception and browser log entry."""
    out = []
    for e in events:
        method, p = e.get("method"), e.get("params", {})
        if method == "Runtime.consoleAPICalled":
            text = " ".join(str(a.get("value", a.get("description", ""))) for a in p["args"])
            out.append(({"warn": "warning"}.get(p["type"], p["type"]), text))
        elif method == "Runtime.exceptionThrown":
            d = p["exceptionDetails"]
            out.append(("error", d.get("exception", {}).get("description", d.get("text", ""))))
        elif method == "Log.entryAdded":
            entry = p["entry"]
            out.append((entry["level"], f"{entry['text']} {entry.get('url', '')}".strip()))
    return out


def _stop(proc: subprocess.Popen) -> None:
    """Wait a little for Chromium to close, then stop what is left of its process group (it
    leads a session of its own, started here) by its PID."""
    try:
        proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
        pass
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            continue
        time.sleep(0.2)  # helpers of the group leave after their parent
