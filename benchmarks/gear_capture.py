"""How far a residual over the example's observations can get on `gear_shaft`: the bore's capture.

`skills/gear_residual.mpnet` observes the force, the TCP position in the believed frame and the
segment's phase, not the torques. On the shaft's top face nothing of that says where the bore is
(the reaction is straight up, friction opposes the motion), so a residual can only search. Measured
here, on the example's own net with hand-written residual policies in place of the learned one
(the same action space: a force in [-5, 5] N per axis, which is a set-point of the force *reading*,
so the TCP moves against its sign):

  sweep      an oracle that knows the true shaft: once on the shaft top it presses `--press` N and
             slides along x through a line `perpendicular` mm beside the true axis at `speed`: the
             capture (how close the bore must pass, how slowly) without any search
  spiral     a search written by hand over the example's observations: the same press, an
             Archimedean spiral about the believed axis (pitch, path speed) by position feedback

    python benchmarks/gear_capture.py [--episodes 12] [--search 100]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from amp_dsl.pipeline import check_file
from amp_dsl.runtime.episode import Episode
from amp_dsl.runtime.program import compile_skill
from amp_dsl.runtime.session import open_world

ROOT = Path(__file__).resolve().parent.parent
SKILL = ROOT / "skills" / "gear_residual.mpnet"
EVAL_SEED = 100_000
STIFFNESS = 300.0   # N/m, the example's assembly stiffness: its spring pulls the TCP back to the path
RESIDUAL_N = 5.0    # the residual's half-range


class _OnTheShaft:
    """Residual policies that act once the gear rests on the shaft top (force reading above 0.5 N):
    a press held by integrating the force error, and a lateral position target tracked by feedback
    `gain` (N/m) on top of cancelling the assembly spring (observations: force x y z, position x y z
    in the believed frame, phase)."""

    def __init__(self, press: float, gain: float = 2000.0):
        self.press, self.gain = press, gain

    def reset(self) -> None:
        self.t, self.press_residual, self.contact = 0.0, 0.0, False

    def target(self) -> np.ndarray:
        raise NotImplementedError

    def act(self, observation: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        fz, position = observation[2], observation[3:5]
        if not self.contact and fz < 0.5:
            return np.zeros(3)
        self.contact = True
        self.t += 0.1
        push = STIFFNESS * position + self.gain * (self.target() - position)   # the force that moves the TCP
        self.press_residual = float(np.clip(self.press_residual + 0.5 * (self.press - fz), -RESIDUAL_N, RESIDUAL_N))
        return np.clip(np.array([-push[0], -push[1], self.press_residual]) / RESIDUAL_N, -1.0, 1.0)


class Sweep(_OnTheShaft):
    def __init__(self, speed: float, perpendicular: float, press: float, start: float = 1.5e-3):
        super().__init__(press)
        self.speed, self.perpendicular, self.start = speed, perpendicular, start
        self.axis = np.zeros(2)   # the true shaft axis in the believed frame, set per episode

    def target(self) -> np.ndarray:
        return self.axis + np.array([-self.start + self.speed * self.t, self.perpendicular])


class Spiral(_OnTheShaft):
    def __init__(self, pitch: float, speed: float, press: float):
        super().__init__(press)
        self.pitch, self.speed = pitch, speed

    def target(self) -> np.ndarray:
        angle = math.sqrt(4.0 * math.pi * self.speed * self.t / self.pitch)   # constant path speed
        radius = self.pitch * angle / (2.0 * math.pi)
        return radius * np.array([math.cos(angle), math.sin(angle)])


def run(policy: _OnTheShaft, episodes: int) -> list[dict]:
    model = check_file(SKILL).model
    world = open_world(model)
    try:
        episode = Episode(compile_skill(model), world, {"assemble": policy})
        rows = []
        for seed in range(EVAL_SEED, EVAL_SEED + episodes):
            episode.reset(seed)
            believed, true = episode.believed["gear_base"], world.objects["gear_base"].true_pose
            offset = believed.inverse().compose(true).p[:2]
            if isinstance(policy, Sweep):
                policy.axis = offset
            episode.advance()
            rows.append({"seed": seed, "offset_mm": float(np.hypot(*offset) * 1e3), "outcome": episode.outcome,
                         "reason": episode.reason})
        return rows
    finally:
        world.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=12, help="episodes per sweep")
    parser.add_argument("--search", type=int, default=100, help="episodes per spiral")
    parser.add_argument("--press", type=float, default=1.5, help="N")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    results = []
    for speed, perpendicular in [(1, 0), (3, 0), (6, 0), (1, 0.05), (1, 0.1), (1, 0.2)]:
        rows = run(Sweep(speed * 1e-3, perpendicular * 1e-3, args.press), args.episodes)
        results.append({"policy": "sweep", "speed_mm_s": speed, "perpendicular_mm": perpendicular, "rows": rows})
    for pitch, speed in [(0.2, 1), (0.8, 2), (0.8, 5)]:
        rows = run(Spiral(pitch * 1e-3, speed * 1e-3, args.press), args.search)
        results.append({"policy": "spiral", "pitch_mm": pitch, "speed_mm_s": speed, "rows": rows})
    if args.json:
        args.json.write_text(json.dumps({"press_n": args.press, "results": results}, indent=1) + "\n")
    print(f"{SKILL.name}, press {args.press} N, evaluation episodes from seed {EVAL_SEED}\n")
    print("| policy | settings | episodes | inserted | other endings |")
    print("|---|---|---:|---:|---|")
    for result in results:
        rows = result["rows"]
        settings = ", ".join(f"{k} {v:g}" for k, v in result.items() if k not in ("policy", "rows"))
        ends: dict[str, int] = {}
        for r in rows:
            if r["outcome"] != "success":
                ends[r["reason"]] = ends.get(r["reason"], 0) + 1
        print(f"| {result['policy']} | {settings} | {len(rows)} | {sum(r['outcome'] == 'success' for r in rows)} | "
              + ", ".join(f"{reason} {n}" for reason, n in sorted(ends.items(), key=lambda kv: -kv[1])) + " |")


if __name__ == "__main__":
    main()
