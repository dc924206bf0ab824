"""A training curriculum: the spread of one randomize entry, moved by the recent success rate.

`curriculum TARGET from Q1 to Q2 step S raise when success >= R1 lower when
success <= R2` starts training at spread Q1. After every `WINDOW` finished
episodes at one spread, the success rate over them decides: at least R1
moves the spread one step towards Q2 (harder), at most R2 one step back
towards Q1, anything between keeps it. Each judgement uses only episodes
run at the current spread, so a change is never credited to the previous one.
"""

from __future__ import annotations

from typing import Optional

from amp_dsl.lang import model as m

#: episodes at one spread before the success rate is judged
WINDOW = 20


class Curriculum:
    def __init__(self, spec: m.Curriculum, spread: Optional[float] = None):
        self.spec = spec
        self.spread = spec.start if spread is None else spread
        self._results: list[bool] = []

    @property
    def target(self) -> str:
        return self.spec.target

    def record(self, success: bool) -> Optional[float]:
        """Count one finished training episode; the new spread when it changes, else None."""
        self._results.append(success)
        if len(self._results) < WINDOW:
            return None
        rate = sum(self._results) / len(self._results)
        self._results.clear()
        spec = self.spec
        towards_stop = 1.0 if spec.stop >= spec.start else -1.0
        if rate >= spec.raise_at:
            moved = self.spread + towards_stop * spec.step
            moved = min(moved, spec.stop) if towards_stop > 0 else max(moved, spec.stop)
        elif rate <= spec.lower_at:
            moved = self.spread - towards_stop * spec.step
            moved = max(moved, spec.start) if towards_stop > 0 else min(moved, spec.start)
        else:
            return None
        if abs(moved - self.spread) < 1e-15:
            return None
        self.spread = moved
        return moved
