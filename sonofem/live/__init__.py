"""``sonofem live``: a scanning simulator in the browser on the real-time probe response.

:mod:`sonofem.live.simulator` holds the probe and its frames (no web code),
:mod:`sonofem.live.server` the aiohttp server and its WebSocket protocol,
``static/`` the page (HTML, CSS and one JavaScript file, no build step, no CDN),
:mod:`sonofem.live.command` the sub-command and :mod:`sonofem.live.chromium` a small
DevTools-protocol driver of a headless Chromium for the test and the benchmark.
See docs/live.md.
"""
