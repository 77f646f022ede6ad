"""A headless Chromium driven through the DevTools protocol (for the test and the benchmark).

No Selenium or Playwright: Debian's ``chromium`` is started with
``--remote-debugging-port=0`` and its page is driven over the protocol's WebSocket
with aiohttp's client (the server's own library). Console errors, uncaught
exceptions and failed loads are collected in :attr:`Chromium.errors`.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import itertools
import json
import os
import re
import shutil
import tempfile
from pathlib import Path

import aiohttp

KEY_CODES = {"ArrowLeft": 37, "ArrowUp": 38, "ArrowRight": 39, "ArrowDown": 40,
             "f": 70, "p": 80, "r": 82, "s": 83, "w": 87}


def find_chromium() -> str | None:
    """Path of Debian's ``chromium`` (or another Chromium/Chrome on PATH), or None."""
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


class Chromium:
    """One headless browser with one page.

    Use as ``async with Chromium() as browser: await browser.open(url)``.

    Parameters
    ----------
    width, height : int
        Window size, px.
    """

    def __init__(self, width: int = 1000, height: int = 760):
        self.width, self.height = width, height
        self.errors: list[str] = []
        self._ids = itertools.count(1)
        self._waiting: dict[int, asyncio.Future] = {}
        self._proc = None
        self._profile = None
        self._session = None
        self._ws = None
        self._reader = None

    async def __aenter__(self) -> Chromium:
        exe = find_chromium()
        if exe is None:
            raise FileNotFoundError("chromium is not installed (apt-get install chromium)")
        self._profile = tempfile.mkdtemp(prefix="sonofem-chromium-")
        args = [exe, "--headless=new", "--remote-debugging-port=0",
                f"--user-data-dir={self._profile}", f"--window-size={self.width},{self.height}",
                "--no-first-run", "--no-default-browser-check", "--disable-gpu",
                "--disable-extensions", "--disable-background-networking",
                "--disable-component-update", "--disable-background-timer-throttling",
                "--disable-renderer-backgrounding", "--disable-backgrounding-occluded-windows",
                "--disable-dev-shm-usage", "about:blank"]
        if hasattr(os, "geteuid") and os.geteuid() == 0:
            args.insert(1, "--no-sandbox")  # Chromium refuses to run as root with its sandbox
        self._proc = await asyncio.create_subprocess_exec(
            *args, stdout=asyncio.subprocess.DEVNULL, stderr=asyncio.subprocess.PIPE)
        port = await asyncio.wait_for(self._devtools_port(), timeout=30)
        self._session = aiohttp.ClientSession()
        async with self._session.get(f"http://127.0.0.1:{port}/json/list") as r:
            targets = await r.json(content_type=None)
        page = next(t for t in targets if t.get("type") == "page")
        self._ws = await self._session.ws_connect(page["webSocketDebuggerUrl"],
                                                  max_msg_size=1 << 26)
        self._reader = asyncio.ensure_future(self._read())
        for domain in ("Page", "Runtime", "Log"):
            await self.send(f"{domain}.enable")
        return self

    async def _devtools_port(self) -> int:
        while True:
            line = await self._proc.stderr.readline()
            if not line:
                raise RuntimeError("chromium exited before opening its DevTools port")
            m = re.search(rb"DevTools listening on ws://[^:]+:(\d+)/", line)
            if m:
                asyncio.ensure_future(self._drain())
                return int(m.group(1))

    async def _drain(self) -> None:
        with contextlib.suppress(Exception):
            while await self._proc.stderr.readline():
                pass

    async def _read(self) -> None:
        async for msg in self._ws:
            if msg.type != aiohttp.WSMsgType.TEXT:
                continue
            data = json.loads(msg.data)
            if "id" in data:
                future = self._waiting.pop(data["id"], None)
                if future is not None and not future.done():
                    future.set_result(data)
            else:
                self._event(data.get("method"), data.get("params", {}))

    def _event(self, method: str, params: dict) -> None:
        if method == "Runtime.consoleAPICalled" and params.get("type") in ("error", "assert"):
            text = " ".join(str(a.get("value", a.get("description", ""))) for a in
                            params.get("args", []))
            self.errors.append(f"console.{params['type']}: {text}")
        elif method == "Runtime.exceptionThrown":
            details = params.get("exceptionDetails", {})
            self.errors.append("exception: " + str(details.get("exception", {}).get(
                "description", details.get("text"))))
        elif method == "Log.entryAdded" and params.get("entry", {}).get("level") == "error":
            entry = params["entry"]
            self.errors.append(f"log: {entry.get('text')} {entry.get('url', '')}".strip())

    async def send(self, method: str, **params) -> dict:
        """One protocol command; its ``result`` (raises on a protocol error)."""
        i = next(self._ids)
        future = asyncio.get_running_loop().create_future()
        self._waiting[i] = future
        await self._ws.send_str(json.dumps({"id": i, "method": method, "params": params}))
        reply = await asyncio.wait_for(future, timeout=30)
        if "error" in reply:
            raise RuntimeError(f"{method}: {reply['error']}")
        return reply.get("result", {})

    async def open(self, url: str) -> None:
        """Navigate the page to ``url``."""
        await self.send("Page.navigate", url=url)

    async def evaluate(self, expression: str):
        """The JSON value of a JavaScript expression in the page (promises awaited)."""
        result = await self.send("Runtime.evaluate", expression=expression, returnByValue=True,
                                 awaitPromise=True)
        if "exceptionDetails" in result:
            raise RuntimeError(f"{expression!r}: {result['exceptionDetails'].get('text')}")
        return result.get("result", {}).get("value")

    async def wait_for(self, expression: str, timeout: float = 20.0, poll: float = 0.02):
        """Poll until ``expression`` is truthy in the page; its value."""
        loop = asyncio.get_running_loop()
        end = loop.time() + timeout
        while True:
            value = await self.evaluate(expression)
            if value:
                return value
            if loop.time() > end:
                raise TimeoutError(f"{expression!r} still false after {timeout:g} s")
            await asyncio.sleep(poll)

    async def key(self, key: str) -> None:
        """Press and release one key (``ArrowLeft``, ``ArrowDown``, ``f``, ...)."""
        code = KEY_CODES[key]
        dom_code = key if key.startswith("Arrow") else f"Key{key.upper()}"
        for kind in ("keyDown", "keyUp"):
            await self.send("Input.dispatchKeyEvent", type=kind, key=key, code=dom_code,
                            windowsVirtualKeyCode=code, nativeVirtualKeyCode=code)

    async def screenshot(self, path) -> Path:
        """Save the page as a PNG."""
        result = await self.send("Page.captureScreenshot", format="png")
        path = Path(path)
        path.write_bytes(base64.b64decode(result["data"]))
        return path

    async def __aexit__(self, *exc) -> None:
        with contextlib.suppress(Exception):
            await asyncio.wait_for(self.send("Browser.close"), timeout=2)
        if self._reader is not None:
            self._reader.cancel()
        if self._ws is not None:
            await self._ws.close()
        if self._session is not None:
            await self._session.close()
        if self._proc is not None and self._proc.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                self._proc.kill()
            await self._proc.wait()
        if self._profile is not None:
            shutil.rmtree(self._profile, ignore_errors=True)
