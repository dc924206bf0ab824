"""Exploration noise with a schedule: `noise ... scale K decay to F over N steps` (docs/reference.md section 6)."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from test_values import codes, skill

from amp_dsl.cli import run
from amp_dsl.lang.formatter import format_source
from amp_dsl.lang.parser import parse
from amp_dsl.pipeline import check_text

SCHEDULED = "noise ornstein_uhlenbeck(theta = 0.15, sigma = 0.2) scale 0.1 decay to 0.001 over 150000 steps"


def learned_noise(line: str, algorithm: str = "td3"):
    checked = check_text(skill(learn=f"algorithm {algorithm}\n            {line}"))
    assert checked.ok, checked.diagnostics
    return checked.model.states["p"].learn.noise


def test_the_papers_schedule_is_read_as_written():
    noise = learned_noise(SCHEDULED)
    assert (noise.kind, noise.std, noise.theta) == ("ornstein_uhlenbeck", 0.2, 0.15)
    assert (noise.scale, noise.final, noise.decay_steps) == (0.1, 0.001, 150000)


def test_the_factor_falls_linearly_from_the_scale_to_the_final_share_and_stays():
    noise = learned_noise(SCHEDULED)
    assert noise.factor(0) == pytest.approx(0.1)
    assert noise.factor(75000) == pytest.approx(0.1 * (1 + 0.001) / 2)
    assert noise.factor(150000) == noise.factor(10**7) == pytest.approx(1e-4)
    assert learned_noise("noise gaussian(0.1) scale 0.5").factor(10**6) == 0.5   # no decay: the scale alone
    assert learned_noise("noise gaussian(0.1)").factor(123) == 1.0


def format_text(text: str) -> str:
    return format_source(parse(text, comments=True)[0], text)


def test_the_schedule_survives_formatting():
    text = skill(learn=f"algorithm ddpg\n            {SCHEDULED}")
    assert SCHEDULED in format_text(text) and format_text(format_text(text)) == format_text(text)


@pytest.mark.parametrize("line, code", [
    ("noise gaussian(0.1) scale 0", "E023"), ("noise gaussian(0.1) scale -2", "E023"),
    ("noise gaussian(0.1) decay to -0.1 over 10 steps", "E023"),
    ("noise gaussian(0.1) decay to 0.1 over 1.5 steps", "E023"),
    ("noise gaussian(0.1) decay to 0.1 over 0 steps", "E023"),
    ("noise gaussian(0.1) scale 1 mm", "E030"), ("noise gaussian(0.1) decay to 0.1 over 2 s steps", "E030"),
    ("noise ornstein_uhlenbeck(theta = 0.15, theta = 0.3, sigma = 0.2)", "E010"),
    ("noise ornstein_uhlenbeck(theta = 0.15, mu = 0.3, sigma = 0.2)", "E032"),
])
def test_a_schedule_out_of_range_is_an_error_at_its_value(line, code):
    assert codes(skill(learn=f"algorithm td3\n            {line}")) == [code]


@pytest.mark.parametrize("algorithm", ["ppo", "a2c", "recurrent_ppo"])
def test_noise_on_an_on_policy_algorithm_is_refused(algorithm):
    text = skill(learn=f"algorithm {algorithm}\n            noise gaussian(0.1)")
    [diagnostic] = check_text(text).diagnostics
    assert diagnostic.code == "E041"
    assert text.splitlines()[diagnostic.span.line - 1][diagnostic.span.column - 1:].startswith("noise gaussian")
    assert f"`{algorithm}` explores with its own policy's spread" in diagnostic.message


def test_every_environments_copy_of_the_noise_follows_the_schedule():
    from stable_baselines3.common.noise import NormalActionNoise, VectorizedActionNoise

    from amp_dsl.rl.noise import ScheduledNoise, advance

    schedule = learned_noise("noise gaussian(1.0) scale 0.5 decay to 0.2 over 100 steps")
    vectorized = VectorizedActionNoise(ScheduledNoise(NormalActionNoise(np.zeros(2), np.ones(2)), schedule), 3)
    assert np.std(np.concatenate([vectorized() for _ in range(2000)])) == pytest.approx(0.5, rel=0.05)
    advance(vectorized, 50)
    assert [n.factor for n in vectorized.noises] == pytest.approx([0.5 * 0.6] * 3)
    advance(vectorized, 400)
    samples = np.concatenate([vectorized() for _ in range(2000)])
    assert np.std(samples) == pytest.approx(0.1, rel=0.05)
    assert copy.deepcopy(vectorized.noises[0]).factor == pytest.approx(0.1)


def test_training_an_on_policy_algorithm_over_a_noise_is_a_usage_error(tmp_path, capsys):
    skill_file = tmp_path / "noisy.mpnet"
    skill_file.write_text(skill(learn="algorithm td3\n            noise gaussian(0.1) scale 0.5"))
    assert run(["train", str(skill_file), "--algo", "ppo", "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "`noise`" in err and "--algo td3" in err
    assert not list(tmp_path.glob("**/*.safetensors"))


def test_training_moves_the_noise_along_its_schedule(tmp_path):
    from stable_baselines3 import TD3

    from amp_dsl.rl.train import train

    skill_file = tmp_path / "noisy.mpnet"
    schedule = "noise gaussian(0.1) scale 0.5 decay to 0.1 over 30 steps"
    skill_file.write_text(skill(learn=f"algorithm td3\n            {schedule}"))
    result = train(skill_file, episodes=3, out=tmp_path)
    assert result.env_steps == 60   # 2 s at 10 Hz per episode
    noise = TD3.load(tmp_path / "s.p.training" / "checkpoint.zip", device="cpu").action_noise
    assert noise.factor == pytest.approx(0.05)   # past the 30 steps of decay: 0.5 x 0.1


def test_an_ornstein_uhlenbeck_noise_steps_once_per_decision():
    """theta and sigma per decision: lag-one correlation 1 - theta, spread sigma / sqrt(theta (2 - theta))."""
    from amp_dsl.rl.train import _arguments

    checked = check_text(skill(learn="algorithm ddpg\n            noise ornstein_uhlenbeck(theta = 0.15, sigma = 0.2)"))
    noise = _arguments(checked.model.states["p"], "ddpg", 1)["action_noise"]
    np.random.seed(3)
    x = np.array([noise()[0] for _ in range(20000)])
    assert np.corrcoef(x[:-1], x[1:])[0, 1] == pytest.approx(0.85, abs=0.02)
    assert x[100:].std() == pytest.approx(0.2 / np.sqrt(0.15 * 1.85), rel=0.08)
