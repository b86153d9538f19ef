"""The time of a next-best-action goal through the ROS bridge, next to the same query over REST.

One run on loopback: a server (answer cache off, so both queries are computed), a ROS
master and the bridge (tests/ros/harness.py), then the README's next-best-action
query (two blocks, the top one 3 cm over, seed 1, default 5 × 5 grid and 50 samples)
once over REST (httpx, a kept-open connection after a warm-up query, as the bridge's
client has) and once as an actionlib goal from a rospy client. Both are timed by their
caller, from sending to the answer; the answers must be equal.

    .venv/bin/python benchmarks/ros_bridge.py [--workers 2] [--png docs/ros_markers.png]

``--png`` also sends the yawed three-block example tower as a goal (20 samples) and
renders the MarkerArray the bridge published for it (the picture in docs/ros.md).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.conftest import start_server
from tests.ros.harness import RosWorld, missing_ros

README_TOWER = {"blocks": [{"position": [0.0, 0.0, 0.0375]}, {"position": [0.03, 0.0, 0.1125]}]}
WARM_UP = {"tower": README_TOWER, "grid": [2, 2], "samples": 4, "seed": 2}
EXAMPLES = Path(__file__).resolve().parents[1] / "service" / "cobra_ppm" / "examples"


def rest_seconds(http: httpx.Client, body: dict[str, Any]) -> tuple[float, dict[str, Any]]:
    started = time.perf_counter()
    response = http.post("/v1/next-best-action", json=body, timeout=120)
    seconds = time.perf_counter() - started
    response.raise_for_status()
    return seconds, dict(response.json())


def goal_of(body: dict[str, Any]) -> dict[str, Any]:
    goal: dict[str, Any] = {"tower": body["tower"], "seed": body["seed"]}
    if "grid" in body:
        goal["grid_length"], goal["grid_width"] = body["grid"]
    if "samples" in body:
        goal["samples"] = body["samples"]
    return goal


def same_answer(bridged: dict[str, Any], rest: dict[str, Any]) -> bool:
    got = [(c["position"]["x"], c["position"]["y"], c["p_stable"]) for c in bridged["candidates"]]
    want = [(c["x"], c["y"], c["p_stable"]) for c in rest["candidates"]]
    chosen = bridged["pose"]["position"]
    return got == want and (chosen["x"], chosen["y"], bridged["p_stable"]) == (
        rest["action"]["x"],
        rest["action"]["y"],
        rest["action"]["p_stable"],
    )


def render(markers: list[dict[str, Any]], path: Path, title: str) -> None:
    """A top view of the markers the bridge published (as RViz would show them from above)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle
    from matplotlib.transforms import Affine2D

    def heading(m: dict[str, Any]) -> float:
        q = m["pose"]["orientation"]
        return math.atan2(
            2 * (q["w"] * q["z"] + q["x"] * q["y"]), 1 - 2 * (q["y"] ** 2 + q["z"] ** 2)
        )

    def box(ax: Any, m: dict[str, Any], **style: Any) -> None:
        p, s = m["pose"]["position"], m["scale"]
        patch = Rectangle((-s["x"] / 2, -s["y"] / 2), s["x"], s["y"], **style)
        patch.set_transform(Affine2D().rotate(heading(m)).translate(p["x"], p["y"]) + ax.transData)
        ax.add_patch(patch)

    fig, ax = plt.subplots(figsize=(6.4, 6.0), dpi=120)
    for m in markers:
        colour = m["color"]
        rgba = (colour["r"], colour["g"], colour["b"], colour["a"])
        if m["ns"] == "tower":
            box(ax, m, facecolor=(0.6, 0.6, 0.65, 0.25), edgecolor="0.35", linewidth=1.0)
        elif m["ns"] == "candidates":
            box(ax, m, facecolor=rgba, edgecolor="0.2", linewidth=0.5)
        elif m["ns"] == "phi":
            p = m["pose"]["position"]
            ax.text(p["x"], p["y"], m["text"], ha="center", va="center", fontsize=7)
        elif m["ns"] == "chosen":
            box(ax, m, facecolor="none", edgecolor="black", linewidth=2.0, linestyle="--")
        elif m["ns"] == "baseline":
            p = m["pose"]["position"]
            ring = Circle((p["x"], p["y"]), m["scale"]["x"], fill=False, color=rgba[:3], lw=2)
            ax.add_patch(ring)
        elif m["ns"] == "chosen_label":
            ax.set_title(f"{title}\nchosen: {m['text']} (dashed); baseline: blue ring", fontsize=10)
    ax.set_aspect("equal")
    ax.set_xlim(-0.07, 0.09)
    ax.set_ylim(-0.07, 0.07)
    ax.set_xlabel("x in the table frame (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, linewidth=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--png", type=Path, help="render the markers of the yawed example here")
    args = parser.parse_args()
    reason = missing_ros()
    if reason is not None:
        print(f"cannot run: {reason}", file=sys.stderr)
        return 2
    server = start_server(workers=args.workers, env={"COBRA_CACHE_SIZE": "0"})
    world = RosWorld.start()
    try:
        world.start_bridge("bridge", url=server.http_url, timeout=120.0)
        query = {"tower": README_TOWER, "seed": 1}
        steps: list[dict[str, Any]] = [
            {"op": "action", "goal": goal_of(WARM_UP)},
            {"op": "action", "goal": goal_of(query), "timeout": 120.0},
        ]
        if args.png:
            yawed = json.loads((EXAMPLES / "yawed_3.json").read_text())
            steps += [
                # 20 samples: yawed towers are outside the fast path's envelope
                {
                    "op": "action",
                    "goal": {"tower": yawed, "seed": 1, "samples": 20},
                    "timeout": 150.0,
                },
                {"op": "markers"},
            ]
        # one kept-open connection, warmed up, as the bridge's client has
        with httpx.Client(base_url=server.http_url) as http:
            rest_seconds(http, WARM_UP)
            rest_s, rest_answer = rest_seconds(http, query)
        outcomes = world.client(steps, timeout=600.0)
    finally:
        world.stop()
        server.stop()
    bridged = outcomes[1]
    if bridged["state"] != "SUCCEEDED":
        print(f"the bridged goal ended {bridged['state']}: {bridged.get('text')}", file=sys.stderr)
        return 1
    result = bridged["result"]
    print(f"next-best-action, README tower, seed 1, 5 x 5 grid, 50 samples, {args.workers} workers")
    server_ms = rest_answer["elapsed_ms"]
    print(f"  REST (httpx)            {rest_s * 1e3:8.0f} ms   (server {server_ms:.0f} ms)")
    print(
        f"  ROS action (bridge)     {bridged['seconds'] * 1e3:8.0f} ms   "
        f"(server {result['elapsed_ms']:.0f} ms)"
    )
    print(f"  bridged / REST          {bridged['seconds'] / rest_s:8.2f}")
    equal = same_answer(result, rest_answer)
    print(f"  same answer             {'yes' if equal else 'NO'}")
    if args.png:
        pictured = outcomes[2]
        if pictured["state"] != "SUCCEEDED":
            print(f"the yawed goal ended {pictured['state']}: {pictured.get('text')}")
            return 1
        render(
            outcomes[3]["markers"], args.png, "bridge markers: yawed_3 example, seed 1, 20 samples"
        )
        print(f"  markers rendered to {args.png}")
    return 0 if equal else 1


if __name__ == "__main__":
    sys.exit(main())
