"""Paper-world latency of this tree against another tree's code, side by side in one run.

Two servers on loopback (the same venv; the other one imports ``cobra_ppm`` from
``--previous``, e.g. a ``git worktree`` of the commit before a change), the same
paper-world towers and seeds, requests interleaved tower by tower with the order
rotating, so both see the same machine load. Prints REST p50/p95 of next-best action
and stability per tree, their ratio, and how many answers differ between the trees.

    git worktree add /tmp/prev ac4d85c
    python benchmarks/ab_paper_world.py --previous /tmp/prev/service --towers 30
"""

from __future__ import annotations

import argparse
import json
import time

import httpx

from cobra_ppm.bench import service_bench as sb
from cobra_ppm.bench import workload as wl


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--previous", required=True, help="the other tree's service/ folder")
    parser.add_argument("--towers", type=int, default=30)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=1, help="passes over the towers")
    args = parser.parse_args()
    action = wl.action_towers(args.towers)
    stability = wl.stability_towers(args.towers)
    with (
        sb.running_server(args.workers) as this,
        sb.running_server(args.workers, extra_env={"PYTHONPATH": args.previous}) as previous,
    ):
        servers = {"previous": previous, "this": this}
        clients = {n: httpx.Client(base_url=s.http_url, timeout=300) for n, s in servers.items()}
        times: dict[str, dict[str, list[float]]] = {n: {"nba": [], "stab": []} for n in servers}
        differ = {"nba": 0, "stab": 0}
        added: set[str] = set()
        names = list(servers)
        for name in names:  # warm-up
            clients[name].post("/v1/next-best-action", json=sb.action_body(action[0], 1))
        for r in range(args.rounds):
            for i in range(args.towers):
                kinds = (
                    ("nba", "/v1/next-best-action", sb.action_body(action[i], 900 + i)),
                    ("stab", "/v1/stability", sb.stability_body(stability[i], 700 + i)),
                )
                for kind, path, body in kinds:
                    answers = {}
                    order = names[(i + r) % 2 :] + names[: (i + r) % 2]
                    for name in order:
                        started = time.perf_counter()
                        response = clients[name].post(path, json=body)
                        times[name][kind].append((time.perf_counter() - started) * 1e3)
                        response.raise_for_status()
                        answer = response.json()
                        answer.pop("elapsed_ms", None)
                        answer.pop("routes", None)
                        answers[name] = answer
                    # a field one tree adds (SPEC §9's support and target) is reported,
                    # not compared: the numbers both trees give are
                    extra = set(answers["this"]) ^ set(answers["previous"])
                    added.update(extra)
                    for answer in answers.values():
                        for field in extra:
                            answer.pop(field, None)
                    differ[kind] += answers["previous"] != answers["this"]
        for client in clients.values():
            client.close()
    report = {
        name: {
            kind: {"p50_ms": wl.percentile(t, 50), "p95_ms": wl.percentile(t, 95), "n": len(t)}
            for kind, t in kinds_.items()
        }
        for name, kinds_ in times.items()
    }
    report["ratio_p50_this_to_previous"] = {
        kind: report["this"][kind]["p50_ms"] / report["previous"][kind]["p50_ms"]
        for kind in ("nba", "stab")
    }
    report["answers_that_differ"] = differ
    report["fields_in_one_tree_only"] = sorted(added)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
