"""Open run reports in headless Chromium and say whether each one shows.

    python report_in_chromium.py --chromium /usr/bin/chromium DIR [DIR ...]

For every DIR (a run directory with index.html and figures/) it opens
file://DIR/index.html over the Chrome DevTools Protocol, waits for the load
event and checks that

* every figure file in DIR/figures has exactly one <img> on the page and
  every <img> decoded (complete, naturalWidth > 0); inline <svg>, <object>
  and <canvas> elements, which the page does not use today, must not be
  empty either;
* the page logged nothing to the console, threw no exception, and no load
  failed (Runtime.consoleAPICalled, Runtime.exceptionThrown, Log.entryAdded,
  Network.loadingFailed);
* a full-page screenshot, saved as DIR/screenshot.png, is a PNG of the
  page's whole height.

It prints `ok DIR: N figures, screenshot WxH` for a report that passed and
one `FAIL DIR: problem` line per problem of one that did not, and exits 0
when every report passed, 1 when one failed, 2 when Chromium could not be
driven at all.
"""

import argparse
import asyncio
import base64
import json
import os
import pathlib
import shutil
import signal
import struct
import subprocess
import sys
import tempfile

import websockets

STEP_TIMEOUT_S = 30.0
STARTUP_TIMEOUT_S = 30.0
# The page is at most 1260 px wide (its style's max-width) plus margins: a
# window this wide shows the figures at their own 1200 px.
WINDOW = (1320, 1000)
# The smallest screenshot that can hold a page with figures: an empty white
# page of that size compresses to a few kB.
MIN_SCREENSHOT_BYTES = 20_000
FIGURE_SUFFIXES = (".png", ".svg", ".jpg", ".jpeg", ".webp")

# What the page shows, read in the page after its load event.
PAGE_PROBE = """(() => {
  const imgs = [...document.images].map(i => ({
    src: i.getAttribute('src'), url: i.currentSrc || i.src,
    complete: i.complete, naturalWidth: i.naturalWidth,
    naturalHeight: i.naturalHeight}));
  const box = e => { const r = e.getBoundingClientRect(); return r.width * r.height; };
  const inline = [...document.querySelectorAll('svg, object, canvas')].map(e => ({
    tag: e.tagName.toLowerCase(),
    empty: box(e) === 0 || (e.tagName === 'svg' && e.childElementCount === 0)
      || (e.tagName === 'OBJECT' && !e.contentDocument)
      || (e.tagName === 'CANVAS' && (e.width === 0 || e.height === 0))}));
  return {imgs, inline, title: document.title,
          figures: document.querySelectorAll('figure').length};
})()"""


class DriverError(Exception):
    """Chromium could not be started or driven (not a defect of a report)."""


