"""How long the page at /ui takes to show a next-best-action answer, next to the API's latency.

Starts a real server on loopback (one worker, answer cache off, so both sides
compute), opens the page in the system Chromium, and for the same request body
times, in one run each:

- the page: from the click on "Run next-best action" until the heatmap, the table
  and the marks are drawn (the page's own ``performance.now()`` span, and the same
  span seen from Playwright);
- the API: a plain ``POST /v1/next-best-action`` of the body the page sent (client
  wall time and the server's ``elapsed_ms``).

    .venv/bin/python benchmarks/ui_latency.py                     # offset_2, defaults
    .venv/bin/python benchmarks/ui_latency.py --screenshots docs  # also the README's images

With ``--screenshots DIR`` it writes ``DIR/ui-stability.png`` (stability with its
posterior samples on ``overhang_3``) and ``DIR/ui-next-best-action.png`` (the
heatmap on the measured example).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx
from playwright.sync_api import Page, sync_playwright

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.ui.conftest import CHROMIUM_ARGS  # the browser the page's tests use

CHROMIUM = "/usr/bin/chromium"
TIMEOUT_MS = 300_000
DEADLINE = {"x-timeout-ms": "120000"}  # past the default 30 s: the machine may be shared


def start_server(workers: int) -> tuple[subprocess.Popen[bytes], str]:
    folder = Path(tempfile.mkdtemp(prefix="cobra-ui-bench-"))
    ready = folder / "ready.json"
    env = {**os.environ, "COBRA_CACHE_SIZE": "0", "COBRA_LOG_LEVEL": "warning"}
    command = [sys.executable, "-m", "cobra_ppm", "serve", "--host", "127.0.0.1"]
    command += ["--http-port", "0", "--grpc-port", "0", "--workers", str(workers)]
    command += ["--ready-file", str(ready)]
    log = (folder / "server.log").open("wb")
    process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=env)
    deadline = time.monotonic() + 120
    while not ready.exists():
        if process.poll() is not None or time.monotonic() > deadline:
            process.kill()
            raise SystemExit(f"the server did not start; see {folder / 'server.log'}")
        time.sleep(0.05)
    return process, f"http://127.0.0.1:{json.loads(ready.read_text())['http_port']}"


def run_on_page(page: Page, button: str, result: str) -> tuple[dict[str, Any], dict[str, float]]:
    """Click, wait for the drawn answer: the body sent, and the page's times in ms."""
    with page.expect_request(lambda r: r.method == "POST" and "/v1/" in r.url) as sent:
        started = time.perf_counter()
        page.click(f"[data-testid={button}]")
    page.wait_for_selector(f"#{result}[data-state=done]", timeout=TIMEOUT_MS)
    times = {
        "outside": (time.perf_counter() - started) * 1e3,
        "answer": float(page.get_attribute(f"#{result}", "data-answer-ms") or "nan"),
        "shown": float(page.get_attribute(f"#{result}", "data-shown-ms") or "nan"),
        "server": float(page.get_attribute(f"#{result}", "data-server-ms") or "nan"),
    }
    return json.loads(sent.value.post_data or "{}"), times


def post(base: str, body: dict[str, Any]) -> tuple[float, dict[str, Any]]:
    """One API call: (client round trip ms, the answer)."""
    started = time.perf_counter()
    response = httpx.post(base + "/v1/next-best-action", json=body, headers=DEADLINE, timeout=300)
    round_trip = (time.perf_counter() - started) * 1e3
    response.raise_for_status()
    return round_trip, response.json()


def page_body(page: Page, tower: dict[str, Any]) -> dict[str, Any]:
    """The next-best-action body the page would send now (its form's values)."""
    body = {"tower": tower, "noise": {}}
    for name in ("observation_sigma", "action_sigma"):
        body["noise"][name] = float(page.input_value(f"#{name}"))
    for name in ("samples", "seed"):
        body[name] = int(page.input_value(f"#{name}"))
    body["grid"] = [int(page.input_value("#grid_l")), int(page.input_value("#grid_w"))]
    for name in ("tau_stable", "tau_cluster"):
        body[name] = float(page.input_value(f"#{name}"))
    return body


def choose_example(page: Page, name: str) -> None:
    page.select_option("[data-testid=example]", name)
    page.wait_for_selector(f"[data-testid=tower-json][data-example={name}]")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--example", default="offset_2", help="shipped example tower")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--screenshots", type=Path, help="folder for the README's screenshots")
    args = parser.parse_args()

    process, base = start_server(args.workers)
    try:
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            page.goto(base + "/ui")
            page.wait_for_selector("body[data-ready=true]", timeout=60_000)
            page.fill("#timeout_s", str(int(DEADLINE["x-timeout-ms"]) // 1000))
            # warm the server and its worker (the first request after start is slow on
            # both sides of elapsed_ms), with a seed nothing measured uses
            warm_tower = json.loads(page.input_value("[data-testid=tower-json]"))
            post(base, {"tower": warm_tower, "seed": 0, "grid": [3, 3]})

            if args.screenshots:
                args.screenshots.mkdir(parents=True, exist_ok=True)
                choose_example(page, "overhang_3")
                run_on_page(page, "run-stability", "stability-result")
                page.screenshot(path=str(args.screenshots / "ui-stability.png"), full_page=True)

            choose_example(page, args.example)
            tower = json.loads(page.input_value("[data-testid=tower-json]"))
            if args.screenshots:  # the stability panel filled on the same tower too
                run_on_page(page, "run-stability", "stability-result")
            # the API just before and just after the page, on the body the page sends
            before_ms, before = post(base, {**page_body(page, tower), "seed": 2})
            body, times = run_on_page(page, "run-nba", "nba-result")
            shown = page.locator("[data-testid=heatmap] > *").count()
            if args.screenshots:
                page.screenshot(
                    path=str(args.screenshots / "ui-next-best-action.png"), full_page=True
                )
            after_ms, after = post(base, body)
            browser.close()
    finally:
        process.terminate()
        process.wait(60)

    grid = body.get("grid", [5, 5])
    print(
        f"next-best action on {args.example}: grid {grid[0]}x{grid[1]}, "
        f"{body.get('samples')} samples, seed {body.get('seed')}, {args.workers} worker(s), "
        f"answer cache off; {shown} cells drawn"
    )
    rows = [
        ("page: click -> answer received", times["answer"], f"server {times['server']:.1f}"),
        ("page: click -> heatmap painted", times["shown"], "page's performance.now()"),
        ("page: click -> painted, Playwright", times["outside"], "includes the CDP round trips"),
        (
            "API before the page: round trip",
            before_ms,
            f"server {before['elapsed_ms']:.1f} (seed 2)",
        ),
        (
            "API after the page: round trip",
            after_ms,
            f"server {after['elapsed_ms']:.1f} (same body)",
        ),
    ]
    print(f"{'':38} {'ms':>9}")
    for name, ms, note in rows:
        print(f"{name:38} {ms:9.1f}   {note}")
    api_extra = ((before_ms - before["elapsed_ms"]) + (after_ms - after["elapsed_ms"])) / 2
    print(
        f"beyond the server's own elapsed_ms: page +{times['shown'] - times['server']:.1f} ms"
        f" (transport +{times['answer'] - times['server']:.1f}, drawing"
        f" +{times['shown'] - times['answer']:.1f}); API round trip +{api_extra:.1f} ms"
    )
    api_ms = (before_ms + after_ms) / 2
    print(f"page shown / API round trip (mean of before and after): {times['shown'] / api_ms:.3f}")


if __name__ == "__main__":
    main()
