"""The report of a run in a real browser (issue 6): ``report.html`` of a short
``auvtrack run`` opens in headless Chromium with no console error, no exception, no failed
load and no request off the page, and every figure is an embedded PNG that the browser
decoded at the size its own header states.

Chromium is driven over the DevTools protocol on a pipe (``--remote-debugging-pipe``:
JSON messages ended by a NUL byte on file descriptors 3 and 4), with the standard library
only; no port is opened. Chromium is a system package, not a Python one: ``bash scripts/dev
test`` finds it or installs it (or stops before the tests saying how); pytest run directly
where it is missing fails these tests saying how to install it.
"""

from __future__ import annotations

import base64
import fcntl
import io
import json
import os
import select
import shutil
import signal
import struct
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any, cast

import pytest
from PIL import Image
from typer.testing import CliRunner

from auvtrack.cli.main import app
from auvtrack.plots.run import FIGURES

ENV = {"COLUMNS": "250", "NO_COLOR": "1"}
CHROMIUM_ENV = "AUVTRACK_CHROMIUM"
#: The flags of the machine notes for a headless Chromium with no network of its own.
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-extensions",
    "--window-size=1280,1024",
    "--remote-debugging-pipe",
)
#: Seconds to wait for one protocol answer or event: a guard against a hung browser, not
#: a measurement.
WAIT_S = 60.0

# Runs in the page after its load event: decode every image and report what the browser
# made of it.
_IMAGES_JS = """
(async () => {
  const out = [];
  for (const img of Array.from(document.images)) {
    let decoded = true, reason = "";
    try { await img.decode(); } catch (e) { decoded = false; reason = String(e); }
    const box = img.getBoundingClientRect();
    out.push({
      figure: img.dataset.figure || null,
      src: img.getAttribute("src") || "",
      complete: img.complete,
      naturalWidth: img.naturalWidth,
      naturalHeight: img.naturalHeight,
      shownWidth: box.width,
      shownHeight: box.height,
      decoded: decoded,
      reason: reason,
    });
  }
  return {
    title: document.title,
    images: out,
    missing: Array.from(document.querySelectorAll("[id$='-missing']")).map(e => e.id),
    claimRows: document.querySelectorAll("tr[id^='claim-']").length,
    textLength: document.body.innerText.length,
  };
})()
"""


def chromium_path() -> str:
    """The Chromium executable, or a test failure saying how to install it."""
    exe = (
        os.environ.get(CHROMIUM_ENV) or shutil.which("chromium") or shutil.which("chromium-browser")
    )
    if exe is None or not os.access(exe, os.X_OK):
        pytest.fail(
            "headless Chromium is needed to render the report and was not found "
            f"(looked for ${CHROMIUM_ENV}, then 'chromium' and 'chromium-browser' on PATH). "
            "Install it from Debian's packages: `apt-get install -y chromium` "
            "(`bash scripts/dev test` does this when run as root), "
            "or point $AUVTRACK_CHROMIUM at a Chromium binary.",
            pytrace=False,
        )
    return exe


def _above_9(fd: int) -> int:
    """The same pipe end on a descriptor numbered 10 or more (``fd`` is closed)."""
    high = fcntl.fcntl(fd, fcntl.F_DUPFD, 10)
    os.close(fd)
    return high


