"""A headless Chromium driven over the DevTools protocol, for the browser tests.

The browser is Debian's `chromium`, started with --remote-debugging-pipe: the
protocol's JSON messages, each ended by a NUL byte, go over the child's file
descriptors 3 (commands in) and 4 (replies and events out), so no port, no
websocket library and nothing from the network is needed.

    with Browser() as browser:
        page = browser.new_page()
        page.navigate("http://127.0.0.1:8080/")
        page.wait_for("document.querySelectorAll('tr').length > 3")
        rows = page.evaluate("document.querySelectorAll('tr').length")
        page.screenshot("out/sweeps.png")
"""

import base64
import json
import os
import shutil
import subprocess
import tempfile
import time


class BrowserError(RuntimeError):
    pass


def find_chromium():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


class Browser:
    """One headless Chromium with a fresh profile; a context manager."""

    def __init__(self, executable=None, width=1280, height=900):
        self.executable = executable or find_chromium()
        if not self.executable:
            raise BrowserError("no chromium on PATH (Debian: apt-get install chromium)")
        self.width, self.height = width, height
        self._next_id = 0
        self._buffer = b""
        self._events = []

    def __enter__(self):
        self._profile = tempfile.mkdtemp(prefix="clpsweep-chromium-")
        commands_r, commands_w = os.pipe()  # us -> browser (its fd 3)
        replies_r, replies_w = os.pipe()    # browser -> us (its fd 4)

        def child_fds():
            # Through fresh descriptors first, in case the pipes are 3 and 4 crossed.
            commands, replies = os.dup(commands_r), os.dup(replies_w)
            os.dup2(commands, 3)
            os.dup2(replies, 4)

        args = [
            self.executable, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
            "--no-first-run", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", "--disable-extensions", "--disable-default-apps",
            "--mute-audio", "--hide-scrollbars", f"--user-data-dir={self._profile}",
            f"--window-size={self.width},{self.height}", "--remote-debugging-pipe",
            "about:blank",
        ]
        self._process = subprocess.Popen(
            # fds 3 and 4 are set in the child before the others are closed;
            # passing them keeps them open.
            args, preexec_fn=child_fds, pass_fds=(3, 4),
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(commands_r)
        os.close(replies_w)
        self._out = os.fdopen(commands_w, "wb", buffering=0)
        self._in = os.fdopen(replies_r, "rb", buffering=0)
        return self

    def __exit__(self, *exc):
        try:
            self.call("Browser.close", timeout=5)
        except Exception:  # noqa: BLE001 - closing is best effort
            pass
        try:
            self._process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.wait()
        self._out.close()
        self._in.close()
        shutil.rmtree(self._profile, ignore_errors=True)

    # ------------------------------------------------------------ protocol

    def _read_message(self, deadline):
        while b"\0" not in self._buffer:
            if time.monotonic() > deadline:
                raise BrowserError("the browser did not answer in time")
            chunk = self._in.read(65536)
            if not chunk:
                raise BrowserError("the browser closed its pipe")
            self._buffer += chunk
        message, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(message)

    def call(self, method, params=None, session=None, timeout=30):
        self._next_id += 1
        message = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            message["sessionId"] = session
        self._out.write(json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            reply = self._read_message(deadline)
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise BrowserError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self._events.append(reply)

    def new_page(self):
        target = self.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        session = self.call("Target.attachToTarget",
                            {"targetId": target, "flatten": True})["sessionId"]
        page = Page(self, session)
        page.call("Page.enable")
        page.call("Runtime.enable")
        page.call("Emulation.setDeviceMetricsOverride",
                  {"width": self.width, "height": self.height, "deviceScaleFactor": 1,
                   "mobile": False})
        return page

    def events(self, method=None, session=None):
        """The events seen so far (and forgets them), of a method and session if given."""
        kept, taken = [], []
        for e in self._events:
            match = (method is None or e.get("method") == method) and (
                session is None or e.get("sessionId") == session)
            (taken if match else kept).append(e)
        self._events = kept
        return taken


class Page:
    def __init__(self, browser, session):
        self.browser, self.session = browser, session

    def call(self, method, params=None, timeout=30):
        return self.browser.call(method, params, session=self.session, timeout=timeout)

    def navigate(self, url, timeout=30):
        self.browser.events("Page.loadEventFired", self.session)
        result = self.call("Page.navigate", {"url": url})
        if result.get("errorText"):
            raise BrowserError(f"cannot open {url}: {result['errorText']}")
        self.wait_for("document.readyState === 'complete'", timeout=timeout)

    def evaluate(self, expression, timeout=30):
        """The value of a JavaScript expression (awaited if it is a promise)."""
        result = self.call("Runtime.evaluate", {"expression": expression, "returnByValue": True,
                                                "awaitPromise": True}, timeout=timeout)
        if "exceptionDetails" in result:
            details = result["exceptionDetails"]
            text = details.get("exception", {}).get("description") or details.get("text")
            raise BrowserError(f"{expression}: {text}")
        return result["result"].get("value")

    def wait_for(self, condition, timeout=30, interval=0.1):
        """Waits until a JavaScript expression is true; BrowserError after the timeout."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                if self.evaluate(f"Boolean({condition})"):
                    return
            except BrowserError:
                pass  # the page may be between documents
            if time.monotonic() > deadline:
                raise BrowserError(f"timed out waiting for {condition}")
            time.sleep(interval)

    def screenshot(self, path, full_page=False):
        """A PNG of the viewport, or of the whole page with full_page."""
        params = {"format": "png"}
        if full_page:
            size = self.call("Page.getLayoutMetrics")["cssContentSize"]
            params["captureBeyondViewport"] = True
            params["clip"] = {"x": 0, "y": 0, "width": size["width"], "height": size["height"],
                              "scale": 1}
        data = self.call("Page.captureScreenshot", params)["data"]
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        with open(path, "wb") as f:
            f.write(base64.b64decode(data))
        return path

    def element_screenshot(self, path, selector, margin=8):
        """A PNG of the element that `selector` names (its box and a margin), wherever it is
        on the page."""
        box = self.evaluate(
            "(() => { const r = document.querySelector(%s).getBoundingClientRect();"
            " return [r.left + window.scrollX, r.top + window.scrollY, r.width, r.height]; })()"
            % json.dumps(selector))
        x, y = max(0, box[0] - margin), max(0, box[1] - margin)
        data = self.call("Page.captureScreenshot", {
            "format": "png", "captureBeyondViewport": True,
            "clip": {"x": x, "y": y, "width": box[2] + 2 * margin,
                     "height": box[3] + 2 * margin, "scale": 1}})["data"]
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        with open(path, "wb") as f:
            f.write(base64.b64decode(data))
        return path

    def console_errors(self):
        """Exceptions thrown in the page and console.error messages since the last call."""
        errors = []
        for e in self.browser.events("Runtime.exceptionThrown", self.session):
            details = e["params"]["exceptionDetails"]
            errors.append(details.get("exception", {}).get("description") or
                          details.get("text", "exception"))
        for e in self.browser.events("Runtime.consoleAPICalled", self.session):
            if e["params"].get("type") == "error":
                errors.append(" ".join(str(a.get("value", a.get("description", "")))
                                       for a in e["params"].get("args", [])))
        return errors
