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

from amp_dsl.pipeline import check_file
from amp_dsl.runtime.episode import Episode
from amp_dsl.runtime.policy import choose_policies
from amp_dsl.runtime.program import compile_skill
from amp_dsl.runtime.session import open_world, run_episodes
from amp_dsl.transforms import Pose

SKILLS = Path(__file__).parent / "sim_skills"


@pytest.mark.parametrize("offset, outcome", [("0 mm", "success"), ("0.15 mm", "success"), ("1 mm", "failure")])
def test_a_chamfered_tight_hole_takes_a_peg_within_its_chamfer_and_catches_one_beyond(offset, outcome):
    model = check_file(SKILLS / "push_chamfered.mpnet", {"offset": offset}).model
    result = run_episodes(model, 1, 0, policy="zero").episodes[0]
    assert result.outcome == outcome, result.reason
    if outcome == "failure":
        assert result.reason == "caught on the rim"


def test_an_episode_does_not_inherit_the_last_ones_contact_points():
    """A part that touched the fixture's outer wall and is put back into the slot, 60 mm along that wall's
    normal, kept its points at -60 mm: the next episode ended within five ticks on a 10 kN force."""
    model = check_file(SKILLS / "extract_along_slot.mpnet").model   # the slot at 10 deg
    world = open_world(model)
    try:
        episode = Episode(compile_skill(model), world, choose_policies(model, "zero"))
        episode.reset(0)
        part, client = world.part.body, world.physics.client
        seated, turn = client.getBasePositionAndOrientation(part)
        normal = np.array([-np.sin(np.radians(10.0)), np.cos(np.radians(10.0)), 0.0])  # the wall's, outwards
        beside = Pose(np.array(seated) + 0.0599 * normal, np.reshape(client.getMatrixFromQuaternion(turn), (3, 3)))
        world.physics.move(part, beside)      # 0.1 mm into the fixture's outer wall
        client.performCollisionDetection()

        def deepest():  # the least contact distance of the part's points (m)
            return min(point[8] for point in world.physics.contacts(part))

        assert deepest() == pytest.approx(-1e-4, abs=1e-5)
        episode.reset(0)                      # seated again: moved back along the normal
        assert deepest() > -1e-3
        episode.advance(max_ticks=5)
        assert episode.outcome is None and episode.contacts.peak < 1.0, episode.reason
    finally:
        world.close()
