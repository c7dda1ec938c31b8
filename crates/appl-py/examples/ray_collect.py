"""Ray collecting BARN episodes in parallel with remote actors: each actor owns an
appl/BarnParams-v0 environment and drives the runs it is given with a parameter set from the
library; the driver gathers the run lines (the records `appl run --json` prints).

    python examples/ray_collect.py --world barn:test --runs 10 --actors 4 --params 3
"""

import argparse
import json

import ray

import appl


@ray.remote
class Collector:
    def __init__(self, world, tier):
        self.env = appl.BarnParamsEnv(world=world, action="library", tier=tier, plan_in_info=False)

    def drive(self, world_index, run, seed, k):
        self.env.reset(seed=seed, options={"world": world_index, "run": run})
        done = False
        while not done:
            _, _, terminated, truncated, info = self.env.step(k)
            done = terminated or truncated
        return info["record"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--world", default="barn:test")
    ap.add_argument("--runs", type=int, default=2, help="runs per world")
    ap.add_argument("--actors", type=int, default=2)
    ap.add_argument("--params", type=int, default=0, help="library index (0 = θ1, Default)")
    ap.add_argument("--tier", default="faithful")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)

    ray.init(num_cpus=a.actors, include_dashboard=False, log_to_driver=False, ignore_reinit_error=True)
    try:
        actors = [Collector.remote(a.world, a.tier) for _ in range(a.actors)]
        n_worlds = len(appl.worlds(a.world))
        jobs = [(w, r) for w in range(n_worlds) for r in range(a.runs)]
        futures = [actors[i % a.actors].drive.remote(w, r, a.seed, a.params) for i, (w, r) in enumerate(jobs)]
        records = ray.get(futures)
    finally:
        ray.shutdown()
    for rec in records:
        print(json.dumps(rec))
    ok = sum(r["success"] for r in records)
    print(json.dumps({"summary": {"runs": len(records), "success_rate": ok / max(1, len(records))}}))


if __name__ == "__main__":
    main()
