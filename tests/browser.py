"""A page loaded in headless Chromium, driven over the DevTools protocol (a websocket): what
the page logged as errors, and whether each of its images decoded.

Chromium is started with a throw-away profile and every background service off (no network
of its own), on a DevTools port it picks (``--remote-debugging-port=0``; the port is read
from the profile's ``DevToolsActivePort``). The browser is closed through the protocol, its
process group ended if it does not exit.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

REQUIRED_ENV = "PEDICTL_TEST_BROWSER_REQUIRED"  # "1": a missing browser fails the test
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-extensions", "--remote-debugging-port=0")


def find_chromium() -> str | None:
    """The Chromium executable on PATH (Debian's ``chromium``), or None."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


@dataclasses.dataclass
class PageCheck:
    """What the browser saw: the document's title, every <img> (src, decoded, naturalWidth
    [px]), every resource URL it fetched, and the errors logged (console, exceptions, failed
    loads)."""

    title: str
    images: list[dict[str, Any]]
    resources: list[str]
    errors: list[str]


class _DevTools:
    """One page target's DevTools session: commands in order, events kept as they come."""

    def __init__(self, ws_url: str, timeout_s: float) -> None:
        import websocket  # websocket-client, from the test extra

        self.ws = websocket.create_connection(ws_url, timeout=timeout_s, suppress_origin=True)
        self.next_id = 0
        self.events: list[dict[str, Any]] = []

    def call(self, method: str, **params: Any) -> dict[str, Any]:
        self.next_id += 1
        self.ws.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == self.next_id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            if "method" in msg:
                self.events.append(msg)

    def wait_event(self, method: str, deadline: float) -> None:
        while not any(e["method"] == method for e in self.events):
            if time.monotonic() > deadline:
                raise TimeoutError(f"no {method} in time")
            msg = json.loads(self.ws.recv())
            if "method" in msg:
                self.events.append(msg)


def _errors(events: list[dict[str, Any]]) -> list[str]:
    out = []
    for e in events:
        p = e.get("params", {})
        if e["method"] == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
            out.append("console: " + " ".join(str(a.get("value", a.get("description", ""))) for a in p.get("args", [])))
        elif e["method"] == "Runtime.exceptionThrown":
            out.append("exception: " + str(p.get("exceptionDetails", {}).get("text", "")))
        elif e["method"] == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
            entry = p["entry"]
            out.append(f"log: {entry.get('text', '')} {entry.get('url', '')}".strip())
    return out


_PROBE = """(async () => {
  const imgs = Array.from(document.images);
  const decoded = await Promise.all(imgs.map(i => i.decode().then(() => true, () => false)));
  return JSON.stringify({
    title: document.title,
    images: imgs.map((i, k) => ({src: i.getAttribute('src'), decoded: decoded[k],
                                 naturalWidth: i.naturalWidth, naturalHeight: i.naturalHeight})),
    resources: performance.getEntriesByType('resource').map(r => r.name),
  });
})()"""


def check_page(path: Path, chromium: str, timeout_s: float = 30.0) -> PageCheck:
    """Load the file ``path`` in headless Chromium and report what it saw (:class:`PageCheck`)."""
    profile = tempfile.mkdtemp(prefix="pedictl-chromium-")
    log = tempfile.TemporaryFile()  # chromium's stderr: a file, so a chatty browser never blocks
    proc = subprocess.Popen([chromium, *FLAGS, f"--user-data-dir={profile}", "about:blank"],
                            stdout=subprocess.DEVNULL, stderr=log,
                            start_new_session=True)  # its own group: its helpers end with it
    deadline = time.monotonic() + timeout_s
    dev = None
    try:
        port_file = Path(profile) / "DevToolsActivePort"
        while not (port_file.exists() and port_file.read_text().count("\n") >= 1):
            if proc.poll() is not None:
                log.seek(0)
                raise RuntimeError(f"chromium exited {proc.returncode}: "
                                   f"{log.read().decode(errors='replace')[-2000:]}")
            if time.monotonic() > deadline:
                raise TimeoutError("chromium did not open its DevTools port")
            time.sleep(0.05)
        port = int(port_file.read_text().splitlines()[0])
        pages: list[dict[str, Any]] = []
        while not pages:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=5) as r:
                pages = [t for t in json.load(r) if t.get("type") == "page"]
            if not pages and time.monotonic() > deadline:
                raise TimeoutError("chromium opened no page")
        dev = _DevTools(pages[0]["webSocketDebuggerUrl"], timeout_s)
        for domain in ("Runtime", "Log", "Page"):
            dev.call(f"{domain}.enable")
        dev.events.clear()  # about:blank's own events
        dev.call("Page.navigate", url=path.resolve().as_uri())
        dev.wait_event("Page.loadEventFired", deadline)
        res = dev.call("Runtime.evaluate", expression=_PROBE, awaitPromise=True, returnByValue=True)
        if "exceptionDetails" in res:
            raise RuntimeError(f"the probe failed: {res['exceptionDetails']}")
        seen = json.loads(res["result"]["value"])
        dev.call("Runtime.evaluate", expression="0")  # drain events logged meanwhile
        return PageCheck(seen["title"], seen["images"], seen["resources"], _errors(dev.events))
    finally:
        if dev is not None:
            try:
                dev.ws.send(json.dumps({"id": 10**6, "method": "Browser.close"}))
                dev.ws.close()
            except Exception:
                pass
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            pass
        try:  # whatever of the group it started is still there (a hung browser, a helper)
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        proc.wait(timeout=10)
        log.close()
        shutil.rmtree(profile, ignore_errors=True)
