"""Serrano-Munoz et al.'s object extraction: DDPG against TD3, their generalisation sweeps, and our row.

Rows:

  ddpg     skills/slot_extraction_ddpg.mpnet, trained (`--sessions` seeds, `--steps` each)
  td3      skills/slot_extraction_td3.mpnet, the same but for the algorithm and its noise
  guided   skills/slot_extraction_guided.mpnet: force-guided, no learning

The paper trains 10 sessions of 375k steps with exploration decaying over the
first 150k. That does not fit this machine: the skills scale the decay by
1/25 (6k steps) and `--steps` defaults to 375k/25 = 15k, the same factor.
`--scale K` trains at 1/K of the paper's budget instead: 375k/K steps, with
the skill's decay rewritten to 150k/K steps (the copy trained from is kept
beside the sessions).
Modes (`--mode`), each writing `<mode>.json` into `--out`, merged with `--combine`:

  train     the training curves: reward and episode length per episode over the steps (Fig. 4, 5)
  rotation  per slot rotation (every `--angle-step` deg over [0, 180]): mean reward, mean length,
            successes of `--episodes`, and the actions taken (Fig. 6, 7)
  position  per fixture position (every `--position-step` mm over 100 x 250 mm) at 50 and 130 deg:
            successes of `--episodes` (Fig. 8)

The sweeps act with the policy of session `--session` (its mean action), on
evaluation seeds from 100000. A case is solved when more than half of its
episodes extract the object.

    python benchmarks/extraction.py --mode train --rows ddpg --sessions 0 1 2 --out /tmp/ddpg
    python benchmarks/extraction.py --mode rotation --rows ddpg td3 guided --policies /tmp/ddpg /tmp/td3
    python benchmarks/extraction.py --combine /tmp/*/rotation.json --out benchmarks/results/extraction

`--backend ray` runs every session's training, or every row's sweep, as a Ray task of one CPU.
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import time
from pathlib import Path
from typing import Optional

import numpy as np

from backends import add_arguments, finished, run_jobs
from partial_runs import merge_rows

from amp_dsl.pipeline import check_text
from amp_dsl.rl.env import AdaptivePrimitiveEnv
from amp_dsl.runtime.policy import choose_policies
from amp_dsl.runtime.session import run_episodes

ROOT = Path(__file__).resolve().parent.parent
RESULTS = Path(__file__).parent / "results" / "extraction"
SKILLS = {name: ROOT / "skills" / f"slot_extraction_{name}.mpnet" for name in ("ddpg", "td3", "guided")}
LEARNED = ("ddpg", "td3")
SCALE = 25                      # the paper's budget divided by this, as the skills' decay is written
PAPER_STEPS = 375_000
PAPER_DECAY_STEPS = 150_000
DECAY = re.compile(r"(decay to [^\n]*? over )(\d+)( steps)")
EVAL_SEED = 100_000
ROTATION = re.compile(r"fixture\.c ~ uniform\([^)]*\)")


def placed(name: str, angle_deg: float, dx_mm: float = 0.0, dy_mm: float = 0.0):
    """The row's skill with the slot turned to `angle_deg` and the fixture moved by (dx, dy) mm."""
    path = SKILLS[name]
    text, count = ROTATION.subn(f"fixture.c ~ uniform({angle_deg:g} deg, {angle_deg:g} deg)\n"
                                f"        fixture.x ~ uniform({dx_mm:g} mm, {dx_mm:g} mm)\n"
                                f"        fixture.y ~ uniform({dy_mm:g} mm, {dy_mm:g} mm)", path.read_text())
    assert count == 1, f"{path.name}: the randomize block has no `fixture.c ~ uniform(...)` line"
    checked = check_text(text, str(path))
    assert checked.ok, checked.diagnostics
    return checked.model