class Chromium:
    """A headless Chromium driven over the DevTools protocol on a pipe.

    Commands are sent with :meth:`call`; every event that arrives meanwhile is kept in
    :attr:`events` as ``(sessionId, method, params)``.
    """

    def __init__(self, exe: str, profile: Path, log: Path) -> None:
        to_child_r, self._to_child = os.pipe()
        self._from_child, from_child_w = os.pipe()
        # The protocol wants the browser's end of the pipes on fds 3 (in) and 4 (out). Its
        # ends are first moved to 10 and above, clear of 3 and 4, then bash (dash takes no
        # descriptor above 9) moves them down and closes the originals.
        to_child_r, from_child_w = _above_9(to_child_r), _above_9(from_child_w)
        script = (
            f'exec "$0" "$@" 3<&{to_child_r} 4>&{from_child_w} {to_child_r}<&- {from_child_w}>&-'
        )
        self._log = log.open("wb")
        self.proc = subprocess.Popen(
            ["/bin/bash", "-c", script, exe, *FLAGS, f"--user-data-dir={profile}", "about:blank"],
            pass_fds=(to_child_r, from_child_w),
            stdin=subprocess.DEVNULL,
            stdout=self._log,
            stderr=self._log,
            start_new_session=True,
        )
        os.close(to_child_r)
        os.close(from_child_w)
        self.log = log
        self.events: list[tuple[str | None, str, dict[str, Any]]] = []
        self._buf = b""
        self._next_id = 0

    def _read_message(self, deadline: float) -> dict[str, Any]:
        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"no DevTools message in {WAIT_S} s; see {self.log}")
            ready, _, _ = select.select([self._from_child], [], [], left)
            if ready:
                chunk = os.read(self._from_child, 1 << 20)
                if not chunk:
                    raise RuntimeError(
                        f"Chromium closed the DevTools pipe (exit {self.proc.poll()}); "
                        f"its log: {self.log.read_text(errors='replace')[-3000:]}"
                    )
                self._buf += chunk
        raw, self._buf = self._buf.split(b"\0", 1)
        message: dict[str, Any] = json.loads(raw)
        return message

    def call(
        self, method: str, params: dict[str, Any] | None = None, session: str | None = None
    ) -> dict[str, Any]:
        self._next_id += 1
        msg: dict[str, Any] = {"id": self._next_id, "method": method, "params": params or {}}
        if session is not None:
            msg["sessionId"] = session
        data = json.dumps(msg).encode() + b"\0"
        while data:
            data = data[os.write(self._to_child, data) :]
        deadline = time.monotonic() + WAIT_S
        while True:
            answer = self._read_message(deadline)
            if answer.get("id") == self._next_id:
                if "error" in answer:
                    raise RuntimeError(f"{method}: {answer['error']}")
                result: dict[str, Any] = answer.get("result", {})
                return result
            if "method" in answer:
                self.events.append(
                    (answer.get("sessionId"), answer["method"], answer.get("params", {}))
                )

    def wait_event(self, method: str, session: str) -> dict[str, Any]:
        deadline = time.monotonic() + WAIT_S
        seen = 0
        while True:
            for sid, name, params in self.events[seen:]:
                if sid == session and name == method:
                    return params
            seen = len(self.events)
            msg = self._read_message(deadline)
            if "method" in msg:
                self.events.append((msg.get("sessionId"), msg["method"], msg.get("params", {})))

    def close(self) -> None:
        try:
            if self.proc.poll() is None:
                self.call("Browser.close")
        except (OSError, RuntimeError, TimeoutError):
            pass
        try:
            self.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)  # the group this object started
            self.proc.wait()
        for fd in (self._to_child, self._from_child):
            os.close(fd)
        self._log.close()


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Chromium]:
    exe = chromium_path()
    d = tmp_path_factory.mktemp("chromium")
    b = Chromium(exe, d / "profile", d / "chromium.log")
    try:
        b.call("Browser.getVersion")
        yield b
    finally:
        b.close()


def render(browser: Chromium, page: Path) -> tuple[dict[str, Any], list[str], bytes]:
    """Open ``page`` in a new tab and wait for its load event.

    Returns
    -------
    dict
        What :data:`_IMAGES_JS` found in the page.
    list of str
        Every problem the browser reported: uncaught exceptions, console.error/assert,
        log entries at level error, failed loads, and any request that is neither the page
        itself nor a ``data:`` URI.
    bytes
        A PNG screenshot of the first screen.
    """
    target = browser.call("Target.createTarget", {"url": "about:blank"})["targetId"]
    session = browser.call("Target.attachToTarget", {"targetId": target, "flatten": True})[
        "sessionId"
    ]
    first = len(browser.events)
    for domain in ("Runtime", "Log", "Network", "Page"):
        browser.call(f"{domain}.enable", session=session)
    url = page.resolve().as_uri()
    nav = browser.call("Page.navigate", {"url": url}, session=session)
    assert "errorText" not in nav, nav
    browser.wait_event("Page.loadEventFired", session)
    found = browser.call(
        "Runtime.evaluate",
        {"expression": _IMAGES_JS, "awaitPromise": True, "returnByValue": True},
        session=session,
    )
    assert "exceptionDetails" not in found, found["exceptionDetails"]
    shot = base64.b64decode(
        browser.call("Page.captureScreenshot", {"format": "png"}, session=session)["data"]
    )
    problems = []
    for sid, method, params in browser.events[first:]:
        if sid != session:
            continue
        if method == "Runtime.exceptionThrown":
            details = params["exceptionDetails"]
            problems.append(
                f"exception: {details.get('exception', {}).get('description')}"
                f" ({details.get('text')})"
            )
        elif method == "Runtime.consoleAPICalled" and params["type"] in ("error", "assert"):
            args = [a.get("value", a.get("description")) for a in params.get("args", [])]
            problems.append(f"console.{params['type']}: {args}")
        elif method == "Log.entryAdded" and params["entry"]["level"] == "error":
            problems.append(
                f"log error: {params['entry'].get('text')} ({params['entry'].get('url', '')})"
            )
        elif method == "Network.loadingFailed":
            problems.append(f"failed load: {params.get('errorText')}")
        elif method == "Network.requestWillBeSent":
            req = params["request"]["url"]
            if req != url and not req.startswith("data:"):
                problems.append(f"request off the page: {req[:120]}")
    browser.call("Target.closeTarget", {"targetId": target})
    return found["result"]["value"], problems, shot


