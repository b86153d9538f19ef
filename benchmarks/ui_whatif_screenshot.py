"""The README's screenshot of the page's "what if" view (``docs/ui-what-if.png``).

    .venv/bin/python benchmarks/ui_whatif_screenshot.py --out docs

Starts a server, opens ``/ui`` in the system Chromium, picks ``offset_2``, says the
block placed at (0.05, 0) fell, runs the view and saves the page.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from playwright.sync_api import sync_playwright
from ui_latency import CHROMIUM, CHROMIUM_ARGS, TIMEOUT_MS, choose_example, start_server


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("docs"))
    args = parser.parse_args()
    process, base = start_server(1)
    try:
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            page.goto(base + "/ui")
            page.wait_for_selector("body[data-ready=true]", timeout=60_000)
            page.fill("#timeout_s", "120")
            choose_example(page, "offset_2")
            page.fill("[data-testid=whatif-x]", "0.05")
            page.fill("[data-testid=whatif-y]", "0")
            page.select_option("[data-testid=whatif-outcome]", "fell")
            page.click("[data-testid=run-whatif]")
            page.wait_for_selector("#whatif-result[data-state=done]", timeout=TIMEOUT_MS)
            args.out.mkdir(parents=True, exist_ok=True)
            page.locator("#whatif-result").screenshot(path=str(args.out / "ui-what-if.png"))
            browser.close()
    finally:
        process.terminate()
        process.wait(60)


if __name__ == "__main__":
    main()