def scaled_skill(name: str, scale: int, work: Path) -> Path:
    """The row's skill with its exploration decaying over the paper's 150k steps divided by `scale`."""
    path = SKILLS[name]
    if scale == SCALE:
        return path
    text, count = DECAY.subn(lambda m: f"{m[1]}{PAPER_DECAY_STEPS // scale}{m[3]}", path.read_text())
    assert count == 1, f"{path.name}: the learn block has no `noise ... decay to F over N steps`"
    work.mkdir(parents=True, exist_ok=True)
    copy = work / f"{path.stem}_scale{scale}.mpnet"
    copy.write_text(text)
    return copy


def train_row(name: str, sessions: list[int], steps: int, work: Path, scale: int = SCALE) -> dict:
    from amp_dsl.rl.train import train

    runs = []
    for session in sessions:
        result = finished(train(scaled_skill(name, scale, work), "extract", episodes=10**7, steps=steps, seed=session,
                                out=work / f"{name}_session{session}"))
        runs.append({"session": session, "steps": result.env_steps, "episodes": result.episodes,
                     "train_wall_s": result.wall_s, "policy": Path(result.policy).name,
                     "curve": [[r["reward"], r["length"], r["success"]] for r in result.curve]})
    return {"row": name, "runs": runs}


def episodes(name: str, model, policy_dir: Optional[Path], count: int) -> list[dict]:
    """`count` episodes of one placement: outcome, reward, length (decisions) and the actions taken."""
    if name not in LEARNED:   # no learning: the net runs to its end
        return [{"success": e.outcome == "success", "reward": None, "length": None, "actions": [],
                 "peak_force_n": e.peak_force_n} for e in run_episodes(model, count, EVAL_SEED, policy="zero").episodes]
    env = AdaptivePrimitiveEnv(model, "extract", training=False)
    policy = choose_policies(model, str(policy_dir / f"{model.name}.extract.safetensors"))["extract"]
    rng = np.random.default_rng(0)
    rows = []
    try:
        for k in range(count):
            observation, _ = env.reset(seed=EVAL_SEED + k)
            policy.reset()
            total, actions, done, info = 0.0, [], False, {}
            while not done:
                action = np.clip(policy.act(observation, rng), -1.0, 1.0)
                actions.append([round(float(a), 4) for a in action])
                observation, reward, terminated, truncated, info = env.step(action)
                total += reward
                done = terminated or truncated
            rows.append({"success": bool(info.get("is_success")), "reward": total, "length": len(actions),
                         "actions": actions, "peak_force_n": env.episode.contacts.peak})
    finally:
        env.close()
    return rows


def summary(rows: list[dict]) -> dict:
    rewards = [r["reward"] for r in rows if r["reward"] is not None]
    lengths = [r["length"] for r in rows if r["length"] is not None]
    return {"successes": sum(r["success"] for r in rows), "episodes": len(rows),
            "peak_force_n": max(r["peak_force_n"] for r in rows),
            "mean_reward": statistics.fmean(rewards) if rewards else None,
            "mean_length": statistics.fmean(lengths) if lengths else None}


def rotation_sweep(name: str, policy_dir: Optional[Path], step: float, count: int) -> dict:
    cases = []
    for angle in np.arange(0.0, 180.0 + 1e-9, step):
        rows = episodes(name, placed(name, float(angle)), policy_dir, count)
        cases.append({"angle_deg": float(angle), **summary(rows), "actions": [a for r in rows for a in r["actions"]]})
    return {"row": name, "cases": cases}


def position_sweep(name: str, policy_dir: Optional[Path], step: float, count: int,
                   angles: tuple[float, ...] = (50.0, 130.0)) -> dict:
    cases = []
    for angle in angles:
        for dx in np.arange(-50.0, 50.0 + 1e-9, step):
            for dy in np.arange(-125.0, 125.0 + 1e-9, step):
                rows = episodes(name, placed(name, angle, float(dx), float(dy)), policy_dir, count)
                cases.append({"angle_deg": angle, "dx_mm": float(dx), "dy_mm": float(dy), **summary(rows)})
    return {"row": name, "cases": cases}


