"""The built-in worlds' collision geometry: every shape asked for is held, dimensions measured with rays,
and held parts pushed aligned, offset in every direction and turned."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from amp_dsl.lang.worlds import WORLDS
from amp_dsl.pipeline import check_file
from amp_dsl.runtime.session import run_episodes
from amp_dsl.sim.physics import Physics
from amp_dsl.sim.scenes import SCENES
from amp_dsl.transforms import Pose

SKILLS = Path(__file__).parent / "sim_skills"
MM = 1e-3


def build(name: str, **params):
    """A world with its defaults, some overridden (SI values)."""
    return SCENES[name](dict({k: p.default for k, p in WORLDS[name].params.items()}, **params))


def ray(world, start, end):
    """Where the segment from `start` to `end` (m, world) first meets collision geometry, or None.
    Rays are measured head-on to the faces they meet: PyBullet misplaces oblique hits on boxes."""
    hit = world.physics.client.rayTest(list(map(float, start)), list(map(float, end)))[0]
    return None if hit[0] < 0 else np.array(hit[3])


def clear_part(world) -> None:
    """Move the held part out of the way of the rays (nothing steps, so the grasp does not pull it back)."""
    world.physics.client.resetBasePositionAndOrientation(world.part.body, [0, 0, 3], [0, 0, 0, 1])


# ---- every shape asked for exists --------------------------------------------------------------

@pytest.mark.parametrize("name, params", [(name, {}) for name in sorted(WORLDS)]
                         + [("gear_shaft", {"key": False}), ("gear_shaft", {"clearance": 2 * MM})])
def test_every_collision_shape_a_world_asks_for_is_held(name, params):
    world = build(name, **params)
    try:
        census = world.shape_census()
    finally:
        world.close()
    assert census and all(asked == held for asked, held in census.values()), census


def test_a_rigid_body_of_boxes_holds_every_box():
    physics = Physics()
    try:
        boxes = [([0.001, 0.001, 0.001], Pose([0.003 * i, 0.0, 0.0], np.eye(3))) for i in range(60)]
        body = physics.rigid_boxes(boxes, Pose([0.0, 0.0, 1.0], np.eye(3)), 0.1, (1e-5, 1e-5, 1e-5))
        assert physics.census()[body] == (60, 60)
        where = [child[5] for child in physics.client.getCollisionShapeData(body, -1)]
        assert np.allclose(where, [box.p for _, box in boxes], atol=1e-12)   # each where it was asked for
    finally:
        physics.close()


def test_the_gear_is_one_body_of_all_its_boxes():
    for key, boxes in ((True, 44), (False, 48)):
        world = build("gear_shaft", key=key)
        try:
            assert world.shape_census()["part"] == (boxes, boxes)
            assert world.physics.client.getNumJoints(world.part.body) == 0
        finally:
            world.close()


# ---- dimensions as docs/worlds.md gives them ----------------------------------------------------------

@pytest.mark.parametrize("clearance_mm", [0.1, 2.0])
def test_the_gear_bore_leaves_the_clearance_and_the_keyway_the_key_play(clearance_mm):
    world = build("gear_shaft", clearance=clearance_mm * MM)
    try:
        centre = np.array([0.0, 0.0, 1.0])
        world.physics.client.resetBasePositionAndOrientation(world.part.body, list(centre), [0, 0, 0, 1])
        radii = []
        for i in range(48):
            angle = 2 * math.pi * i / 48
            direction = np.array([math.cos(angle), math.sin(angle), 0.0])
            point = ray(world, centre, centre + 0.03 * direction)
            if abs(math.remainder(angle, 2 * math.pi)) > math.radians(25):   # outside the keyway's sector
                radii.append(np.linalg.norm(point - centre))
        assert len(radii) == 41
        assert np.allclose(radii, 8 * MM + clearance_mm * MM / 2, atol=1e-6)
        in_keyway = centre + [9.0 * MM, 0.0, 0.0]
        walls = [ray(world, in_keyway, in_keyway + [0.0, s * 0.01, 0.0])[1] - centre[1] for s in (1, -1)]
        assert np.allclose(walls, [2.275 * MM, -2.275 * MM], atol=1e-6)    # the key is 4 mm wide
        floor = ray(world, centre, centre + [0.03, 0.0, 0.0])[0] - centre[0]
        assert abs(floor - 10.5 * MM) < 1e-6                               # the key's tip is at 10 mm
    finally:
        world.close()


def test_the_shaft_and_its_key():
    world = build("gear_shaft")
    try:
        clear_part(world)
        base = world.objects["gear_base"]
        top = base.site("shaft", base.nominal).p
        assert abs(top[2] - (0.20 + 0.010 + 0.025)) < 1e-9                  # on a 10 mm base, 25 mm tall
        mid = top - [0.0, 0.0, 0.010]
        for angle in np.radians([45.0, 90.0, 180.0, 270.0]):
            direction = np.array([math.cos(angle), math.sin(angle), 0.0])
            point = ray(world, mid + 0.02 * direction, mid)
            assert abs(np.linalg.norm(point - mid) - 8 * MM) < 5e-6
        key_side = ray(world, mid + [9 * MM, 6 * MM, 0.0], mid + [9 * MM, 0.0, 0.0])
        key_tip = ray(world, mid + [0.02, 0.0, 0.0], mid)
        assert abs(key_side[1] - mid[1] - 2 * MM) < 1e-6 and abs(key_tip[0] - mid[0] - 10 * MM) < 1e-6
    finally:
        world.close()


def test_the_slot_is_0_15_mm_wider_than_the_object():
    world = build("slot_extraction")
    try:
        c = world.physics.client
        lo, hi = c.getAABB(world.part.body)
        assert np.allclose(np.subtract(hi, lo), [0.1, 0.02, 0.04], atol=1e-6)  # the object at its nominal size
        clear_part(world)
        fixture = world.objects["fixture"]
        floor = fixture.site("slot", fixture.nominal).p
        corners = np.array([c.getAABB(body) for body, _ in fixture.bodies])
        assert np.allclose(corners[:, 1].max(axis=0) - corners[:, 0].min(axis=0), [0.1, 0.1, 0.03], atol=1e-6)
        inside = floor + [0.0, 0.0, 5 * MM]
        width = ray(world, inside, inside + [0, 0.05, 0])[1] - ray(world, inside, inside - [0, 0.05, 0])[1]
        assert abs(width - 20.15 * MM) < 1e-6
        rail_top = ray(world, floor + [0, 0.03, 0.05], floor + [0, 0.03, -0.05])[2]
        assert abs(rail_top - floor[2] - 10 * MM) < 1e-6                   # the slot is 10 mm deep
        assert abs(floor[2] - (0.20 + 0.02)) < 1e-9                         # ... centred in the 30 mm fixture
    finally:
        world.close()


@pytest.mark.parametrize("name, site, half_x_mm, half_y_mm", [
    ("peg_in_hole", ("block", "hole"), 10.15, 10.15),   # 20 mm peg, 0.3 mm clearance (total)
    ("han_modular", ("frame", "slot"), 17.15, 8.15),    # 34 x 16 mm module, 0.3 mm clearance (total)
])
def test_the_hole_leaves_the_clearance(name, site, half_x_mm, half_y_mm):
    world = build(name)
    try:
        clear_part(world)
        obj, where = site
        inside = world.objects[obj].site(where, world.objects[obj].nominal).p - [0.0, 0.0, 7 * MM]
        found = [ray(world, inside, inside + 0.05 * np.array(d))[i] - inside[i]
                 for d, i in (([1, 0, 0], 0), ([-1, 0, 0], 0), ([0, 1, 0], 1), ([0, -1, 0], 1))]
        assert np.allclose(found, np.array([half_x_mm, -half_x_mm, half_y_mm, -half_y_mm]) * MM, atol=1e-6)
    finally:
        world.close()


# ---- pushing the held part ---------------------------------------------------------------------------

def push(skill: str, **params):
    """One episode of a push skill under the zero policy, with its trace."""
    result = check_file(SKILLS / f"{skill}.mpnet", params)
    assert result.model is not None, result.diagnostics
    return run_episodes(result.model, 1, 0, policy="zero", record=True).episodes[0]


def depth_below_rim(episode) -> np.ndarray:
    """How far (m) the held part's lowest face is below the target site: it starts 10 mm above."""
    z = episode.trace.column("tcp_z")
    return (z[0] - 0.010) - z


