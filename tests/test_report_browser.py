"""The report of the real Corridor and SPEDTEST data, opened in headless Chromium with the
network cut off, driven over the DevTools protocol (a websocket).

Asserts: no console error or uncaught exception, every chart element holds a non-empty SVG,
no request left the page (every request the page made is its own file:// URL), the first
section is Findings and its interval charts rendered, and a tooltip appears when the mouse is
over a mark. Keeps a screenshot of the top of the report in tests/artifacts/report-top.png
(the README's docs/report-top.png is made from a real lake by docs/screenshot.py).

Needs Debian's `chromium` (CI installs it) and the `websocket-client` package; skips with
the reason when either is absent.
"""

from __future__ import annotations

import base64
import contextlib
import json
import shutil
import subprocess
import tempfile
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from vpr_analytics.engine import Engine
from vpr_analytics.report.build import write_report

REPO = Path(__file__).resolve().parents[1]
ARTIFACTS = REPO / "tests" / "artifacts"
CHROMIUM_FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--disable-default-apps", "--disable-extensions", "--mute-audio",
    # every host name resolves to nothing: no request can reach the network
    "--host-resolver-rules=MAP * ~NOTFOUND",
    "--remote-debugging-port=0", "--remote-allow-origins=*", "--window-size=1280,900",
]


def chromium_binary() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    pytest.skip("headless Chromium not installed (Debian: apt-get install -y chromium; CI installs it)")


class DevTools:
    """A minimal DevTools protocol client: commands with ids, events collected as they arrive."""

    def __init__(self, ws_url: str):
        websocket = pytest.importorskip("websocket", reason="the websocket-client package is needed to drive Chromium")
        self.ws = websocket.create_connection(ws_url, timeout=60, suppress_origin=True)
        self.next_id = 0
        self.events: list[dict[str, Any]] = []

    def call(self, method: str, **params: Any) -> dict[str, Any]:
        self.next_id += 1
        self.ws.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            message = json.loads(self.ws.recv())
            if message.get("id") == self.next_id:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return message.get("result", {})
            if "method" in message:
                self.events.append(message)

    def evaluate(self, expression: str) -> Any:
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in result:
            raise RuntimeError(f"page script failed: {result['exceptionDetails']}")
        return result["result"].get("value")

    def wait_for(self, expression: str, timeout: float = 90.0) -> Any:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            value = self.evaluate(expression)
            if value:
                return value
            time.sleep(0.2)
        raise AssertionError(f"timed out waiting for {expression}")

    def close(self) -> None:
        self.ws.close()


@pytest.fixture
def browser() -> Iterator[DevTools]:
    """A fresh headless Chromium (own profile folder) and a DevTools session on its page."""
    with launch(chromium_binary()) as tools:
        yield tools


