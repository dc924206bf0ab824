"""Contact points do not outlive the contact: a chamfer the peg has left no longer holds it.

Bullet keeps a contact point, with its first normal, until the bodies have
moved its contact breaking threshold apart (20 mm by default; here
`sim.physics.CONTACT_BREAKING_M`). At the default
threshold a peg pushed into a 0.3 mm clearance hole with a 0.3 mm chamfer
hung on 45 deg normals below the chamfer: aligned, or off by up to
0.15 mm, it was "caught on the rim"; and the soft spiral's peg kept a
chamfer contact 0.6 mm behind it that took a sideways push and let it go at
once (`sim.physics`, `benchmarks/release_jump.py`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from amp_dsl.pipeline import check_file, check_text
from amp_dsl.runtime.policy import choose_policies
from amp_dsl.runtime.session import run_episodes

SKILLS = Path(__file__).parent / "sim_skills"


@pytest.mark.parametrize("offset, outcome", [("0 mm", "success"), ("0.15 mm", "success"), ("1 mm", "failure")])
def test_a_chamfered_tight_hole_takes_a_peg_within_its_chamfer_and_catches_one_beyond(offset, outcome):
    model = check_file(SKILLS / "push_chamfered.mpnet", {"offset": offset}).model
    result = run_episodes(model, 1, 0, policy="zero").episodes[0]
    assert result.outcome == outcome, result.reason
    if outcome == "failure":
        assert result.reason == "caught on the rim"


class Replay:
    """The actions of one episode of a learned extraction policy (the slot at 10 deg): ten steps at the
    x bound, weaving in y, that slide the object 10 cm out along the slot."""

    ACTIONS = [[1.0, -0.322], [1.0, 0.078], [1.0, 0.213], [1.0, 0.371], [1.0, -0.65], [1.0, 0.625],
               [1.0, -0.728], [1.0, 0.674], [1.0, -0.797], [1.0, 0.509], [1.0, -0.435]]

    def reset(self) -> None:
        self.next = 0

    def act(self, observation, rng):
        action = np.array(self.ACTIONS[min(self.next, len(self.ACTIONS) - 1)])
        self.next += 1
        return action


def test_an_episode_does_not_inherit_the_last_ones_contact_points():
    """The extracted object, put back 10 cm along the normal of the slot's end wall, kept a contact point
    at -100 mm: the next episode ended at its first tick on a 10 kN force."""
    skill = Path(__file__).parents[1] / "skills" / "slot_extraction_td3.mpnet"
    text = skill.read_text().replace("fixture.c ~ uniform(0 deg, 180 deg)", "fixture.c ~ uniform(10 deg, 10 deg)")
    model = check_text(text, str(skill)).model
    episodes = run_episodes(model, 3, 100_000, policy=choose_policies(model, "zero") | {"extract": Replay()}).episodes
    assert [e.outcome for e in episodes] == ["success"] * 3, [e.reason for e in episodes]
    assert max(e.peak_force_n for e in episodes) < 60.0
