"""How the browser test and the view-overhead benchmark start Debian's headless Chromium here.

Run as root in a closed network: without the background-networking flags Chromium's own
connections are refused many at a time, and it must run without its sandbox. Add a fresh
``--user-data-dir`` per start.
"""

from __future__ import annotations

from pathlib import Path

CHROMIUM, CHROMEDRIVER = Path("/usr/bin/chromium"), Path("/usr/bin/chromedriver")

#: Chromium's command-line flags (the window fits the page's two columns).
CHROME_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=1320,1100",
)
