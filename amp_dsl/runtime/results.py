"""What episodes and runs measured: outcomes, durations and contact forces (ground truth)."""

from __future__ import annotations

import re
from collections import Counter
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from amp_dsl.lang import model as m
from amp_dsl.runtime.trace import Trace


#: entries of `ContactStatistics.values`: this tick's contact force norm, its peak over the episode, per
#: world axis the sum of its magnitude over ticks, and per world axis its peak (N); the control loop's
#: compiled sensing (`tick.sense`) updates them
FORCE, PEAK, AXIS_SUM, AXIS_PEAK = 0, 1, 2, 5
STATISTICS = 8


class ContactStatistics:
    """The held part's contact force over an episode, from the simulation's ground truth: the peak of its
    norm, and per world axis the sum over ticks and the peak of its magnitude."""

    def __init__(self):
        self.values = np.zeros(STATISTICS)

    @property
    def peak(self) -> float:
        return float(self.values[PEAK])

    @property
    def axis_sum(self) -> list[float]:
        return self.values[AXIS_SUM:AXIS_SUM + 3].tolist()

    @property
    def axis_peak(self) -> list[float]:
        return self.values[AXIS_PEAK:AXIS_PEAK + 3].tolist()


@dataclass
class EpisodeResult:
    seed: int
    outcome: str
    reason: Optional[str]
    duration_s: float
    path: list[str]
    peak_force_n: float
    ticks: int
    trace: Optional[Trace] = None
    mean_axis_force_n: tuple[float, float, float] = (0.0, 0.0, 0.0)   # |contact force| per world axis
    peak_axis_force_n: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def as_json(self) -> dict:
        return {"seed": self.seed, "outcome": self.outcome, "reason": self.reason,
                "duration_s": round(self.duration_s, 6), "path": self.path,
                "peak_force_n": round(self.peak_force_n, 4)}


@dataclass
class RunSummary:
    skill: str
    world: str
    episodes: list[EpisodeResult] = field(default_factory=list)
    stepping_s: float = 0.0
    ticks: int = 0
    interrupted: bool = False

    @property
    def success_rate(self) -> float:
        return sum(e.outcome == "success" for e in self.episodes) / len(self.episodes) if self.episodes else 0.0

    @property
    def mean_duration_s(self) -> Optional[float]:
        good = [e.duration_s for e in self.episodes if e.outcome == "success"]
        return sum(good) / len(good) if good else None

    @property
    def ticks_per_s(self) -> float:
        return self.ticks / self.stepping_s if self.stepping_s > 0 else 0.0

    def statistics(self) -> dict:
        """The evaluation columns: success, duration of successes (the mean as `as_json` names it, and the
        spread), contact force per axis (mean, peak)."""
        durations = [e.duration_s for e in self.episodes if e.outcome == "success"]
        mean = self.mean_duration_s
        std = (sum((d - mean) ** 2 for d in durations) / len(durations)) ** 0.5 if durations else None
        n, ran = max(1, len(self.episodes)), bool(self.episodes)  # none ran: nothing measured, no zeros
        return {
            "success_rate": self.success_rate if ran else None,
            "mean_duration_s": mean,
            "duration_std_s": std,
            "force_mean_n": {a: sum(e.mean_axis_force_n[i] for e in self.episodes) / n for i, a in enumerate("xyz")}
                            if ran else None,
            "force_peak_n": {a: max(e.peak_axis_force_n[i] for e in self.episodes) for i, a in enumerate("xyz")}
                            if ran else None,
        }

    def as_json(self) -> dict:
        mean = self.mean_duration_s
        return {"skill": self.skill, "world": self.world, "episodes": [e.as_json() for e in self.episodes],
                "success_rate": self.success_rate if self.episodes else None,
                "mean_duration_s": None if mean is None else round(mean, 6),
                "ticks_per_s": round(self.ticks_per_s, 1)} | ({"interrupted": True} if self.interrupted else {})


@dataclass(frozen=True)
class BoundCheck:
    """One bound of a `verify` block against what the runs measured."""

    bound: str
    required: str
    measured: str
    holds: Optional[bool]   # None: not judged (an interrupted run measured a part of what was asked)

    def as_json(self) -> dict:
        return {"bound": self.bound, "required": self.required, "measured": self.measured, "holds": self.holds}


def verify_checks(v: m.Verify, summary: RunSummary) -> list[BoundCheck]:
    """The verify block's bounds: `success` the fraction of runs ending in success, `duration` the mean
    duration of successful runs, `peak_force` the largest ground-truth contact force over all runs; none
    judged when no run ended (an interrupt before the first)."""
    required = {}
    if v.success is not None:
        required["success"] = f">= {v.success:.0%}"
    if v.duration is not None:
        required["duration"] = f"<= {v.duration:g} s"
    if v.peak_force is not None:
        required["peak_force"] = f"<= {v.peak_force:g} N"
    if not summary.episodes:
        return [BoundCheck(name, text, "-", None) for name, text in required.items()]
    checks = []
    if v.success is not None:
        checks.append(BoundCheck("success", required["success"], f"{summary.success_rate:.0%}",
                                 summary.success_rate >= v.success))
    if v.duration is not None:
        mean = summary.mean_duration_s
        checks.append(BoundCheck("duration", required["duration"], "no success" if mean is None else f"{mean:.2f} s",
                                 mean is not None and mean <= v.duration))
    if v.peak_force is not None:
        peak = max(e.peak_force_n for e in summary.episodes)
        checks.append(BoundCheck("peak_force", required["peak_force"], f"{peak:.1f} N", peak <= v.peak_force))
    return checks


#: a limit's reason (`limits.describe`): its measured value apart, and a workspace trip's TCP position left
#: out, so that the trips of one limit count together
_LIMIT_VALUE = re.compile(r"^(limit: (?:force|torque|velocity|time|workspace [xyz]) )(-?[\d.]+)( \S+ [<>] .*?)"
                          r"(?: \(tcp at .*\))?$")


def failure_reasons(summary: RunSummary) -> dict[str, int]:
    """How often each failure reason ended a run, most frequent first; the trips of one limit count as one
    reason, with the range of the values measured (`limit: force 38.0 to 44.1 N > 30 N`)."""
    counts: Counter = Counter()
    values: dict[str, list[str]] = {}
    for e in summary.episodes:
        if e.outcome == "success":
            continue
        reason = e.reason or "failure"
        match = _LIMIT_VALUE.match(reason)
        if match:
            key = match.group(1) + "\0" + match.group(3)
            values.setdefault(key, []).append(match.group(2))
            reason = key
        counts[reason] += 1
    out = {}
    for reason, count in counts.most_common():
        if reason in values:
            seen = sorted(set(values[reason]), key=float)
            reason = reason.replace("\0", seen[0] if len(seen) == 1 else f"{seen[0]} to {seen[-1]}")
        out[reason] = count
    return out
