"""A sweep's trials on Ray against the same trials one after the other: results and speed-up.

Runs the trials of one plan (a skill, its seeds, one training budget, each
trial one CPU) five ways, all through `amp_dsl.rl.sweep.run_trial`, the code
path of `amp-run sweep`:

  ray           a sweep on a local Ray, as many trials at once as the machine has cores
  ray_serial    the same sweep one trial at a time (Ray's cost without its parallelism)
  ray_tasks     the same trials as plain Ray tasks, all at once (Ray without Tune: Tune's cost)
  sequential    in this process, one after the other (no Ray)
  processes     one plain process per trial, all at once (no Ray: what the cores give)

Reports per trial the success on the same fresh episodes each way, and each
way's wall time from the first trial's start to the last one's end (Ray's
start-up, Tune's import included, is timed apart and not counted). The
machine's speed drifts within a run, by as much as Ray costs: `--rounds K`
runs the ways K times, reversing their order every other round, and reports
each round's speed-ups and their median. Writes `scaling.json` and
`scaling.md` into `--out`.

    python benchmarks/sweep_scaling.py skills/han_modular_plus.mpnet --seeds 0 1 --episodes 500 --rounds 3 --out /tmp/scaling
"""

from __future__ import annotations

import argparse
import json
import statistics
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
    parser.add_argument("--rounds", type=int, default=1,
                        help="run the ways this many times, alternating their order, and report the median "
                             "speed-up (the machine's speed drifts within a run)")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    if args.trial is not None:
        plan = make_plan(args, [args.trial])
        sweeps.run_trial(plan, plan.trials()[0], args.out / sweeps.TRIALS / plan.trials()[0].name)
        return
    if "sequential" not in args.ways:
        parser.error("--ways: the speed-ups are over `sequential`; include it")
    plan = make_plan(args, args.seeds)
    rounds = [one_round(args, plan, args.ways if r % 2 == 0 else args.ways[::-1],
                        args.out / f"round{r}" if args.rounds > 1 else args.out)
              for r in range(args.rounds)]
    median = {way: statistics.median(r["speedup_over_sequential"][way] for r in rounds) for way in args.ways}
    result = {"skill": args.skill.name, "seeds": args.seeds, "episodes": args.episodes,
              "eval_episodes": args.eval_episodes, "rounds": rounds, "median_speedup_over_sequential": median}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "scaling.json").write_text(json.dumps(result, indent=1) + "\n")
    text = markdown(args, rounds, median)
    (args.out / "scaling.md").write_text(text)
    print(text, end="")


def markdown(args, rounds: list[dict], median: dict[str, float]) -> str:
    """Each round's trials, then every way's walls and speed-ups."""
    ways = args.ways
    lines = [(f"{args.skill.name}, {len(args.seeds)} trials of {args.episodes or 'the learn block'} episodes, "
              f"{args.eval_episodes} fresh episodes each, one CPU each; {args.rounds} round(s), the ways in "
              "the given order in even rounds and reversed in odd ones"), ""]
    for number, r in enumerate(rounds):
        lines += [f"Round {number} ({', '.join(r['order'])}):", "",
                  "| seed | " + " | ".join(f"success, {way}" for way in ways) + " | same training curve | "
                  + " | ".join(f"trial wall, {way}" for way in ways) + " |",
                  "|---:|" + "---:|" * len(ways) + "---|" + "---:|" * len(ways)]
        lines += [f"| {t['seed']} | " + " | ".join(f"{t[f'{way}_success']:.0%}" for way in ways)
                  + f" | {'yes' if t['same_curve'] else 'no'} | "
                  + " | ".join(f"{t[f'{way}_wall_s']:.1f} s" for way in ways) + " |" for t in r["trials"]]
        lines += [""]
    lines += ["| way | " + " | ".join(f"wall, round {n}" for n in range(len(rounds)))
              + " | speed-up over sequential, per round | median |",
              "|---|" + "---:|" * (len(rounds) + 2)]
    lines += [f"| {way} | " + " | ".join(f"{r['wall_s'][way]:.1f} s" for r in rounds) + " | "
              + ", ".join(f"{r['speedup_over_sequential'][way]:.2f}x" for r in rounds)
              + f" | {median[way]:.2f}x |" for way in ways]
    starts = [s for r in rounds for s in r["ray_start_s"]]
    lines += ["", f"Ray's start-up (not counted): {', '.join(f'{s:.1f} s' for s in starts) or '-'}"]
    return "\n".join(lines) + "\n"


def one_round(args, plan: sweeps.Plan, ways: list[str], out: Path) -> dict:
    """Each way once, in the order given, into its own folder under `out`."""
    walls, ray_start = {}, []
    for way in ways:
        folder = out / way
        if way == "ray_tasks":
            wall, started = as_ray_tasks(plan, folder)
            ray_start.append(started)
        elif way.startswith("ray"):
            wall, started = on_ray_trials(plan, folder, 1 if way == "ray_serial" else None)
            ray_start.append(started)
        else:
            wall = one_after_the_other(plan, folder) if way == "sequential" else all_at_once(args, folder)
        walls[way] = wall
    records = {way: {r["seed"]: r for r in sweeps.records(out / way, plan)} for way in ways}
    trials = [{"seed": seed, **{f"{way}_success": records[way][seed]["success_rate"] for way in ways},
               **{f"{way}_wall_s": records[way][seed]["wall_s"] for way in ways},
               "same_curve": all(records[way][seed]["curve"] == records["sequential"][seed]["curve"] for way in ways)}
              for seed in args.seeds]
    return {"order": list(ways), "trials": trials, "wall_s": walls, "ray_start_s": ray_start,
            "speedup_over_sequential": {way: walls["sequential"] / walls[way] for way in ways}}


if __name__ == "__main__":
    main()
