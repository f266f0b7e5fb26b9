"""Random and table2 policies on khr3hv.envs' `walk`: a few episodes each,
with their returns.

    python scripts/env_example.py [--terrain non-smooth-soft] [--episodes 3]
"""

from __future__ import annotations

import argparse
import time

from khr3hv import envs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--terrain", default="non-smooth-soft")
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--duration", type=float, default=10.0, help="[s]")
    args = ap.parse_args()
    env = envs.load(
        "walk", terrain=args.terrain, seed=args.seed, duration=args.duration
    )
    print(
        f"walk on {args.terrain}: control period {env.control_period * 1e3:.0f} ms, "
        f"<= {env.step_limit} ticks, action {env.action_spec().shape}, "
        f"observations {list(env.observation_spec())}"
    )
    print(f"{'policy':8} {'seed':>4} {'return':>9} {'ticks':>5} {'dx [m]':>8} fell")
    for name, policy in (
        ("random", envs.RandomPolicy(env, seed=args.seed)),
        ("table2", envs.ControllerPolicy(env, "table2")),
    ):
        t0 = time.perf_counter()
        returns = []
        for i in range(args.episodes):
            r = envs.run_episode(env, policy, seed=args.seed + i)
            returns.append(r["return"])
            print(
                f"{name:8} {r['seed']:4d} {r['return']:9.3f} {r['ticks']:5d} "
                f"{r['distance_m']:8.4f} {r['fell']}"
            )
        mean = sum(returns) / len(returns)
        wall = time.perf_counter() - t0
        print(f"{name:8} mean return {mean:.3f} ({wall:.1f} s wall)")


if __name__ == "__main__":
    main()