OFFSETS = {"+x": {"dx": "{} mm"}, "-x": {"dx": "-{} mm"}, "+y": {"dy": "{} mm"}, "-y": {"dy": "-{} mm"}}


def offset(direction: str, mm: float) -> dict:
    return {k: v.format(mm) for k, v in OFFSETS[direction].items()}


ENTER = [("push_peg", {}), ("push_module", {}), ("push_gear", {}),
         ("push_gear", {"turn": "1.5 deg"}), ("push_gear", {"turn": "-1.5 deg"})]
CATCH = ([("push_peg", offset(d, 1)) for d in OFFSETS]
         + [("push_module", offset(d, 1.5)) for d in OFFSETS]       # beyond its 1 mm chamfer
         + [("push_gear", offset(d, 1)) for d in OFFSETS]
         + [("push_gear", {"turn": t}) for t in ("2.5 deg", "-2.5 deg", "6 deg", "-6 deg")])


@pytest.mark.parametrize("skill, params", ENTER, ids=lambda v: str(v))
def test_a_part_within_its_tolerance_enters_untouched(skill, params):
    episode = push(skill, **params)
    assert episode.outcome == "success", episode.reason
    assert depth_below_rim(episode)[-1] > 0.005 - 1e-4
    assert episode.peak_force_n < 2.0


