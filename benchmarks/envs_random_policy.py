"""Contact rates of a random and a scripted learner in ``formation/Follower-v0``, with and without the shield.

    python benchmarks/envs_random_policy.py [--episodes 200] [--duration 20] [--seed 1] [--json PATH]

``--episodes`` episodes of the vector environment (one batch, random starts
as a sweep draws them, the paper's robots, the other followers under
``proposed``) for each policy, without and with the shield:

* ``random``: actions uniform in ``[-1, 1]^2`` (``action_space.sample()``);
* ``scripted``: the supervisor's own command for the learner
  (``info["supervisor_action"]``), clipped to the action range.

Printed (and with ``--json`` written for docs/envs.md): the share of episodes
in which the learner touched a robot (closer than ``2D`` at some step), in
which any two robots did, the learner's closest distance, the steps at which
the shield changed its command, and its final formation error.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from _docdata import add_json_option, fmt, save, table, views
from formation.envs import FollowerVectorEnv
from formation.metrics import wilson

POLICIES = ("random", "scripted")
_check_view = views(None)


def episodes(policy: str, shield: bool, n: int, duration: float, seed: int) -> dict[str, Any]:
    """Run ``n`` episodes at once and measure them."""
    envs = FollowerVectorEnv(num_envs=n, starts="random", duration=duration, shield=shield)
    envs.action_space.seed(seed)
    start = time.perf_counter()
    _, info = envs.reset(seed=seed)
    learner = np.zeros(n, dtype=bool)
    anyone = np.zeros(n, dtype=bool)
    closest = np.full(n, np.inf)
    shielded = np.zeros(n)
    ret = np.zeros(n)
    done = np.zeros(n, dtype=bool)
    while not done.all():
        if policy == "random":
            actions = envs.action_space.sample()
        else:
            actions = np.clip(info["supervisor_action"], -1.0, 1.0)
        _, reward, term, trunc, info = envs.step(actions)
        learner |= info["contact"]
        anyone |= info["any_contact"]
        closest = np.minimum(closest, info["min_distance"])
        shielded += info["shielded"]
        ret += reward
        done |= term | trunc
    wall = time.perf_counter() - start
    k = int(learner.sum())
    low, high = wilson(k, n)
    return {
        "policy": policy, "shield": shield, "episodes": n, "learner_contacts": k, "learner_ci": [low, high],
        "any_contacts": int(anyone.sum()), "closest": float(closest.min()),
        "shielded_steps": float(shielded.mean()), "final_error_median": float(np.median(info["formation_error"])),
        "return_mean": float(ret.mean()), "wall": wall,
    }


def render(results: dict[str, Any], view: str | None) -> str:
    """The table of docs/envs.md."""
    _check_view(view)
    c = results["config"]
    head = (f"{c['episodes']} episodes per row, {c['duration']:g} s at dt = {c['dt']:g} s, random starts "
            f"(seed {c['seed']}), learner {c['learner']}, others `{c['supervisor']}`, actions within "
            f"v <= {c['limits'][0]:g} m/s, |omega| <= {c['limits'][1]:g} rad/s")
    rows = []
    for r in results["rows"]:
        n = r["episodes"]
        lo, hi = r["learner_ci"]
        rows.append([
            r["policy"], "yes" if r["shield"] else "no",
            f"{r['learner_contacts'] / n:.3f} [{lo:.3f}, {hi:.3f}]", f"{r['any_contacts'] / n:.3f}",
            f"{r['closest']:.2f}", fmt(r["shielded_steps"], ".1f"), f"{r['final_error_median']:.2f}",
            f"{r['return_mean']:.1f}", f"{r['wall']:.1f}",
        ])
    return head + "\n\n" + table(
        ["policy", "shield", "learner contact [95% CI]", "any contact", "learner closest [m]",
         "shielded steps / episode", "final error median [m]", "mean return", "wall [s]"], rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--seed", type=int, default=1)
    add_json_option(ap)
    args = ap.parse_args()
    probe = FollowerVectorEnv(num_envs=1, starts="random", duration=args.duration)
    s = probe.setup
    rows = []
    for policy in POLICIES:
        for shield in (False, True):
            rows.append(episodes(policy, shield, args.episodes, args.duration, args.seed))
            print(policy, "shield" if shield else "plain", "done", flush=True)
    results = {
        "config": {"episodes": args.episodes, "duration": args.duration, "dt": s.plant.dt, "seed": args.seed,
                   "learner": s.names[0], "supervisor": s.config.supervisor, "limits": s.scale.tolist()},
        "rows": rows,
    }
    print(render(results, None))
    if args.json is not None:
        save(args.json, results)


if __name__ == "__main__":
    main()