def png_size(src: str) -> tuple[int, int]:
    """Width and height from the IHDR chunk of a base64 PNG data URI, read without any
    image library (PNG specification, section 11.2.2)."""
    raw = base64.b64decode(src.split(",", 1)[1])
    assert raw[:8] == b"\x89PNG\r\n\x1a\n" and raw[12:16] == b"IHDR"
    w, h = struct.unpack(">II", raw[16:24])
    return int(w), int(h)


@pytest.fixture(scope="module")
def short_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("browser") / "run"
    res = CliRunner().invoke(app, ["run", "--set", "duration=5", "-o", str(out)], env=ENV)
    assert res.exit_code == 0, res.output
    return out


def test_the_report_renders_with_no_console_error_and_every_figure(
    browser: Chromium, short_run: Path
) -> None:
    page, problems, shot = render(browser, short_run / "report.html")
    assert problems == []
    assert page["title"] and page["textLength"] > 0
    assert page["missing"] == []  # no figure replaced by a "not drawn" note
    assert page["claimRows"] > 0
    names = [img["figure"] for img in page["images"]]
    assert names == [name for name, _, _ in FIGURES]  # all of them, in report order
    assert {"shaft_rates", "thrust_error"} <= set(names)
    for img in page["images"]:
        label = img["figure"]
        assert img["src"].startswith("data:image/png;base64,"), label
        assert img["complete"] and img["decoded"], (label, img["reason"])
        # the browser decoded the picture the bytes describe
        assert (img["naturalWidth"], img["naturalHeight"]) == png_size(img["src"]), label
        assert img["naturalWidth"] > 0 and img["naturalHeight"] > 0, label
        assert img["shownWidth"] > 0 and img["shownHeight"] > 0, label  # laid out, visible
    # the first screen shows something: not one flat colour
    with Image.open(io.BytesIO(shot)) as im:
        lo, hi = cast(tuple[int, int], im.convert("L").getextrema())
    assert hi > lo


def test_the_harness_sees_console_errors_broken_images_and_requests(
    browser: Chromium, tmp_path: Path
) -> None:
    """The check above is not vacuous: a page with each kind of fault is caught."""
    good = base64.b64encode(_tiny_png()).decode()
    page = tmp_path / "bad.html"
    page.write_text(
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>bad</title>"
        "<link rel='icon' href='data:,'></head><body>"
        f"<img data-figure='good' src='data:image/png;base64,{good}'>"
        "<img data-figure='broken' src='data:image/png;base64,iVBORw0KGgoAAAA'>"
        "<img data-figure='absent' src='absent.png'>"
        "<script>console.error('an error'); null.x;</script>"
        "</body></html>",
        encoding="utf-8",
    )
    found, problems, _ = render(browser, page)
    text = "\n".join(problems)
    assert "console.error: ['an error']" in text
    assert "exception:" in text and "null" in text
    assert "request off the page" in text and "absent.png" in text
    assert "failed load" in text
    by_name = {img["figure"]: img for img in found["images"]}
    assert by_name["good"]["decoded"] and by_name["good"]["naturalWidth"] == 3
    assert not by_name["broken"]["decoded"] and by_name["broken"]["naturalWidth"] == 0
    assert not by_name["absent"]["decoded"]


def _tiny_png() -> bytes:
    buf = io.BytesIO()
    Image.new("RGB", (3, 2), (200, 10, 10)).save(buf, format="PNG")
    return buf.getvalue()


def test_a_missing_chromium_fails_and_says_how_to_install_it(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.delenv(CHROMIUM_ENV, raising=False)
    with pytest.raises(pytest.fail.Exception, match=r"apt-get install -y chromium"):
        chromium_path()
    monkeypatch.setenv(CHROMIUM_ENV, str(tmp_path / "no-such-chromium"))
    with pytest.raises(pytest.fail.Exception, match=r"AUVTRACK_CHROMIUM"):
        chromium_path()