@pytest.mark.parametrize("skill, params", CATCH, ids=lambda v: str(v))
def test_an_offset_or_turned_part_catches_on_the_rim(skill, params):
    episode = push(skill, **params)
    assert (episode.outcome, episode.reason) == ("failure", "caught on the rim")
    assert (episode.trace.column("force_z")[-50:] > 12.0).all()      # the stop held for its 50 ms
    assert depth_below_rim(episode).max() < 1e-4                       # it never got past the rim


def test_a_press_on_the_table_reads_the_contact_force():
    episode = push("push_table")
    assert episode.outcome == "success", episode.reason
    force, truth = (episode.trace.column(c)[-50:] for c in ("force_z", "contact_force_n"))
    assert (force > 12.0).all() and np.abs(force - truth).max() < 1.0
    assert abs(depth_below_rim(episode)[-1]) < 1e-4                     # resting on the table top


@pytest.mark.parametrize("friction", [0.3, 0.8])
def test_a_part_slid_on_the_table_drags_with_the_worlds_friction_coefficient(friction, tmp_path):
    """Bullet multiplies the two bodies' coefficients: the world's `friction` is the contact's, not its square."""
    skill = tmp_path / "slide.mpnet"
    skill.write_text((SKILLS / "slide_friction.mpnet").read_text().replace("friction = 0.3", f"friction = {friction}"))
    (episode,) = run_episodes(check_file(skill).model, 1, 0, policy="zero", record=True).episodes
    assert episode.outcome == "success", episode.reason
    t = episode.trace
    sliding = np.flatnonzero(t.column("state") == "slide")[500:]  # after the first 0.5 s of the slide
    drag, press = (np.abs(t.column(c)[sliding]).mean() for c in ("force_x", "force_z"))
    assert abs(press - 8.0) < 0.3
    assert drag / press == pytest.approx(friction, rel=0.05)


@pytest.mark.parametrize("skill, friction", [("slide_friction", 0.3), ("slide_gear", 0.5)])
def test_the_drag_a_sliding_part_reads_opposes_its_motion(skill, friction):
    """Bullet's friction acts on the first body of a contact's manifold, and PyBullet turns only the normal
    towards the part: the gear (a body of many boxes, first in its pairs) read its drag along its motion,
    +4.0 N at +10 mm/s on the table, and a force axis at 0 N followed it round the shaft."""
    (episode,) = run_episodes(check_file(SKILLS / f"{skill}.mpnet").model, 1, 0, policy="zero", record=True).episodes
    assert episode.outcome == "success", episode.reason
    t = episode.trace
    sliding = np.flatnonzero(t.column("state") == "slide")[500:]
    assert np.diff(t.column("tcp_x")[sliding]).mean() > 0.0
    drag, press = t.column("force_x")[sliding].mean(), t.column("force_z")[sliding].mean()
    assert drag / press == pytest.approx(-friction, rel=0.05)