@contextlib.contextmanager
def launch(binary: str) -> Iterator[DevTools]:
    """Start headless Chromium with CHROMIUM_FLAGS and its own profile; a DevTools session on its page."""
    profile = Path(tempfile.mkdtemp(prefix="vpr-chromium-"))
    proc = subprocess.Popen([binary, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "about:blank"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        port_file = profile / "DevToolsActivePort"
        deadline = time.monotonic() + 30
        while not (port_file.exists() and port_file.read_text().strip()) and time.monotonic() < deadline:
            if proc.poll() is not None:
                raise RuntimeError(f"chromium exited with status {proc.returncode} before opening DevTools")
            time.sleep(0.1)
        port = int(port_file.read_text().split()[0])
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as resp:
            targets = json.load(resp)
        page = next(t for t in targets if t.get("type") == "page")
        tools = DevTools(page["webSocketDebuggerUrl"])
        for domain in ("Page", "Runtime", "Log", "Network"):
            tools.call(f"{domain}.enable")
        yield tools
        tools.close()
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
        shutil.rmtree(profile, ignore_errors=True)


def open_page(tools: DevTools, path: Path) -> None:
    tools.call("Page.navigate", url=path.resolve().as_uri())
    tools.wait_for("document.readyState === 'complete'")


def console_errors(tools: DevTools) -> list[str]:
    errors = []
    for event in tools.events:
        method, params = event["method"], event.get("params", {})
        if method == "Runtime.consoleAPICalled" and params.get("type") in ("error", "assert"):
            errors.append(" ".join(str(a.get("value", a.get("description", ""))) for a in params.get("args", [])))
        elif method == "Runtime.exceptionThrown":
            errors.append(str(params.get("exceptionDetails", {}).get("exception", {}).get("description", params)))
        elif method == "Log.entryAdded" and params.get("entry", {}).get("level") == "error":
            errors.append(params["entry"].get("text", ""))
    return errors


def foreign_requests(tools: DevTools, page: Path) -> list[str]:
    """URLs the page requested other than its own file (and inline data: URLs)."""
    own = page.resolve().as_uri()
    urls = [e["params"]["request"]["url"] for e in tools.events if e["method"] == "Network.requestWillBeSent"]
    return [u for u in urls if u != own and not u.startswith("data:")]


CHART_CHECK = """
Array.from(document.querySelectorAll('figure.chart')).map(function (fig) {
  var svg = fig.querySelector('.vega svg');
  var box = svg ? svg.getBoundingClientRect() : {width: 0, height: 0};
  return {id: fig.id, name: fig.getAttribute('data-name'), rendered: fig.querySelector('.vega').getAttribute('data-rendered'),
          width: box.width, height: box.height,
          marks: svg ? svg.querySelectorAll('path, rect, line, text, circle').length : 0};
})
"""


def test_harness_sees_a_request_leaving(browser: DevTools, tmp_path: Path) -> None:
    """Control: a page that tries to load a remote image is caught (the request is logged, and
    the host resolver mapping to NOTFOUND means nothing reaches the network)."""
    page = tmp_path / "leaky.html"
    page.write_text("<!doctype html><html><body><img src='http://example.invalid/pixel.png'>"
                    "<script>console.error('control error')</script></body></html>")
    open_page(browser, page)
    time.sleep(0.5)
    browser.evaluate("1")  # drain events
    assert any("example.invalid" in u for u in foreign_requests(browser, page))
    assert any("control error" in e for e in console_errors(browser))


@pytest.mark.slow
def test_real_report_renders_offline(browser: DevTools, real_lake, tmp_path: Path) -> None:
    from tests.test_report_real import analysed_copy

    lake = analysed_copy(real_lake, tmp_path / "lake")
    out = tmp_path / "report.html"
    with Engine(lake.root) as engine:
        result = write_report(engine, lake, ["corridor", "spedtest"], out)
    assert result.n_charts >= 8

    open_page(browser, out)
    state = browser.wait_for("document.body.getAttribute('data-charts')")
    charts = browser.evaluate(CHART_CHECK)
    errors = console_errors(browser)
    assert state == "done", errors
    assert errors == []
    assert len(charts) == result.n_charts
    empty = [c for c in charts if not (c["rendered"] == "yes" and c["width"] > 50 and c["height"] > 50 and c["marks"] > 5)]
    assert empty == [], empty
    assert foreign_requests(browser, out) == []

    # the report leads with its findings: first section, its sentences, its interval charts drawn
    first = browser.evaluate("document.querySelector('main section').id")
    assert first == "findings"
    verdicts = browser.evaluate("Array.from(document.querySelectorAll('#findings li')).map(function (li) {"
                                " return li.getAttribute('data-verdict'); })")
    assert verdicts.count("reference") == 2 and len(verdicts) >= 6
    intervals = [c for c in charts if c["name"] == "findings-intervals"]
    assert len(intervals) == 2
    for chart in intervals:  # a rule and a dot per system, in the findings section
        assert chart["rendered"] == "yes" and chart["marks"] > 40
        assert browser.evaluate(f"document.getElementById('{chart['id']}').closest('section').id") == "findings"

    # a tooltip appears over a heat-map cell
    where = browser.evaluate("""(function () {
      var fig = document.querySelector("figure[data-name='complementarity-heatmap']");
      var cell = fig.querySelector('.mark-rect path');
      cell.scrollIntoView({block: 'center'});
      var r = cell.getBoundingClientRect(); return {x: r.left + r.width / 2, y: r.top + r.height / 2};
    })()""")
    browser.call("Input.dispatchMouseEvent", type="mouseMoved", x=where["x"], y=where["y"])
    tip = browser.wait_for("(function () { var t = document.querySelector('.vtip');"
                           " return t.style.display === 'block' ? t.textContent : ''; })()", timeout=10)
    assert "C_BA" in tip and "Primary A" in tip

    browser.evaluate("window.scrollTo(0, 0)")
    browser.call("Emulation.setDeviceMetricsOverride", width=1280, height=900, deviceScaleFactor=1, mobile=False)
    shot = base64.b64decode(browser.call("Page.captureScreenshot", format="png")["data"])
    assert shot[:8] == b"\x89PNG\r\n\x1a\n"
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    (ARTIFACTS / "report-top.png").write_bytes(shot)
