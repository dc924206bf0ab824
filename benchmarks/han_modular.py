"""The Han-Modular benchmark: learning curves and final success of learned, scripted and unstructured nets.

Rows (world `han_modular` at its defaults, sigma = 1 mm in x and y, except `hard`):

  paper      skills/han_modular.mpnet, its adaptive `insert` trained with PPO
  plus       skills/han_modular_plus.mpnet, its adaptive `search` trained
  zero       the paper's net with the zero policy (no learning)
  force      benchmarks/skills/han_force_following.mpnet (no learning)
  scripted   the plus net's spiral with the zero policy (no learning)
  free       benchmarks/skills/han_unconstrained.mpnet: six learned TCP velocities, no structure
  hard       benchmarks/skills/han_modular_hard.mpnet: the plus net (its `search` trained) on a 0.3 mm
             chamfer with the frame believed 2.5 mm off in x and y on top of the 1 mm noise
  hard_scripted  the same with the zero policy
  hard_centre    benchmarks/skills/han_modular_hard_centre.mpnet: the same world, the net's learned part
                 deciding once per search where the spiral is centred (within 3 mm), trained with SAC
  hard_centre_scripted  the same with the zero policy (the spiral on the believed pose)

Each learned row is trained for `--episodes` per seed, evaluated every
`--every` training episodes on `--probe` fresh episodes and finally on
`--final` fresh episodes (evaluation seeds start at 100000, away from
training). Writes `han_modular.json`, a learning-curve PNG and a Markdown
table into `--out` (default `benchmarks/results/han_modular/`). The whole
benchmark is about two hours of one core; partial runs (a row, a seed) can
run in parallel processes and be merged:

    python benchmarks/han_modular.py --seeds 0 1 2 --episodes 500
    python benchmarks/han_modular.py --rows plus --seeds 1 --out /tmp/plus1
    python benchmarks/han_modular.py --combine /tmp/*/han_modular.json

or, with `--backend ray`, as Ray tasks (one per row and seed, each reserving `--envs` CPUs):

    python benchmarks/han_modular.py --rows plus paper --envs 1 --backend ray
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

from backends import add_arguments, finished, run_jobs
from partial_runs import merge_rows

from amp_dsl.pipeline import check_file
from amp_dsl.rl.train import train
from amp_dsl.runtime.session import run_episodes

ROOT = Path(__file__).resolve().parent.parent
RESULTS = Path(__file__).parent / "results"
LEARNED = {
    "paper": (ROOT / "skills" / "han_modular.mpnet", "insert"),
    "plus": (ROOT / "skills" / "han_modular_plus.mpnet", "search"),
    "free": (ROOT / "benchmarks" / "skills" / "han_unconstrained.mpnet", "move"),
    "hard": (ROOT / "benchmarks" / "skills" / "han_modular_hard.mpnet", "plus.search"),
    "hard_centre": (ROOT / "benchmarks" / "skills" / "han_modular_hard_centre.mpnet", "search"),
}
FIXED = {
    "zero": ROOT / "skills" / "han_modular.mpnet",
    "force": ROOT / "benchmarks" / "skills" / "han_force_following.mpnet",
    "scripted": ROOT / "skills" / "han_modular_plus.mpnet",
    "hard_scripted": ROOT / "benchmarks" / "skills" / "han_modular_hard.mpnet",
    "hard_centre_scripted": ROOT / "benchmarks" / "skills" / "han_modular_hard_centre.mpnet",
}
EVAL_SEED = 100_000


def success_rate(path: Path, episodes: int, policy: str) -> tuple[float, float]:
    summary = run_episodes(check_file(path).model, episodes, EVAL_SEED, policy=policy)
    return summary.success_rate, summary.ticks_per_s


def learned_row(name: str, seeds: list[int], episodes: int, every: int, probe: int, final: int, envs: int,
                work: Path) -> dict:
    path, primitive = LEARNED[name]
    runs = []
    for seed in seeds:
        out = work / f"{name}_seed{seed}"
        curve, wall, steps = [(0, success_rate(path, probe, "zero")[0])], 0.0, 0
        for budget in range(every, episodes + 1, every):
            result = finished(train(path, primitive, episodes=budget, envs=envs, seed=seed, out=out,
                                    resume=budget > every))
            wall, steps = wall + result.wall_s, result.env_steps
            curve.append((budget, success_rate(path, probe, result.policy)[0]))
        rate, _ = success_rate(path, final, result.policy)
        runs.append({"seed": seed, "curve": curve, "final": rate, "train_wall_s": wall, "env_steps": steps})
    finals = [r["final"] for r in runs]
    return {"row": name, "runs": runs, "median": statistics.median(finals), "worst": min(finals)}


def fixed_row(name: str, final: int) -> dict:
    rate, ticks = success_rate(FIXED[name], final, "zero")
    return {"row": name, "final": rate, "ticks_per_s": ticks}


def throughput(name: str, episodes: int = 20) -> dict:
    """Environment steps and control ticks per second with random actions, resets included, against
    the interpreter alone running the same episodes (same seeds, the same actions handed to it
    directly, without observations, rewards or Gymnasium): the learning overhead. The two
    alternate episode by episode, so that a busy machine slows both alike."""
    import numpy as np

    from amp_dsl.rl.env import AdaptivePrimitiveEnv
    from amp_dsl.runtime.episode import Episode, Event
    from amp_dsl.runtime.program import compile_skill

    path, primitive = LEARNED[name]
    env = AdaptivePrimitiveEnv(path, primitive, training=False)
    runner = Episode(compile_skill(env.model), env.world, {})
    rng = np.random.default_rng(0)
    steps = env_ticks = plain_ticks = 0
    env_s = plain_s = 0.0
    env.reset(seed=episodes)  # warm-up: compiled kernels load on first use
    for k in range(episodes):
        actions = []
        start = time.perf_counter()
        env.reset(seed=k)
        done = False
        while not done:
            actions.append(rng.uniform(-1, 1, env.action_space.shape))
            _, _, terminated, truncated, _ = env.step(actions[-1])
            done = terminated or truncated
        env_s += time.perf_counter() - start
        steps += len(actions)
        env_ticks += env.episode.net_tick
        start = time.perf_counter()
        runner.reset(env.episode.seed)
        event = runner.advance(env.name)
        for action in actions:
            if event is not Event.DECISION:
                break
            runner.act(action)
            event = runner.advance(env.name)
        plain_s += time.perf_counter() - start
        plain_ticks += runner.net_tick
    env.close()
    env_rate, plain_rate = env_ticks / env_s, plain_ticks / plain_s
    return {"row": name, "env_steps_per_s": steps / env_s, "env_ticks_per_s": env_rate,
            "interpreter_ticks_per_s": plain_rate, "overhead": 1.0 - env_rate / plain_rate}


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.5, 4), dpi=110)
    for row in rows:
        for run in row.get("runs", []):
            xs, ys = zip(*run["curve"])
            ax.plot(xs, [100 * y for y in ys], marker="o", label=f"{row['row']} seed {run['seed']}")
        if "runs" not in row:  # no learning: its final rate as a reference line
            ax.axhline(100 * row["final"], linestyle="--", linewidth=1, color="grey")
            ax.annotate(f"{row['row']} (no learning)", (0, 100 * row["final"]), fontsize=7, color="grey",
                        xytext=(2, 2), textcoords="offset points")
    ax.set_xlabel("training episodes")
    ax.set_ylabel("success on fresh episodes (%)")
    ax.set_ylim(-2, 102)
    ax.grid(alpha=0.3)
    if any(line.get_label()[:1] != "_" for line in ax.lines):
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # beside the curves
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def combine(parts: list[dict]) -> tuple[list[dict], list[dict]]:
    """Rows and throughput of several partial runs (for example one process per seed) as one result."""
    rows = merge_rows(parts)
    for row in rows:
        if "runs" in row:
            finals = [r["final"] for r in row["runs"]]
            row["median"], row["worst"] = statistics.median(finals), min(finals)
    speed = {r["row"]: r for part in parts for r in part.get("throughput", [])}
    return rows, list(speed.values())


def report(rows: list[dict], speed: list[dict]) -> None:
    print("| row | final success on 100 fresh episodes: per seed (median / worst) | training time per seed |")
    print("|---|---:|---:|")
    for row in rows:
        if "runs" in row:
            finals = ", ".join(f"{r['final']:.0%}" for r in row["runs"])
            walls = ", ".join(f"{r['train_wall_s']:.0f} s" for r in row["runs"])
            print(f"| {row['row']} | {finals} ({row['median']:.0%} / {row['worst']:.0%}) | {walls} |")
        else:
            print(f"| {row['row']} | {row['final']:.0%} (no learning) | - |")
    if speed:
        print("\n| row | env steps/s | env ticks/s | interpreter ticks/s | learning overhead |")
        print("|---|---:|---:|---:|---:|")
        for r in speed:
            print(f"| {r['row']} | {r['env_steps_per_s']:.1f} | {r['env_ticks_per_s']:,.0f} | "
                  f"{r['interpreter_ticks_per_s']:,.0f} | {r['overhead']:.0%} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", nargs="+", default=[*LEARNED, *FIXED])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--every", type=int, default=100)
    parser.add_argument("--probe", type=int, default=20)
    parser.add_argument("--final", type=int, default=100)
    parser.add_argument("--envs", type=int, default=2)
    parser.add_argument("--no-throughput", action="store_true", help="skip the environment-speed measurement")
    parser.add_argument("--combine", nargs="+", type=Path, metavar="JSON",
                        help="merge the han_modular.json of partial runs into --out instead of running")
    parser.add_argument("--out", type=Path, default=RESULTS / "han_modular")
    add_arguments(parser)
    args = parser.parse_args()
    start = time.perf_counter()
    if args.combine:
        rows, speed = combine([json.loads(p.read_text()) for p in args.combine])
    else:
        learned = [(name, [seed], args.episodes, args.every, args.probe, args.final, args.envs, args.out)
                   for name in args.rows if name in LEARNED for seed in args.seeds]
        fixed = [(name, args.final) for name in args.rows if name not in LEARNED]
        parts = run_jobs(learned_row, learned, args.backend, args.address, args.envs) + \
            run_jobs(fixed_row, fixed, args.backend, args.address)
        rows, _ = combine([{"rows": [row]} for row in parts])
        rows.sort(key=lambda row: args.rows.index(row["row"]))
        speed = [] if args.no_throughput else [throughput(name) for name in args.rows if name in LEARNED]
    args.out.mkdir(parents=True, exist_ok=True)
    settings = {k: v for k, v in vars(args).items() if k not in ("combine", "out")}  # no paths of this machine
    result = {"arguments": settings | {"merged_runs": len(args.combine or [])}, "rows": rows, "throughput": speed,
              "wall_s": time.perf_counter() - start}
    (args.out / "han_modular.json").write_text(json.dumps(result, indent=2) + "\n")
    plot(rows, args.out / "learning_curves.png")
    report(rows, speed)


if __name__ == "__main__":
    main()
