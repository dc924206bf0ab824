"""The training curriculum: judged on windows of episodes at one spread, clamped to its range, wired to the env."""

from __future__ import annotations

import csv
import re

import numpy as np
import pytest
from conftest import ROOT

from amp_dsl.lang import model as m
from amp_dsl.rl.curriculum import WINDOW, Curriculum
from amp_dsl.rl.env import AdaptivePrimitiveEnv
from amp_dsl.rl.train import train

HAN = ROOT / "skills" / "han_modular.mpnet"
SPEC = m.Curriculum.make(target="frame.x", start=0.0, stop=0.001, step=0.0005, raise_at=0.8, lower_at=0.4)


def feed(curriculum: Curriculum, successes: int, failures: int = 0):
    changes = [curriculum.record(True) for _ in range(successes)] + [curriculum.record(False) for _ in range(failures)]
    return [c for c in changes if c is not None]


def test_a_window_of_successes_raises_the_spread_one_step_and_stops_at_the_end():
    curriculum = Curriculum(SPEC)
    assert feed(curriculum, WINDOW - 1) == [] and curriculum.spread == 0.0  # not judged before a full window
    assert feed(curriculum, 1) == [0.0005]
    assert feed(curriculum, 2 * WINDOW) == [0.001]                          # then clamped at `to`
    assert curriculum.spread == 0.001


def test_a_poor_window_lowers_it_and_a_middling_one_keeps_it():
    curriculum = Curriculum(SPEC, spread=0.001)
    assert feed(curriculum, 12, WINDOW - 12) == []                            # 60%: between the thresholds
    assert feed(curriculum, 8, WINDOW - 8) == [0.0005]                        # 40%: lower
    assert feed(curriculum, 0, 2 * WINDOW) == [0.0]                           # never below `from`


def test_the_environment_samples_the_spread_it_is_given():
    env = AdaptivePrimitiveEnv(HAN, "insert")
    try:
        nominal = env.world.objects["frame"].nominal.p.copy()
        env.set_spread("frame.x", 0.0)
        env.set_spread("frame.y", 0.0)
        env.reset(seed=3)
        assert np.allclose(env.world.objects["frame"].true_pose.p, nominal, atol=1e-12)
        env.set_spread("frame.x", 0.002)
        env.reset(seed=3)
        assert abs(env.world.objects["frame"].true_pose.p[0] - nominal[0]) > 1e-6
    finally:
        env.close()


@pytest.mark.parametrize("target, spread, words", [
    ("nope.x", 0.001, "`nope.x` is not a randomize entry of han_modular_insert; its entries are `frame.x`, `frame.y`"),
    ("frame.x", -0.001, "must be a finite number >= 0"), ("frame.x", float("nan"), "must be a finite number >= 0")])
def test_a_spread_for_no_entry_or_of_no_size_is_refused_when_set(target, spread, words):
    env = AdaptivePrimitiveEnv(HAN, "insert")
    try:
        with pytest.raises(ValueError, match=re.escape(words)):
            env.set_spread(target, spread)
    finally:
        env.close()


def test_training_with_a_curriculum_starts_at_its_first_spread_and_records_it(tmp_path):
    skill = tmp_path / "han_curriculum.mpnet"
    skill.write_text(HAN.read_text().replace(
        "            episodes 500\n",
        "            episodes 500\n            curriculum frame.x from 0.5 mm to 1 mm step 0.5 mm\n"
        "                raise when success >= 80% lower when success <= 40%\n"))
    result = train(skill, "insert", episodes=WINDOW + 1, out=tmp_path, seed=0)
    with (tmp_path / "han_modular_insert.insert.training" / "learning_curve.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert result.episodes == WINDOW + 1 and len(rows) == WINDOW + 1
    assert all(float(r["spread"]) == 0.0005 for r in rows[:WINDOW])          # judged only after a window
    assert float(rows[WINDOW]["spread"]) in (0.0005, 0.001)