def test_a_seated_gear_pressed_with_its_sideways_axes_free_stays_where_it_is():
    """With its drag read backwards the seated gear orbited the shaft at about 0.2 mm/s under `x, y: force
    0 N`, 1.8 N sideways."""
    (episode,) = run_episodes(check_file(SKILLS / "gear_seated_free.mpnet").model, 1, 0, policy="zero",
                              record=True).episodes
    assert episode.outcome == "success", episode.reason
    t = episode.trace
    rows = np.flatnonzero(t.column("state") == "hold")[200:]
    x, y = t.column("tcp_x")[rows], t.column("tcp_y")[rows]
    assert np.hypot(x - x[0], y - y[0]).max() < 5e-6
    assert np.abs(np.hypot(t.column("force_x")[rows], t.column("force_y")[rows])).mean() < 0.1


@pytest.mark.parametrize("speed", ["20 mm/s", "-20 mm/s"])
def test_the_seated_object_slides_out_along_the_slot(speed):
    episode = push("slide_slot", vx=speed)
    assert episode.outcome == "success", episode.reason
    t = episode.trace
    moved = [t.column(c)[-1] - t.column(c)[0] for c in ("tcp_x", "tcp_y")]
    assert abs(moved[0]) > 0.0199 and abs(moved[1]) < 1e-5
    assert episode.peak_force_n < 3.0


@pytest.mark.parametrize("speed", ["5 mm/s", "-5 mm/s"])
def test_the_slot_walls_hold_the_object_sideways(speed):
    episode = push("slide_slot", vy=speed)
    assert (episode.outcome, episode.reason) == ("failure", "held by the walls")
    t = episode.trace
    assert (np.abs(t.column("force_y")[-50:]) > 12.0).all()
    # 0.075 mm of play on either side, and the contact's give under 12 N
    assert np.abs(t.column("tcp_y") - t.column("tcp_y")[0]).max() < 0.13 * MM


@pytest.mark.parametrize("turn_deg", [0, 89, 91, 178, -135])
def test_the_seated_object_is_grasped_with_the_wrist_mid_range(turn_deg):
    """A box is the same object turned by 180 deg about the vertical; the gripper takes it the way
    that keeps the start's yaw within 90 deg of the world's x (at 175 deg the last joint started at
    its limit)."""
    world = build("slot_extraction")
    try:
        fixture = world.objects["fixture"]
        turned = Pose(fixture.nominal.p, fixture.nominal.r @ np.array(
            [[math.cos(math.radians(turn_deg)), -math.sin(math.radians(turn_deg)), 0],
             [math.sin(math.radians(turn_deg)), math.cos(math.radians(turn_deg)), 0], [0, 0, 1]]))
        start = world.nominal_start({"fixture": turned})
        yaw = math.degrees(math.atan2(start.r[1, 0], start.r[0, 0]))
        slot = fixture.site("slot", turned)
        assert abs(yaw) <= 90.0 + 1e-6
        assert min(abs((yaw - turn_deg + 180) % 360 - 180), abs((yaw - turn_deg) % 360 - 180)) < 1e-6
        assert np.allclose(start.p, slot.p) and np.allclose(start.r[:, 2], [0, 0, -1])   # seated, tool down
    finally:
        world.close()


def test_the_object_slides_out_of_a_slot_turned_by_180_deg():
    skill = Path(__file__).parents[1] / "skills" / "slot_extraction_guided.mpnet"
    text = skill.read_text().replace("fixture.c ~ uniform(0 deg, 180 deg)", "fixture.c ~ uniform(180 deg, 180 deg)")
    from amp_dsl.pipeline import check_text

    episode = run_episodes(check_text(text, str(skill)).model, 1, 0, policy="zero").episodes[0]
    assert episode.outcome == "success", episode.reason
    assert episode.peak_force_n < 5.0