def sweep_row(mode: str, name: str, policy_dir: Optional[Path], args, session: Optional[int]) -> dict:
    """One row's rotation or position sweep, with the session it used and its own wall time."""
    start = time.perf_counter()
    row = (rotation_sweep(name, policy_dir, args.angle_step, args.episodes) if mode == "rotation"
           else position_sweep(name, policy_dir, args.position_step, args.episodes, tuple(args.angles)))
    return row | {"session": session, "wall_s": time.perf_counter() - start}


def solved(case: dict) -> bool:
    return case["successes"] > case["episodes"] / 2


#: an action component at 99% of its bound or more is "at a bound" (the paper: TD3 acts at the bounds)
AT_BOUND = 0.99


def per_fifth(curve: list[list]) -> list[float]:
    """The share of training episodes that extracted, in each fifth of the session's steps."""
    steps = np.cumsum([c[1] for c in curve])
    fifth = np.minimum((5 * (steps - 1)) // max(1, steps[-1]), 4)
    return [statistics.fmean(c[2] for c, k in zip(curve, fifth) if k == f) if (fifth == f).any() else float("nan")
            for f in range(5)]


def action_contrast(cases: list[dict]) -> tuple[Optional[float], Optional[float], Optional[float]]:
    """The paper's two contrasts in a rotation sweep: the mean length over the angles where every episode
    extracted (the shorter episodes), the share of decisions with a component at a bound and the mean
    action norm (inside, or at the bounds); None where there is nothing to measure."""
    full = [c["mean_length"] for c in cases if c["mean_length"] is not None and c["successes"] == c["episodes"]]
    actions = np.array([a for c in cases for a in c.get("actions", [])])
    if not len(actions):
        return (statistics.fmean(full) if full else None), None, None
    bound = float(np.mean((np.abs(actions) >= AT_BOUND).any(axis=1)))
    return (statistics.fmean(full) if full else None), bound, float(np.mean(np.linalg.norm(actions, axis=1)))


def report(mode: str, rows: list[dict]) -> None:
    if mode == "train":
        print("| row | session | steps | episodes | training time | extracted, per fifth of the steps "
              "| extracted, last 100 episodes | mean length, last 100 |")
        print("|---|---:|---:|---:|---:|---|---:|---:|")
        for row in rows:
            for run in row["runs"]:
                last = run["curve"][-100:]
                fifths = ", ".join(f"{share:.0%}" for share in per_fifth(run["curve"]))
                print(f"| {row['row']} | {run['session']} | {run['steps']:,} | {run['episodes']} | "
                      f"{run['train_wall_s']:.0f} s | {fifths} | {sum(c[2] for c in last)} of {len(last)} | "
                      f"{statistics.fmean(c[1] for c in last):.1f} |")
        return
    print("| row | session | cases | solved (more than half extracted) | episodes extracted | mean length "
          "| length where all extracted | at a bound, mean action norm | peak contact force | sweep time |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    shares: dict[str, list[float]] = {}
    for row in rows:
        cases = row["cases"]
        lengths = [c["mean_length"] for c in cases if c["mean_length"] is not None]
        shares.setdefault(row["row"], []).append(sum(map(solved, cases)) / len(cases))
        session = "-" if row.get("session") is None else row["session"]
        length = f"{statistics.fmean(lengths):.1f}" if lengths else "-"
        full, bound, norm = action_contrast(cases)
        wall = f"{row['wall_s']:.0f} s" if row.get("wall_s") else "-"
        print(f"| {row['row']} | {session} | {len(cases)} | {shares[row['row']][-1]:.1%} | "
              f"{sum(c['successes'] for c in cases)} of {sum(c['episodes'] for c in cases)} | {length} | "
              f"{'-' if full is None else f'{full:.1f}'} | {'-' if bound is None else f'{bound:.0%}, {norm:.2f}'} | "
              f"{max(c['peak_force_n'] for c in cases):.1f} N | {wall} |")
    for name, values in shares.items():
        if len(values) > 1:
            print(f"\n{name}: {statistics.fmean(values):.1%} +- {statistics.pstdev(values):.1%} of the cases solved "
                  f"over {len(values)} sessions")


def plot(mode: str, rows: list[dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if mode == "train":
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.5), dpi=110)
        for row in rows:
            grid = np.linspace(0, min(sum(c[1] for c in run["curve"]) for run in row["runs"]), 60)
            for k, label in ((0, "reward"), (1, "episode length")):
                series = []
                for run in row["runs"]:
                    steps = np.cumsum([c[1] for c in run["curve"]])
                    window = min(20, len(steps))
                    values = np.convolve([c[k] for c in run["curve"]], np.ones(window) / window, mode="valid")
                    series.append(np.interp(grid, steps[window - 1:], values))
                mean, std = np.mean(series, axis=0), np.std(series, axis=0)
                axes[k].plot(grid, mean, label=row["row"])
                axes[k].fill_between(grid, mean - std, mean + std, alpha=0.2)
                axes[k].set_xlabel("environment steps")
                axes[k].set_ylabel(f"{label} (20-episode mean; mean +- std over sessions)")
        axes[0].legend()
    elif mode == "rotation":  # the paper's Fig. 7 (per angle: successes, mean reward, mean length) and Fig. 6
        fig, grid = plt.subplots(2, 2, figsize=(10, 7), dpi=110, constrained_layout=True)
        per_angle = (("successes", "share of episodes extracted"), ("mean_reward", "mean reward"),
                     ("mean_length", "mean length (decisions)"))
        for row, colour in zip(rows, _shades(rows, plt)):
            cases = row["cases"]
            angles = [c["angle_deg"] for c in cases]
            label = row["row"] if row.get("session") is None else f"{row['row']} session {row['session']}"
            for axis, (key, _) in zip(grid.flat, per_angle):
                values = [np.nan if c[key] is None else c[key] / (c["episodes"] if key == "successes" else 1)
                          for c in cases]
                axis.plot(angles, values, marker=".", label=label, color=colour)
            actions = np.array([a for c in cases for a in c["actions"]])
            grid[1][1].scatter(*(actions.T if len(actions) else ([], [])), s=2, alpha=0.3, label=label, color=colour)
        for axis, (_, title) in zip(grid.flat, per_angle):
            axis.set_xlabel("slot rotation (deg)")
            axis.set_ylabel(title)
        grid[0][0].legend(fontsize=7)
        grid[1][1].set_xlabel("action x (of 1 cm)")
        grid[1][1].set_ylabel("action y (of 1 cm)")
        grid[1][1].set_aspect("equal")
        grid[1][1].set_title("actions taken (Fig. 6)", fontsize=9)
    else:
        fig, axes = plt.subplots(len(rows), 2, figsize=(7, 3 * len(rows)), dpi=110, squeeze=False,
                                 constrained_layout=True)
        for r, row in enumerate(rows):
            for a, angle in enumerate((50.0, 130.0)):
                if not any(c["angle_deg"] == angle for c in row["cases"]):
                    continue
                cases = [c for c in row["cases"] if c["angle_deg"] == angle]
                xs, ys = sorted({c["dx_mm"] for c in cases}), sorted({c["dy_mm"] for c in cases})
                grid = np.full((len(ys), len(xs)), np.nan)
                for c in cases:
                    grid[ys.index(c["dy_mm"]), xs.index(c["dx_mm"])] = c["successes"] / c["episodes"]
                image = axes[r][a].imshow(grid, origin="lower", vmin=0, vmax=1, aspect="auto",
                                          extent=[xs[0], xs[-1], ys[0], ys[-1]])
                session = "" if row.get("session") is None else f" session {row['session']}"
                axes[r][a].set_title(f"{row['row']}{session}, {angle:g} deg", fontsize=9)
                axes[r][a].set_xlabel("fixture x offset (mm)")
                axes[r][a].set_ylabel("fixture y offset (mm)")
        fig.colorbar(image, ax=axes, label="share extracted")
    fig.savefig(out / f"{mode}.png", bbox_inches="tight")
    plt.close(fig)


#: one colour family per row, so that the two algorithms' sessions read apart (the paper's Fig. 6 contrast)
FAMILIES = {"ddpg": "Blues", "td3": "Oranges", "guided": "Greens"}


def _shades(rows: list[dict], plt) -> list:
    """A colour per row: its algorithm's family, a darker shade for each further session."""
    count = {name: sum(r["row"] == name for r in rows) for name in FAMILIES}
    seen: dict[str, int] = {}
    shades = []
    for row in rows:
        k = seen[row["row"]] = seen.get(row["row"], -1) + 1
        shades.append(plt.get_cmap(FAMILIES[row["row"]])(0.45 + 0.5 * k / max(1, count[row["row"]] - 1)))
    return shades


def combine(parts: list[dict]) -> tuple[str, list[dict]]:
    """One mode's partial results (sessions, rows or angles run apart) as one."""
    mode = parts[0]["mode"]
    assert all(part["mode"] == mode for part in parts), "--combine merges results of one mode"
    if mode == "train":
        return mode, merge_rows(parts, order="session")
    rows: dict[str, dict] = {}   # one sweep per row and session, its cases pooled (angles run apart)
    for row in (row for part in parts for row in part["rows"]):
        key = f"{row['row']} {row.get('session')}"
        rows[key] = rows[key] | {"cases": rows[key]["cases"] + row["cases"],
                                 "wall_s": rows[key].get("wall_s", 0.0) + row.get("wall_s", 0.0)} if key in rows else row
    return mode, list(rows.values())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mode", choices=("train", "rotation", "position"), default="train")
    parser.add_argument("--rows", nargs="+", choices=tuple(SKILLS), default=list(LEARNED))
    parser.add_argument("--sessions", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--scale", type=int, default=SCALE, help="train at 1/K of the paper's steps and decay")
    parser.add_argument("--steps", type=int, default=None, help="training steps per session (default 375k/K)")
    parser.add_argument("--policies", nargs="+", type=Path, default=[],
                        help="the --out of each learned row's training, in --rows order")
    parser.add_argument("--session", type=int, default=0, help="the session whose policy the sweeps use")
    parser.add_argument("--angle-step", type=float, default=5.0)
    parser.add_argument("--position-step", type=float, default=10.0)
    parser.add_argument("--angles", nargs="+", type=float, default=[50.0, 130.0],
                        help="the position sweep's slot rotations (deg)")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--combine", nargs="+", type=Path, metavar="JSON")
    parser.add_argument("--out", type=Path, default=RESULTS)
    add_arguments(parser)
    args = parser.parse_args()
    args.steps = args.steps or PAPER_STEPS // args.scale
    start = time.perf_counter()
    scale = args.scale
    if args.combine:
        parts = [json.loads(p.read_text()) for p in args.combine]
        mode, rows = combine(parts)
        scale = parts[0].get("scale", SCALE)
    else:
        mode = args.mode
        if mode == "train":
            jobs = [(name, [session], args.steps, args.out, args.scale) for name in args.rows if name in LEARNED
                    for session in args.sessions]
            rows = merge_rows([{"rows": [row]} for row in run_jobs(train_row, jobs, args.backend, args.address)],
                              order="session")
        else:
            policies = dict(zip([name for name in args.rows if name in LEARNED], args.policies))
            jobs = [(mode, name, policies[name] / f"{name}_session{args.session}" if name in LEARNED else None,
                     args, args.session if name in LEARNED else None) for name in args.rows]
            rows = run_jobs(sweep_row, jobs, args.backend, args.address)
    args.out.mkdir(parents=True, exist_ok=True)
    settings = {k: v for k, v in vars(args).items() if k not in ("combine", "out", "policies")}
    result = {"mode": mode, "scale": scale, "arguments": settings | {"merged_runs": len(args.combine or [])},
              "rows": rows, "wall_s": time.perf_counter() - start}
    (args.out / f"{mode}.json").write_text(json.dumps(result) + "\n")
    plot(mode, rows, args.out)
    report(mode, rows)


if __name__ == "__main__":
    main()
