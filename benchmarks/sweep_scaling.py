"""A sweep's trials on Ray against the same trials one after the other: results and speed-up.

Runs the trials of one plan (a skill, its seeds, one training budget, each
trial one CPU) four ways, all through `amp_dsl.rl.sweep.run_trial`, the code
path of `amp-run sweep`:

  ray           a sweep on a local Ray, as many trials at once as the machine has cores
  ray_serial    the same sweep one trial at a time (Ray's cost without its parallelism)
  ray_tasks     the same trials as plain Ray tasks, all at once (Ray without Tune: Tune's cost)
  sequential    in this process, one after the other (no Ray)
  processes     one plain process per trial, all at once (no Ray: what the cores give)

Reports per trial the success on the same fresh episodes each way, and each
way's wall time from the first trial's start to the last one's end (Ray's
start-up is timed apart and not counted). Writes `scaling.json` and
`scaling.md` into `--out`.

    python benchmarks/sweep_scaling.py skills/han_modular_plus.mpnet --seeds 0 1 --episodes 500 --out /tmp/scaling
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from amp_dsl.pipeline import check_file
from amp_dsl.rl import on_ray
from amp_dsl.rl import sweep as sweeps

WAYS = ("ray", "ray_serial", "ray_tasks", "sequential", "processes")


def on_ray_trials(plan: sweeps.Plan, folder: Path, at_once) -> tuple[float, float]:
    start = time.perf_counter()
    with on_ray.connected(None):
        started = time.perf_counter()
        on_ray.run(plan, folder, lambda trial, kind, data: None, at_once)
        return time.perf_counter() - started, started - start


def as_ray_tasks(plan: sweeps.Plan, folder: Path) -> tuple[float, float]:
    start = time.perf_counter()
    with on_ray.connected(None):
        import ray

        started = time.perf_counter()
        task = ray.remote(num_cpus=plan.cpus_per_trial, max_retries=0)(sweeps.run_trial)
        ray.get([task.remote(plan, trial, folder / sweeps.TRIALS / trial.name) for trial in plan.trials()])
        return time.perf_counter() - started, started - start


def one_after_the_other(plan: sweeps.Plan, folder: Path) -> float:
    start = time.perf_counter()
    for trial in plan.trials():
        sweeps.run_trial(plan, trial, folder / sweeps.TRIALS / trial.name)
    return time.perf_counter() - start


def all_at_once(args, folder: Path) -> float:
    """One process per seed, each running its trial (this script with --trial)."""
    start = time.perf_counter()
    children = [subprocess.Popen([sys.executable, __file__, str(args.skill), "--trial", str(seed), "--episodes",
                                  str(args.episodes), "--eval-episodes", str(args.eval_episodes), "--out", str(folder)])
                for seed in args.seeds]
    assert all(child.wait() == 0 for child in children), "a trial's process failed"
    return time.perf_counter() - start


def make_plan(args, seeds) -> sweeps.Plan:
    return sweeps.plan(check_file(args.skill).model, None, tuple(seeds), {}, {}, args.episodes, args.eval_episodes, 1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("skill", type=Path)
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    parser.add_argument("--episodes", type=int, default=None)
    parser.add_argument("--eval-episodes", type=int, default=100)
    parser.add_argument("--trial", type=int, help=argparse.SUPPRESS)  # one trial of `processes`
    parser.add_argument("--ways", nargs="+", choices=WAYS, default=list(WAYS), help="the ways to run, in this order")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    if args.trial is not None:
        plan = make_plan(args, [args.trial])
        sweeps.run_trial(plan, plan.trials()[0], args.out / sweeps.TRIALS / plan.trials()[0].name)
        return
    plan = make_plan(args, args.seeds)
    ways = args.ways
    if "sequential" not in ways:
        parser.error("--ways: the speed-ups are over `sequential`; include it")
    walls, ray_start = {}, []
    for way in ways:
        folder = args.out / way
        if way == "ray_tasks":
            wall, started = as_ray_tasks(plan, folder)
            ray_start.append(started)
        elif way.startswith("ray"):
            wall, started = on_ray_trials(plan, folder, 1 if way == "ray_serial" else None)
            ray_start.append(started)
        else:
            wall = one_after_the_other(plan, folder) if way == "sequential" else all_at_once(args, folder)
        walls[way] = wall
    records = {way: {r["seed"]: r for r in sweeps.records(args.out / way, plan)} for way in ways}
    trials = [{"seed": seed, **{f"{way}_success": records[way][seed]["success_rate"] for way in ways},
               **{f"{way}_wall_s": records[way][seed]["wall_s"] for way in ways},
               "same_curve": all(records[way][seed]["curve"] == records["sequential"][seed]["curve"] for way in ways)}
              for seed in args.seeds]
    speedup = {way: walls["sequential"] / walls[way] for way in ways}
    result = {"skill": args.skill.name, "seeds": args.seeds, "episodes": args.episodes,
              "eval_episodes": args.eval_episodes, "trials": trials, "wall_s": walls, "ray_start_s": ray_start,
              "speedup_over_sequential": speedup}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "scaling.json").write_text(json.dumps(result, indent=1) + "\n")
    lines = [(f"{args.skill.name}, {len(args.seeds)} trials of {args.episodes or 'the learn block'} episodes, "
              f"{args.eval_episodes} fresh episodes each, one CPU each"), "",
             "| seed | " + " | ".join(f"success, {way}" for way in ways) + " | same training curve | "
             + " | ".join(f"trial wall, {way}" for way in ways) + " |",
             "|---:|" + "---:|" * len(ways) + "---|" + "---:|" * len(ways)]
    lines += [f"| {t['seed']} | " + " | ".join(f"{t[f'{way}_success']:.0%}" for way in ways)
              + f" | {'yes' if t['same_curve'] else 'no'} | "
              + " | ".join(f"{t[f'{way}_wall_s']:.1f} s" for way in ways) + " |" for t in trials]
    lines += ["", "| way | wall, first start to last end | speed-up over sequential |", "|---|---:|---:|"]
    lines += [f"| {way} | {walls[way]:.1f} s | {speedup[way]:.2f}x |" for way in ways]
    lines += ["", f"Ray's start-up (not counted): {', '.join(f'{s:.1f} s' for s in ray_start)}"]
    (args.out / "scaling.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
