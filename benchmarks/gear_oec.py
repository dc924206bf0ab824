"""OEC-IRRL's Table 2 on `gear_shaft`: one demonstration and a residual against the baselines.

The base anywhere in 300 x 300 mm and turned up to +-30 deg, believed with
1 mm / 0.5 deg error (each skill's `randomize`). Rows:

  vmp        skills/gear_residual.mpnet with the zero residual: the via-point movement primitive alone
  servo      benchmarks/skills/gear_visual_servo.mpnet: a straight line to the believed seat, the
             residual always on (trained)
  model      benchmarks/skills/gear_model_based.mpnet: a straight transfer above the believed shaft, a
             constant-speed descent, the residual from there (trained)
  ours       skills/gear_residual.mpnet: the VMP, the stiffness switch at the bottleneck, the residual
             during assembly (trained with its learn block: SAC and the error curriculum)
  recurrent  the same net, its residual trained with recurrent_ppo (an LSTM over the observations)

Each learned row is trained for `--episodes` per seed (the issue's budget: at most 300) with its
learn block, then every row is evaluated on the same `--final` fresh episodes (seeds from 100000,
never used in training). Columns as the paper's: success, duration mean +- std (successful
episodes), mean contact force per world axis +- std over the episodes. Writes `gear_oec.json` and
the table into `--out`; partial runs (a row, a seed) can run in parallel processes and be merged:

    python benchmarks/gear_oec.py --rows ours --seeds 0 --out /tmp/ours0
    python benchmarks/gear_oec.py --combine /tmp/*/gear_oec.json

or, with `--backend ray`, as Ray tasks (one per row and seed, each reserving `--envs` CPUs).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

from backends import add_arguments, finished, run_jobs
from partial_runs import merge_rows

from amp_dsl.pipeline import check_file
from amp_dsl.rl.train import train
from amp_dsl.runtime.session import run_episodes

ROOT = Path(__file__).resolve().parent.parent
RESULTS = Path(__file__).parent / "results"
OURS = ROOT / "skills" / "gear_residual.mpnet"
LEARNED = {  # row: (skill, adaptive primitive, algorithm; None: the learn block's)
    "servo": (ROOT / "benchmarks" / "skills" / "gear_visual_servo.mpnet", "servo", None),
    "model": (ROOT / "benchmarks" / "skills" / "gear_model_based.mpnet", "descend", None),
    "ours": (OURS, "assemble", None),
    "recurrent": (OURS, "assemble", "recurrent_ppo"),
}
FIXED = {"vmp": OURS}
EVAL_SEED = 100_000


def evaluate(path: Path, episodes: int, policy: str) -> dict:
    """Success, duration of the successful episodes and mean |contact force| per axis on the evaluation episodes."""
    results = run_episodes(check_file(path).model, episodes, EVAL_SEED, policy=policy).episodes
    durations = [e.duration_s for e in results if e.outcome == "success"]
    forces = np.array([e.mean_axis_force_n for e in results])
    reasons: dict[str, int] = {}
    for e in results:
        if e.outcome != "success":
            reasons[e.reason or e.outcome] = reasons.get(e.reason or e.outcome, 0) + 1
    return {"success": sum(e.outcome == "success" for e in results) / len(results),
            "duration_s": [statistics.fmean(durations), statistics.pstdev(durations)] if durations else None,
            "force_n": {axis: [float(forces[:, k].mean()), float(forces[:, k].std())] for k, axis in enumerate("xyz")},
            "failures": reasons}


def learned_row(name: str, seeds: list[int], episodes: int, final: int, envs: int, work: Path) -> dict:
    path, primitive, algorithm = LEARNED[name]
    runs = []
    for seed in seeds:
        result = finished(train(path, primitive, algorithm=algorithm, episodes=episodes, envs=envs, seed=seed,
                                out=work / f"{name}_seed{seed}"))
        runs.append({"seed": seed, "train_wall_s": result.wall_s, "env_steps": result.env_steps,
                     "training_success_last_20": result.final_success_rate} | evaluate(path, final, result.policy))
    return {"row": name, "runs": runs}


def fixed_row(name: str, final: int) -> dict:
    return {"row": name} | evaluate(FIXED[name], final, "zero")


def _cells(result: dict) -> str:
    duration = result["duration_s"]
    time_cell = f"{duration[0]:.2f} +- {duration[1]:.2f} s" if duration else "-"
    forces = " | ".join(f"{m:.2f} +- {s:.2f}" for m, s in result["force_n"].values())
    kinds: dict[str, int] = {}
    for reason, n in result["failures"].items():   # "limit: force 211.3 N > 30 N" counts as "limit: force"
        kind = reason.split(" > ")[0].rstrip("0123456789. N") if reason.startswith("limit:") else reason
        kinds[kind] = kinds.get(kind, 0) + n
    failures = ", ".join(f"{reason} {n}" for reason, n in sorted(kinds.items(), key=lambda kv: -kv[1]))
    return f"{result['success']:.0%} | {time_cell} | {forces} | {failures or '-'}"


def report(rows: list[dict]) -> None:
    print("| row | seed | success | duration | force x (N) | force y (N) | force z (N) | other endings |")
    print("|---|---:|---:|---:|---:|---:|---:|---|")
    for row in rows:
        for run in row.get("runs", [row]):
            print(f"| {row['row']} | {run.get('seed', '-')} | {_cells(run)} |")
        if len(row.get("runs", [])) > 1:
            print(f"| {row['row']} | median | {statistics.median(r['success'] for r in row['runs']):.0%} |"
                  " | | | | |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", nargs="+", default=[*FIXED, *LEARNED], choices=[*FIXED, *LEARNED])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--episodes", type=int, default=300)
    parser.add_argument("--final", type=int, default=100)
    parser.add_argument("--envs", type=int, default=1)
    parser.add_argument("--combine", nargs="+", type=Path, metavar="JSON",
                        help="merge the gear_oec.json of partial runs into --out instead of running")
    parser.add_argument("--out", type=Path, default=RESULTS / "gear_oec")
    add_arguments(parser)
    args = parser.parse_args()
    start = time.perf_counter()
    if args.combine:
        rows = merge_rows([json.loads(p.read_text()) for p in args.combine])
    else:
        learned = [(name, [seed], args.episodes, args.final, args.envs, args.out)
                   for name in args.rows if name in LEARNED for seed in args.seeds]
        fixed = [(name, args.final) for name in args.rows if name not in LEARNED]
        parts = run_jobs(learned_row, learned, args.backend, args.address, args.envs) + \
            run_jobs(fixed_row, fixed, args.backend, args.address)
        rows = sorted(merge_rows([{"rows": [row]} for row in parts]), key=lambda row: args.rows.index(row["row"]))
    args.out.mkdir(parents=True, exist_ok=True)
    settings = {k: v for k, v in vars(args).items() if k not in ("combine", "out")}  # no paths of this machine
    result = {"arguments": settings | {"merged_runs": len(args.combine or [])}, "rows": rows,
              "wall_s": time.perf_counter() - start}
    (args.out / "gear_oec.json").write_text(json.dumps(result, indent=2) + "\n")
    report(rows)


if __name__ == "__main__":
    main()