class DevTools:
    """One browser-level DevTools connection; commands to a page go with its
    session id, and every event is kept for the session that raised it."""

    def __init__(self, ws):
        self.ws = ws
        self.next_id = 0
        self.replies = {}
        self.events = []
        self.waiters = []
        self.reader = asyncio.create_task(self._read())

    async def _read(self):
        try:
            async for raw in self.ws:
                msg = json.loads(raw)
                if "id" in msg:
                    fut = self.replies.pop(msg["id"], None)
                    if fut and not fut.done():
                        fut.set_result(msg)
                    continue
                self.events.append(msg)
                for method, session, fut in list(self.waiters):
                    if msg.get("method") == method and msg.get("sessionId") == session:
                        if not fut.done():
                            fut.set_result(msg)
        except websockets.ConnectionClosed:
            pass
        finally:
            for fut in list(self.replies.values()):
                if not fut.done():
                    fut.set_exception(DriverError("DevTools connection closed"))

    async def call(self, method, params=None, session=None):
        self.next_id += 1
        msg = {"id": self.next_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        fut = asyncio.get_running_loop().create_future()
        self.replies[self.next_id] = fut
        await self.ws.send(json.dumps(msg))
        try:
            reply = await asyncio.wait_for(fut, STEP_TIMEOUT_S)
        except asyncio.TimeoutError as e:
            raise DriverError(f"{method}: no reply in {STEP_TIMEOUT_S:.0f} s") from e
        if "error" in reply:
            raise DriverError(f"{method}: {reply['error']}")
        return reply.get("result", {})

    def expect(self, method, session):
        """A future for the next `method` event of `session`; register it
        before the command that raises the event."""
        fut = asyncio.get_running_loop().create_future()
        self.waiters.append((method, session, fut))
        return fut

    def events_of(self, session):
        return [e for e in self.events if e.get("sessionId") == session]


def start_chromium(chromium, profile, log):
    args = [
        chromium,
        # The new headless mode is the browser itself without a window, so it
        # renders as a user's Chromium does.
        "--headless=new",
        # Tests run as root in a container, where Chromium's sandbox cannot
        # start (it refuses root without a user namespace).
        "--no-sandbox",
        # No GPU in a container: rasterise in software from the start instead
        # of probing for one and logging the failure.
        "--disable-gpu",
        # Port 0: the system picks a free port and Chromium writes it to
        # DevToolsActivePort in the profile, so parallel runs never collide.
        "--remote-debugging-port=0",
        # A fresh profile per run: no state from, and no lock on, another's.
        f"--user-data-dir={profile}",
        f"--window-size={WINDOW[0]},{WINDOW[1]}",
        # No first-run dialogs, update checks or sync traffic during the test.
        "--no-first-run",
        "--no-default-browser-check",
        "--disable-background-networking",
        "--disable-sync",
        "--disable-component-update",
        "about:blank",
    ]
    return subprocess.Popen(
        args,
        stdin=subprocess.DEVNULL,
        stdout=log,
        stderr=log,
        start_new_session=True,
    )


async def browser_endpoint(proc, profile, log_path):
    """The ws:// address of the browser, once it wrote DevToolsActivePort."""
    port_file = pathlib.Path(profile) / "DevToolsActivePort"
    loop = asyncio.get_running_loop()
    deadline = loop.time() + STARTUP_TIMEOUT_S
    while loop.time() < deadline:
        if proc.poll() is not None:
            raise DriverError(
                f"chromium exited with {proc.returncode} before DevTools was up; "
                f"its output: {tail(log_path)}"
            )
        lines = port_file.read_text().split("\n") if port_file.exists() else []
        if len(lines) >= 2 and lines[0].strip().isdigit() and lines[1].strip():
            return f"ws://127.0.0.1:{lines[0].strip()}{lines[1].strip()}"
        await asyncio.sleep(0.05)
    raise DriverError(
        f"chromium wrote no {port_file} in {STARTUP_TIMEOUT_S:.0f} s; its output: {tail(log_path)}"
    )


def tail(path, lines=20):
    try:
        return " | ".join(pathlib.Path(path).read_text(errors="replace").splitlines()[-lines:])
    except OSError as e:
        return f"(unreadable: {e})"


def figure_files(report):
    fig_dir = report / "figures"
    if not fig_dir.is_dir():
        return []
    return sorted(p.name for p in fig_dir.iterdir() if p.suffix.lower() in FIGURE_SUFFIXES)


def png_size(data):
    """(width, height) of PNG bytes, or None when they are not a PNG."""
    if len(data) < 24 or data[:8] != b"\x89PNG\r\n\x1a\n" or data[12:16] != b"IHDR":
        return None
    return struct.unpack(">II", data[16:24])


def describe_event(e, urls):
    """One line for a console message, exception, log entry or failed load;
    `urls` maps request ids to the URLs requested."""
    method, p = e["method"], e.get("params", {})
    if method == "Runtime.consoleAPICalled":
        text = " ".join(str(a.get("value", a.get("description", a.get("type")))) for a in p.get("args", []))
        return f"console.{p.get('type')}: {text}"
    if method == "Runtime.exceptionThrown":
        d = p.get("exceptionDetails", {})
        text = d.get("exception", {}).get("description") or d.get("text") or ""
        return f"exception: {text.splitlines()[0] if text else '(no text)'}"
    if method == "Log.entryAdded":
        entry = p.get("entry", {})
        return f"log {entry.get('level')} ({entry.get('source')}): {entry.get('text')} {entry.get('url', '')}".rstrip()
    if method == "Network.loadingFailed":
        url = urls.get(p.get("requestId"), f"request {p.get('requestId')}")
        return f"load failed: {p.get('type')} {url}: {p.get('errorText')}"
    return method


PROBLEM_EVENTS = (
    "Runtime.consoleAPICalled",
    "Runtime.exceptionThrown",
    "Log.entryAdded",
    "Network.loadingFailed",
)


async def check_report(dt, report):
    """The problems of one report and what it showed (figures, screenshot
    size); writes report/screenshot.png."""
    problems = []
    index = report / "index.html"
    if not index.is_file():
        return [f"no {index}"], None
    target = await dt.call("Target.createTarget", {"url": "about:blank"})
    attached = await dt.call("Target.attachToTarget", {"targetId": target["targetId"], "flatten": True})
    session = attached["sessionId"]
    try:
        for domain in ("Page", "Runtime", "Log", "Network"):
            await dt.call(f"{domain}.enable", {}, session)
        loaded = dt.expect("Page.loadEventFired", session)
        nav = await dt.call("Page.navigate", {"url": index.resolve().as_uri()}, session)
        if nav.get("errorText"):
            return [f"navigation to {index} failed: {nav['errorText']}"], None
        try:
            await asyncio.wait_for(loaded, STEP_TIMEOUT_S)
        except asyncio.TimeoutError:
            return [f"no load event in {STEP_TIMEOUT_S:.0f} s"], None
        page = await evaluate(dt, session, PAGE_PROBE)
        problems += figure_problems(page, figure_files(report))
        shot_problems, shot = await screenshot(dt, session, report)
        problems += shot_problems
        # Events raised while the page loaded or was measured: all arrived
        # before the replies above, in the connection's order.
        events = dt.events_of(session)
        urls = {
            e["params"]["requestId"]: e["params"]["request"]["url"]
            for e in events
            if e.get("method") == "Network.requestWillBeSent"
        }
        problems += [describe_event(e, urls) for e in events if e.get("method") in PROBLEM_EVENTS]
    finally:
        await dt.call("Target.closeTarget", {"targetId": target["targetId"]})
    shown = len(page["imgs"]) + len(page["inline"])
    return problems, f"{shown} figures, screenshot {shot[0]}x{shot[1]}" if shot else None


async def evaluate(dt, session, expression):
    r = await dt.call("Runtime.evaluate", {"expression": expression, "returnByValue": True}, session)
    if "exceptionDetails" in r:
        raise DriverError(f"the page probe threw: {r['exceptionDetails']}")
    return r["result"]["value"]


def figure_problems(page, files):
    problems = []
    imgs = page["imgs"]
    for img in imgs:
        if not (img["complete"] and img["naturalWidth"] > 0 and img["naturalHeight"] > 0):
            problems.append(
                f"figure {img['src']} did not load (complete {img['complete']}, "
                f"naturalWidth {img['naturalWidth']})"
            )
    for el in page["inline"]:
        if el["empty"]:
            problems.append(f"an inline <{el['tag']}> is empty")
    shown = [img["src"] for img in imgs] + [f"<{el['tag']}>" for el in page["inline"]]
    if len(shown) != len(files):
        problems.append(f"{len(shown)} figures on the page {shown}, {len(files)} files in figures/ {files}")
    on_page = {pathlib.PurePosixPath(img["src"] or "").name for img in imgs}
    for name in sorted(set(files) - on_page):
        problems.append(f"figures/{name} is not on the page")
    for name in sorted(on_page - set(files)):
        problems.append(f"the page shows {name}, which figures/ does not hold")
    if page["figures"] != len(imgs):
        problems.append(f"{page['figures']} <figure> elements but {len(imgs)} images")
    return problems


async def screenshot(dt, session, report):
    """The problems of a full-page screenshot saved as report/screenshot.png,
    and its (width, height)."""
    metrics = await dt.call("Page.getLayoutMetrics", {}, session)
    content = metrics["cssContentSize"]
    width, height = int(content["width"]), int(content["height"])
    shot = await dt.call(
        "Page.captureScreenshot",
        {
            "format": "png",
            "captureBeyondViewport": True,
            "clip": {"x": 0, "y": 0, "width": width, "height": height, "scale": 1},
        },
        session,
    )
    data = base64.b64decode(shot["data"])
    path = report / "screenshot.png"
    path.write_bytes(data)
    size = png_size(data)
    if size is None:
        return [f"{path} is not a PNG"], None
    problems = []
    if len(data) < MIN_SCREENSHOT_BYTES:
        problems.append(f"{path} is only {len(data)} bytes")
    if abs(size[1] - height) > 1 or size[1] <= WINDOW[1]:
        problems.append(f"{path} is {size[0]}x{size[1]}, not the whole page ({width}x{height} CSS px)")
    return problems, size


async def run(chromium, reports):
    profile = tempfile.mkdtemp(prefix="nbeam-chromium-")
    log_path = pathlib.Path(profile) / "chromium.log"
    log = open(log_path, "wb")
    proc = start_chromium(chromium, profile, log)
    failed = False
    try:
        url = await browser_endpoint(proc, profile, log_path)
        # A full-page screenshot is several MB of base64 in one message.
        async with websockets.connect(url, max_size=None, open_timeout=STEP_TIMEOUT_S) as ws:
            dt = DevTools(ws)
            for report in reports:
                problems, shown = await check_report(dt, report)
                for p in problems:
                    print(f"FAIL {report}: {p}", flush=True)
                if not problems:
                    print(f"ok {report}: {shown}", flush=True)
                failed |= bool(problems)
            try:
                await dt.call("Browser.close")
            except DriverError:
                pass  # it may close the connection before it replies
    finally:
        stop(proc)
        log.close()
        shutil.rmtree(profile, ignore_errors=True)
    return failed


def stop(proc):
    """End the Chromium this driver started and its helper processes (its
    own session's group)."""
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        return
    try:
        os.killpg(proc.pid, signal.SIGKILL)  # helpers left behind, if any
    except ProcessLookupError:
        pass


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--chromium", default="chromium")
    ap.add_argument("reports", nargs="+", type=pathlib.Path)
    args = ap.parse_args()
    try:
        failed = asyncio.run(run(args.chromium, args.reports))
    except (DriverError, OSError) as e:
        print(f"driver error: {e}", flush=True)
        return 2
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
