"""The page in a real browser: a static server in a thread and headless Chromium (selenium).

For the browser tests, the frame-time benchmark and the docs' screenshot
(`python -m hemofmu.web.browser DIR SCENARIO SECONDS PNG`). Needs selenium (the dev extra)
and Debian's chromium and chromium-driver (`.ci/run` installs them when missing).
"""

from __future__ import annotations

import functools
import http.server
import shutil
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

CHROMIUM = ("/usr/bin/chromium", "/usr/bin/chromedriver")
CHROMIUM_FLAGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--window-size=1400,1100")
SCRIPT_TIMEOUT = 300  # s for one call of the page's API


def missing_tools() -> list[str]:
    """What the browser needs and this machine lacks (empty: all there)."""
    missing = [path for path in CHROMIUM if not Path(path).exists()]
    missing += [] if shutil.which("emcc") else ["emcc"]
    try:
        import selenium  # noqa: F401
    except ImportError:
        missing.append("selenium")
    return missing


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format: str, *args: Any) -> None:
        """No line per request."""


@contextmanager
def static_server(folder: Path) -> Iterator[str]:
    """Serve `folder` on 127.0.0.1 (a free port) in a thread; yields the base URL."""
    handler = functools.partial(_QuietHandler, directory=str(folder))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_port}/"
    finally:
        server.shutdown()
        server.server_close()


class Page:
    """The page open in headless Chromium; `call` runs one method of its window.hemofmu API."""

    def __init__(self, url: str) -> None:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service

        options = webdriver.ChromeOptions()
        for flag in CHROMIUM_FLAGS:
            options.add_argument(flag)
        options.binary_location = CHROMIUM[0]
        options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
        self.driver = webdriver.Chrome(options=options, service=Service(CHROMIUM[1]))
        self.driver.set_script_timeout(SCRIPT_TIMEOUT)
        self.driver.get(url + "index.html")
        self.call("ready")

    def call(self, method: str, *args: Any) -> Any:
        """`await window.hemofmu[method](...args)` (or the awaited property), its result as
        JSON; a rejected promise is a RuntimeError with its message."""
        script = ("const [method, args, done] = [arguments[0], arguments[1], arguments[2]];"
                  "const api = window.hemofmu; const member = api[method];"
                  "Promise.resolve(typeof member === 'function' ? member(...args) : member)"
                  ".then(value => done({value: value === undefined ? null : value}))"
                  ".catch(error => done({error: String(error && error.message || error)}));")
        answer = self.driver.execute_async_script(script, method, list(args))
        if "error" in answer:
            raise RuntimeError(f"window.hemofmu.{method}: {answer['error']}")
        return answer["value"]

    def screenshot(self, path: Path) -> None:
        """Save the window as PNG."""
        self.driver.save_screenshot(str(path))

    def errors(self) -> list[str]:
        """The browser console's SEVERE messages since the last call."""
        return [entry["message"] for entry in self.driver.get_log("browser")
                if entry["level"] == "SEVERE"]

    def close(self) -> None:
        """Quit the browser."""
        self.driver.quit()


@contextmanager
def open_page(folder: Path) -> Iterator[Page]:
    """The page of `folder` served and open in headless Chromium."""
    with static_server(folder) as url:
        page = Page(url)
        try:
            yield page
        finally:
            page.close()


def main(argv: list[str]) -> None:
    """DIR SCENARIO SECONDS PNG: open DIR's page, run SCENARIO in real time for SECONDS s,
    save the window to PNG (the docs' screenshot)."""
    folder, scenario, seconds, png = argv
    with open_page(Path(folder)) as page:
        page.call("load", scenario)
        page.call("run", "1")
        time.sleep(float(seconds))
        page.screenshot(Path(png))


if __name__ == "__main__":
    main(sys.argv[1:])
