"""The robot in its worlds: tracking, force regulation, contact truth, tick timing, limits, determinism."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from amp_dsl.pipeline import check_file
from amp_dsl.runtime import kernels
from amp_dsl.runtime.episode import Episode, Event
from amp_dsl.runtime.policy import choose_policies
from amp_dsl.runtime.program import compile_skill
from amp_dsl.runtime.session import open_world, run_episodes

SKILLS = Path(__file__).parent / "sim_skills"
TABLE_TOP = 0.20


def episode(name: str, seed: int = 0, **params):
    model = check_file(SKILLS / f"{name}.mpnet", {k: v for k, v in params.items()}).model
    summary = run_episodes(model, 1, seed, policy="zero", record=True)
    return summary.episodes[0]


def segment(result, state: str, last_s: float = None):
    states = result.trace.column("state")
    rows = np.flatnonzero(states == state)
    if last_s is not None:
        rows = rows[-int(round(last_s * 1000)):]
    return rows


def test_windows_take_a_primitives_first_tick_as_their_first_sample_however_it_was_entered():
    result = episode("window_starts")
    assert result.outcome == "success", result.reason
    states = list(result.trace.column("state"))
    ticks = {state: states.count(state) for state in ("s1", "s2", "s3", "s4", "s5", "s6", "s7")}
    # holds_for over 10 ms: true on the 10th sample (tick 9) in the start primitive and in an entered one;
    # min_over / max_over see time = 0 and never fire (the timeout does, on tick 20); change over 10 ms
    # first reaches 10 ms on tick 10; the mean of 0, 1, ... ms reaches 49.9 ms on tick 100
    assert ticks == {"s1": 9, "s2": 9, "s3": 20, "s4": 10, "s5": 100, "s6": 20, "s7": 5}


def test_velocity_and_force_axes_in_a_frame_that_moves_with_the_tool_move_as_commanded():
    from amp_dsl.transforms import from_abc, rotvec

    result = episode("moving_tool_frame")
    assert result.outcome == "success", result.reason
    t = result.trace
    position = np.stack([t.column(c) for c in ("tcp_x", "tcp_y", "tcp_z")], axis=1)
    turns = [from_abc(*row) for row in np.stack([t.column(c) for c in ("tcp_a", "tcp_b", "tcp_c")], axis=1)]

    def rates(state):
        rows = segment(result, state)[200:]  # after the start transient
        speed = np.linalg.norm(np.diff(position[rows], axis=0), axis=1) / 1e-3
        turn = [np.linalg.norm(rotvec(turns[k + 1] @ turns[k].T)) / 1e-3 for k in rows[:-1]]
        return speed, np.degrees(turn)

    speed, turn = rates("glide")  # 10 mm/s along the tool's x (it ran away before: 250 mm/s in 0.4 s)
    assert abs(speed.mean() - 0.010) < 0.0005 and turn.max() < 0.1
    speed, turn = rates("spin")  # 30 deg/s about the tool's z, pivoting about the TCP
    assert abs(turn.mean() - 30.0) < 0.6 and speed.max() < 0.0005
    speed, turn = rates("lift")  # a force axis in free space: at most its bound (10 mm/s)
    assert 0.005 < speed.mean() and speed.max() < 0.011 and turn.max() < 0.1


def test_two_angles_turned_together_pivot_about_the_tcp_and_leave_the_third_angle():
    result = episode("turn_two_axes")
    assert result.outcome == "success", result.reason
    t = result.trace
    position = np.stack([t.column(c) for c in ("tcp_x", "tcp_y", "tcp_z")], axis=1)
    start = segment(result, "turn")[0]
    for state, final in (("turn", (0.0, -15.0, 20.0)), ("back", (0.0, 0.0, 0.0))):
        rows = segment(result, state)
        # before the angles' rates were taken for the angular velocity: 1.4 mm and 0.55 deg
        assert np.linalg.norm(position[rows] - position[start], axis=1).max() < 0.0003
        assert np.degrees(np.abs(t.column("task_a")[rows])).max() < 0.1
        angles = [np.degrees(t.column(c)[rows[-1]]) for c in ("task_a", "task_b", "task_c")]
        assert np.allclose(angles, final, atol=0.01)


def test_a_torque_about_an_angles_axis_does_the_work_of_the_turn_that_angle_makes():
    """`kernels.angle_torques` is the transpose of the map from the angles' rates to the angular velocity:
    tau_angles . rates = tau . omega at any angles."""
    rng = np.random.default_rng(5)
    for _ in range(20):
        angles = np.concatenate((np.zeros(3), rng.uniform(-np.pi, np.pi, 3)))
        angles[4] = rng.uniform(-1.4, 1.4)
        torque = np.concatenate((np.zeros(3), rng.normal(size=3)))
        rates = np.concatenate((np.zeros(3), rng.normal(size=3)))
        about_angles = np.zeros(6)
        kernels.angle_torques(torque, angles, about_angles)
        omega, unused = rates.copy(), np.zeros(6)
        kernels._angular_target(angles, omega, unused)
        assert about_angles[3:] @ rates[3:] == pytest.approx(torque[3:] @ omega[3:], abs=1e-12)


@pytest.mark.parametrize("yaw", ["0 deg", "90 deg", "-135 deg"])
def test_a_torque_axis_turns_about_the_axis_its_torque_is_measured_about(yaw):
    """A block pressed on its rolled edge flattens under `a: force 0 Nm` however the frame is yawed. The
    torque axis read the torque about the task's x but turned the angle a, which turns about the task's y
    at c = 90 deg: there the block stayed rolled 2.4 deg against 0.15 Nm."""
    result = episode("comply_rolled", yaw=yaw)
    assert result.outcome == "success", result.reason
    t = result.trace
    rows = segment(result, "comply", last_s=0.5)
    assert np.degrees(np.abs(t.column("task_a")[rows])).max() < 0.2
    assert np.degrees(np.abs(t.column("task_b")[rows])).max() < 0.2
    assert np.abs(np.degrees(t.column("task_c")[rows]) - float(yaw.split()[0])).max() < 0.2
    torque = np.hypot(t.column("torque_a")[rows], t.column("torque_b")[rows])
    assert torque.mean() < 0.03
    assert t.column("force_z")[rows].mean() == pytest.approx(10.0, abs=0.3)


def test_torque_a_reads_the_torque_a_torque_set_point_on_a_regulates():
    """In a frame yawed 180 deg the angle a turns about the task's -x: `torque.a` read the torque about +x,
    -0.049 Nm while the axis held +0.049 Nm, and `until torque.a > 0.04 Nm` never fired."""
    result = episode("torque_read_yawed")
    assert result.outcome == "success", result.reason
    rows = segment(result, "press")
    assert len(rows) < 1500  # fired well before the 2 s timeout


def test_torque_axes_at_oblique_angles_take_over_the_push_of_the_last_tick():
    """Two torque set-points carried on with the tool pitched (b = 45 deg): the angles' axes are not at right
    angles, and starting each angle's target at its own share of the push let the torque on c fall from
    0.021 Nm to 0 within 25 ms of the switch."""
    result = episode("torque_carried_pitched")
    assert result.outcome == "success", result.reason
    t = result.trace
    before, after = segment(result, "first")[-50:], segment(result, "second")[:50]
    for column in ("torque_a", "torque_c"):
        held = t.column(column)[before].mean()
        assert held > 0.015
        assert np.abs(t.column(column)[after] - held).max() < 0.25 * held, column


def test_a_hold_after_a_turn_keeps_the_tcp_within_a_fifth_of_a_millimetre():
    result = episode("hold_after_turn")
    assert result.outcome == "success", result.reason
    t = result.trace
    position = np.stack([t.column(c) for c in ("tcp_x", "tcp_y", "tcp_z")], axis=1)
    rows = segment(result, "hold")
    # left to the impedance, stopping the 20 deg/s turn moved the TCP 1.24 mm within 50 ms
    assert np.linalg.norm(position[rows] - position[rows[0]], axis=1).max() < 2e-4
    angles = np.degrees(np.stack([t.column(c)[rows] for c in ("task_a", "task_b", "task_c")], axis=1))
    assert np.abs(angles[-1] - angles[-100]).max() < 0.01  # and the tool stopped turning


def test_position_is_held_within_a_tenth_of_a_millimetre_and_degree():
    result = episode("free_space")
    rows = segment(result, "hold", last_s=0.5)  # after settling
    t = result.trace
    target = np.array([0.600 + 0.003, -0.002, TABLE_TOP + 0.040])
    position = np.stack([t.column(c)[rows] for c in ("tcp_x", "tcp_y", "tcp_z")], axis=1)
    assert np.abs(position - target).max() < 1e-4
    a = np.abs(np.abs(t.column("tcp_a")[rows]) - np.pi)  # tool pointing down: a = 180 deg
    assert max(a.max(), np.abs(t.column("tcp_b")[rows]).max(), np.abs(t.column("tcp_c")[rows]).max()) < np.radians(0.1)


def test_velocity_is_tracked_within_five_percent():
    result = episode("free_space")
    rows = segment(result, "slide")[300:]  # the constant segment, after the start transient
    x = result.trace.column("tcp_x")[rows]
    speed = np.diff(x) / 1e-3
    assert abs(speed.mean() - 0.010) < 0.0005
    assert np.abs(speed - 0.010).max() < 0.0005


@pytest.mark.parametrize("stiffness", [None, "500 N/m"])
def test_an_oscillating_velocity_set_point_is_tracked_within_five_percent_of_its_amplitude(tmp_path, stiffness):
    """10 mm/s at 2 Hz: the set-point's acceleration is fed forward. Without it the impedance tracked the
    swing 6% large and up to 1.4 mm/s off at the default stiffness, and up to 6.3 mm/s off at 500 N/m."""
    path = tmp_path / "oscillate.mpnet"
    line = f"        stiffness x: {stiffness}\n" if stiffness else ""
    path.write_text((SKILLS / "oscillate.mpnet").read_text()
                    .replace("        timeout 2 s -> success", line + "        timeout 2 s -> success"))
    result = run_episodes(check_file(path).model, 1, 0, policy="zero", record=True).episodes[0]
    assert result.outcome == "success", result.reason
    speed = np.diff(result.trace.column("tcp_x")[segment(result, "swing")]) / 1e-3
    wanted = 0.010 * np.cos(2.0 * np.pi * np.arange(1, len(speed) + 1) * 1e-3 / 0.5)
    after = slice(500, None)  # from the second swing on
    assert np.abs(speed[after] - wanted[after]).max() < 0.0005
    assert np.abs(speed[after]).max() == pytest.approx(0.010, rel=0.03)


def test_a_blocked_velocity_axis_does_not_feed_its_set_points_swing_into_the_contact():
    """The target of a blocked velocity axis is held at its lead and does not move: its set-point's
    acceleration is not fed forward (fed forward, the push swung 2.31 N peak to peak, against 1.08 N)."""
    result = episode("blocked_swing", seed=1)
    assert result.outcome == "success", result.reason
    press = result.trace.column("contact_force_n")[segment(result, "push", last_s=1.0)]
    assert press.min() > 3.0 and np.ptp(press) < 1.4


@pytest.mark.parametrize("by_force, fastest, hardest", [(0, 0.008, 12.0), (1, 0.017, 30.0)])
def test_a_latch_that_gives_way_lets_go_of_no_more_push_than_the_wrist_read(by_force, fastest, hardest):
    """Pushing the module through its 8 N latch stores that push in the target's lead; when the latch gave way,
    0.4 mm above the seat, the whole stretch was let go: at 1 mm/s the module met the seat at 18.2 mm/s and
    41.7 N (true contact force), with a 12 N force at 21.5 mm/s and 45.4 N. A target now stores at most 2 N
    more push than the wrist reads: 6.1 mm/s and the latch's own 8 N; 14.8 mm/s and 25.0 N."""
    result = episode("snap_release", by_force=by_force)
    assert result.outcome == "success", result.reason
    rows = segment(result, "snap_force" if by_force else "snap")
    t = result.trace
    assert t.column("task_z")[rows[-1]] - t.column("task_z")[rows[0]] < -0.0009  # through the latch, seated
    assert np.abs(np.diff(t.column("task_z")[rows]) / 1e-3).max() < fastest
    assert t.column("contact_force_n")[rows].max() < hardest


@pytest.mark.xfail(strict=True, reason="the store margin cuts a velocity axis's lead back at every dip of the "
                   "reading: 21.9 N, 30.8 N before it (docs/runtime.md, 'Where the controller falls short')")
def test_a_blocked_velocity_axis_keeps_its_push_when_the_reading_dips():
    """A velocity axis blocked on the table while the tool slips back and forth along it: each slip makes the
    reading dip, and the lead cut back to the reading plus the store margin is built again only at the
    set-point's 2 mm/s. Before the store margin it pressed with 30.8 N; bounding the spring instead of the lead
    kept 29.5 N, but tutorial 2's search trained on it with seed 0 inserted 9% (77% as it is; seeds 1-2 66-79%)."""
    result = episode("press_wiggle")
    assert result.outcome == "success", result.reason
    assert result.trace.column("force_z")[segment(result, "wiggle", last_s=0.5)].mean() > 27.0


def test_a_velocity_primitive_takes_over_the_motion_it_continues_and_brakes_the_rest():
    """Chained velocity primitives: each switch used to brake the carried motion while the new target started
    from rest, so the TCP fell from 10 to 0.8 mm/s and took 20 ms to come back. A set-point that continues the
    motion now takes it over; a slower one slows the TCP to it; a reversed one stops it first."""
    result = episode("velocity_chain")
    assert result.outcome == "success", result.reason
    speed = np.diff(result.trace.column("task_x")) / 1e-3
    for state, wanted in (("p2", 0.0103), ("p3", 0.0098), ("p4", 0.0101), ("p5", 0.0099)):
        switch = segment(result, state)[:30]
        assert np.abs(speed[switch] / wanted - 1.0).max() < 0.05, state
    slower = segment(result, "slower")
    assert speed[slower].min() > 0.0045 and abs(speed[slower][100:].mean() - 0.005) < 0.0001
    back = segment(result, "back")
    x = result.trace.column("task_x")
    assert x[back].max() - x[back[0]] < 5e-5  # stopped within 0.05 mm, then back
    assert abs(speed[back][100:].mean() + 0.010) < 0.0002


def test_force_set_point_settles_and_first_contact_stays_gentle():
    result = episode("press")
    assert result.outcome == "success", result.reason
    t = result.trace
    rows = segment(result, "press", last_s=0.5)
    measured = t.column("force_z")[rows]
    truth = t.column("contact_force_n")[rows]
    assert abs(measured.mean() - 5.0) < 0.3
    assert measured.std() <= 0.5
    assert np.abs(measured - truth).max() < 0.5  # the wrist reading agrees with the contact truth
    assert result.peak_force_n < 25.0            # first contact at 10 mm/s


@pytest.mark.parametrize("offset, outcome", [("0 mm", "success"), ("1 mm", "failure")])
def test_tight_clearance_push_enters_aligned_and_catches_when_offset(offset, outcome):
    result = episode("push", offset=offset)
    assert result.outcome == outcome
    if outcome == "failure":
        assert result.reason == "caught on the rim"
        force = result.trace.column("force_z")
        assert (force[-50:] > 15.0).all()       # holds_for(force.z > 15 N, 50 ms) held for its window
    else:
        rim = TABLE_TOP + 0.030                  # the block stands 30 mm high; the hole is 20 mm deep
        assert rim - result.trace.column("tcp_z")[-1] > 0.0189  # in to `depth < 1 mm`


def test_stop_condition_fires_on_the_first_tick_it_holds_and_limits_end_the_run():
    result = episode("timing", seed=3)
    t = result.trace
    states = t.column("state")
    height = t.column("tcp_z") - TABLE_TOP
    first = int(np.argmax(height < 0.0045))
    assert states[first] == "crush" and states[first - 1] == "down"
    assert result.outcome == "failure" and result.reason.startswith("limit: force ")
    assert result.path == ["down", "crush"]


def test_same_seed_same_trace():
    model = check_file(SKILLS / "timing.mpnet").model
    traces = []
    for _ in range(2):
        world = open_world(model)
        trace = Episode(compile_skill(model), world, choose_policies(model, "zero"), record=True).run(5).trace
        traces.append(trace.rows[: trace.n].copy())
        world.close()
    assert np.array_equal(traces[0], traces[1])
    other = run_episodes(model, 1, 6, policy="zero", record=True).episodes[0].trace
    assert not np.array_equal(traces[0][:100, 1:3], other.rows[:100, 1:3])  # another seed starts elsewhere


def test_the_ticks_bound_kernels_compute_what_numbas_dispatch_does(monkeypatch):
    """The sensing and command are called through entries bound to their argument types once per
    activation (`compiled.entry`); an episode through numba's own dispatch is the same, tick for tick."""
    from amp_dsl.runtime import episode, tick

    model = check_file(SKILLS / "push_chamfered.mpnet").model
    runs = []
    for bound in (True, False):
        if not bound:
            monkeypatch.setattr(episode, "entry", lambda kernel, *example: kernel)
        world = open_world(model)
        runner = Episode(compile_skill(model), world, choose_policies(model, "zero"), record=True)
        result = runner.run(3)
        assert (runner.active.sense is tick.sense) != bound
        runs.append((result.outcome, result.reason, result.peak_force_n, result.trace.rows[: result.trace.n].copy()))
        world.close()
    assert runs[0][:3] == runs[1][:3]
    assert np.array_equal(runs[0][3], runs[1][3])


def test_an_external_caller_can_drive_the_decisions():
    """The stepping interface the learning environment uses gives the same episode as a policy."""
    model = check_file(Path(__file__).parent.parent / "skills" / "han_modular.mpnet").model
    world = open_world(model)
    try:
        episode = Episode(compile_skill(model), world, choose_policies(model, "zero"), record=True)
        internal = episode.run(2)
        inserting = int((internal.trace.column("state") == "insert").sum())
        episode.reset(2)
        decisions = 0
        while episode.advance(focus="insert") is Event.DECISION:
            assert episode.active.name == "insert"
            episode.act(np.zeros(2))
            decisions += 1
        if not episode.done:  # `insert` was left for a later primitive: run the rest as the net says
            assert episode.left.name == "insert" and episode.advance() is Event.END
        external = episode.result()
    finally:
        world.close()
    assert (external.outcome, external.ticks, external.path) == (internal.outcome, internal.ticks, internal.path)
    assert decisions == -(-inserting // 100)  # one decision every 100 ticks (10 Hz) of `insert`


def test_a_policy_that_acts_with_nan_ends_the_run_on_its_fault_at_that_decision():
    """Before, np.clip let NaN through and the run ended on `control: non-finite torques`."""
    model = check_file(Path(__file__).parent.parent / "skills" / "han_modular.mpnet").model

    class Broken:
        decisions = 0

        def reset(self):
            pass

        def act(self, observation, rng):
            self.decisions += 1
            return np.array([0.1, np.nan]) if self.decisions == 3 else np.zeros(2)

    world = open_world(model)
    try:
        episode = Episode(compile_skill(model), world, {"insert": Broken()})
        result = episode.run(0)
    finally:
        world.close()
    assert result.outcome == "failure" and result.reason == "policy: a non-finite action [0.1, nan] (in `insert`)"
    assert episode.active.name == "insert" and episode.active.tick == 200  # the third decision, not a tick later


def test_an_observation_that_is_not_finite_ends_the_run_naming_it_not_the_policy(tmp_path):
    text = (Path(__file__).parent.parent / "skills" / "han_modular.mpnet").read_text()
    assert text.count("pose.z, action.x") == 1
    (tmp_path / "han.mpnet").write_text(text.replace("pose.z, action.x", "log(pose.z / 1 m), action.x"))
    model = check_file(tmp_path / "han.mpnet").model
    world = open_world(model)
    try:
        result = Episode(compile_skill(model), world, choose_policies(model, "zero")).run(0)
    finally:
        world.close()
    # the TCP is below its start in the insert's tcp frame: the log of a negative height
    assert result.reason == "observe: `log(pose.z / 1 m)` is nan (in `insert`)"


def test_the_tcp_twist_read_from_the_link_state_equals_the_jacobian_times_joint_velocities():
    """The control loop reads the TCP twist from one link-state query; it must be J(q) dq."""
    model = check_file(SKILLS / "free_space.mpnet").model
    world = open_world(model)
    try:
        episode = Episode(compile_skill(model), world, choose_policies(model, "zero"))
        episode.reset(0)
        assert episode.advance(max_ticks=2200) is Event.TICKS and episode.active.name == "slide"  # mid-slide
        state = world.robot.state(np.zeros(3), 0.0, with_dynamics=True)
    finally:
        world.close()
    expected = state.jacobian @ state.dq
    assert abs(np.linalg.norm(expected[:3]) - 0.010) < 0.001  # moving at the set-point
    assert np.abs(state.twist - expected).max() < 1e-6


@pytest.mark.parametrize("action, shift_mm", [(1.0, 2.0), (-0.5, -1.0)])
def test_a_position_residual_on_a_velocity_axis_offsets_its_moving_target(action, shift_mm):
    model = check_file(SKILLS / "offset.mpnet").model
    world = open_world(model)
    try:
        episode = Episode(compile_skill(model), world, choose_policies(model, "zero"), record=True)
        episode.reset(0)
        focus = next(iter(choose_policies(model, "zero")))
        while episode.advance(focus=focus) is not Event.END:
            episode.act(np.array([action]))  # the same offset at every decision: it does not accumulate
        x = episode.result().trace.column("tcp_x")
    finally:
        world.close()
    assert abs((x[-1] - x[0]) * 1e3 - shift_mm) < 0.05


def test_a_part_pressed_on_the_table_stays_where_static_friction_holds_it_and_a_press_carries_on():
    """Bullet's friction without its anchors let a part pressed with 10 N creep at 0.76 mm/s under a
    sideways 0 N force axis, the table pushing it on with 0.19 N (of the 3 N static friction can give);
    with the anchors the part sticks."""
    result = episode("press_free_sideways")
    assert result.outcome == "success", result.reason
    t = result.trace
    for state in ("free", "held"):
        rows = segment(result, state, last_s=0.8)
        moved = np.hypot(*(np.array([t.column("tcp_x")[rows[-1]] - t.column("tcp_x")[rows[0]],
                                     t.column("tcp_y")[rows[-1]] - t.column("tcp_y")[rows[0]]])))
        assert moved < 5e-6, state  # 0.6 mm/s of creep moved it 0.5 mm
        sideways = np.hypot(t.column("force_x")[rows].mean(), t.column("force_y")[rows].mean())
        assert sideways < 0.05, state
        assert t.column("force_z")[rows].mean() == pytest.approx(10.0, abs=0.3)
    # the press carried on into `held` goes on pressing: its force axis starts at the stretch that pushes as
    # the arm did on the last tick (starting at the TCP, it let go: 10 N fell to 2.7 N within 6 ms)
    pressed = t.column("contact_force_n")[segment(result, "held")[:400]]
    assert pressed.min() > 9.7 and pressed.max() < 10.3


def test_a_force_axis_entered_during_an_impact_takes_over_the_arms_push_not_the_impact():
    """`press` enters its 5 N force axis when the reading passes 1 N, during the landing's impact: taking
    over that reading (4.4 N while the truth was 11.6 N) pushed the target 0.9 mm into the table and the
    peak to 21.0 N; the arm's own push at that tick is small, and the landing stays below 20 N."""
    result = episode("press")
    assert result.outcome == "success", result.reason
    assert result.trace.column("contact_force_n").max() < 20.0


def test_a_moving_frame_on_a_still_object_presses_like_a_fixed_one(tmp_path):
    """Following a `moving` frame re-aims the axes every tick without disturbing the press."""
    forces = {}
    for mode in ("fixed", "moving"):
        path = tmp_path / f"press_{mode}.mpnet"
        path.write_text((SKILLS / "press.mpnet").read_text().replace("frame top fixed", f"frame top {mode}"))
        summary = run_episodes(check_file(path).model, 1, 0, policy="zero", record=True)
        result = summary.episodes[0]
        assert result.outcome == "success", result.reason
        forces[mode] = result.trace.column("force_z")[segment(result, "press")]
    assert len(forces["fixed"]) == len(forces["moving"])
    settled = slice(500, None)  # the first contact transient differs: the moving frame refreshes every tick
    assert np.abs(forces["moving"][settled] - forces["fixed"][settled]).max() < 0.05
    assert abs(forces["moving"][-500:].mean() - 5.0) < 0.3


def test_moving_the_task_frame_keeps_the_targets_motion_and_a_new_primitive_starts_at_rest():
    from amp_dsl.runtime.control import FORCE, MOTION, HybridController, axis_speeds
    from amp_dsl.transforms import from_abc

    controller = HybridController(np.zeros(7), -np.full(7, 3.0), np.full(7, 3.0))
    modes = np.array([MOTION, MOTION, FORCE, MOTION, MOTION, MOTION])
    speeds = axis_speeds(modes, np.full(6, np.nan), 0.25)
    controller.begin(np.eye(3), np.eye(3), modes, np.full(6, 1000.0), np.zeros(6), speeds, np.zeros(6))
    controller.commanded_velocity[2] = -0.004  # a force axis under way
    turned = from_abc(0.0, 0.0, 0.3)
    controller.move_frame(turned)
    assert controller.commanded_velocity[2] == -0.004 and controller.needs_dynamics
    assert np.allclose(controller.r6[3:, 3:], turned) and np.allclose(controller.frame_rt, turned.T)
    controller.begin(np.eye(3), np.eye(3), modes, np.full(6, 1000.0), np.zeros(6), speeds, np.zeros(6))
    assert not controller.commanded_velocity.any() and not controller.brake.any()
    # begun while the TCP moves as the last primitive commanded: that motion is braked on the motion axes
    # (the smaller of the two where they agree in direction), and on the force axis where it is faster than
    # the axis's own speed (10 mm/s), which 20 mm/s is and 8 mm/s is not
    for down, braked in ((-0.02, -0.02), (-0.008, 0.0)):
        controller.commanded_velocity[:3] = (0.03, 0.01, down)
        controller.turn[:] = (0.0, 0.0, 0.3)  # and a turn about z at 0.3 rad/s that it still makes in part
        controller.begin(np.eye(3), np.eye(3), modes, np.full(6, 1000.0), np.zeros(6), speeds,
                         np.array([0.025, -0.01, down, 0.01, 0.0, 0.2]))
        assert controller.brake.tolist() == [0.025, 0.0, braked, 0.0, 0.0, 0.2]
    for commanded, measured in (((0.0, 0.0, 0.0), (0.03, 0.0, 0.0)),     # a contact pushes the TCP
                                ((0.03, 0.0, 0.0), (0.0, 0.0, 0.0)),     # a blocked axis
                                ((0.004, 0.0, 0.0), (0.004, 0.0, 0.0))):  # slow: the impedance's own stop
        controller.at_rest()
        controller.commanded_velocity[:3] = commanded
        controller.begin(np.eye(3), np.eye(3), modes, np.full(6, 1000.0), np.zeros(6), speeds,
                         np.array([*measured, 0.0, 0.0, 0.0]))
        assert not controller.brake.any(), (commanded, measured)


def test_axis_speeds_take_the_skills_speed_the_defaults_and_half_the_velocity_limit():
    from amp_dsl.runtime.control import (
        APPROACH_SPEED,
        FORCE,
        FREE_SPEED,
        MOTION,
        VELOCITY,
        axis_speeds,
    )

    modes = np.array([MOTION, FORCE, VELOCITY, MOTION, FORCE, MOTION])
    given = np.array([np.nan, np.nan, np.nan, 0.2, np.nan, np.nan])
    speeds = axis_speeds(modes, given, 0.25)
    assert speeds[0] == APPROACH_SPEED and speeds[1] == FREE_SPEED and speeds[3] == 0.2
    assert axis_speeds(modes, np.array([0.1] * 6), 0.05)[:3].tolist() == [0.025] * 3  # half the 50 mm/s limit


@pytest.mark.parametrize("frame, speed, hold", [("table", 15, "velocity 0 mm/s"), ("tcp", 15, "velocity 0 mm/s"),
                                               ("table", 50, "velocity 0 mm/s"), ("tcp", 50, "position 0 mm")])
def test_a_primitive_starts_where_the_tcp_is(tmp_path, frame, speed, hold):
    """A `velocity 0 mm/s` or position hold right after a 15 or 50 mm/s lift in another frame stays within
    0.2 mm for 0.8 s (the lift's motion braked at the stop deceleration: 0.06 mm from 50 mm/s)."""
    path = tmp_path / "hold.mpnet"
    text = (SKILLS / "hold_after_lift.mpnet").read_text()
    text = text.replace("velocity -15 mm/s", f"velocity -{speed} mm/s").replace("velocity 50 mm/s", "velocity 100 mm/s")
    ramp = speed / 1000  # s: the time the lift's target loses reaching its speed at 0.5 m/s^2
    text = text.replace("until time >= 2 s", f"until time >= {30 / speed + ramp:.3f} s")
    held = "primitive hold {\n        frame table fixed\n        x, y, z: velocity 0 mm/s"
    assert held in text
    path.write_text(text.replace(held, held.replace("table", frame).replace("velocity 0 mm/s", hold)))
    result = run_episodes(check_file(path).model, 1, 0, policy="zero", record=True).episodes[0]
    assert result.outcome == "success", result.reason
    rows = segment(result, "hold")
    assert len(rows) == 800
    position = np.stack([result.trace.column(c)[rows] for c in ("tcp_x", "tcp_y", "tcp_z")], axis=1)
    assert np.linalg.norm(position - position[0], axis=1).max() < 2e-4
    lifted = position[0, 2] - result.trace.column("tcp_z")[segment(result, "lift")[0]]
    assert abs(lifted - 0.030) < 5e-4  # the lift before it did move 30 mm


def test_a_sub_skill_used_twice_runs_each_use_with_its_own_params():
    result = episode("used_twice")
    assert result.outcome == "success" and result.path == ["slow", "slow.down", "fast", "fast.down"]
    t = result.trace
    for state, speed in (("slow.down", 0.004), ("fast.down", 0.012)):
        z = t.column("tcp_z")[segment(result, state)][100:]  # after the start transient
        measured = -np.diff(z).mean() / 1e-3
        assert abs(measured - speed) < 0.05 * speed, (state, measured)
    time = t.column("time_s")
    assert np.all(np.diff(time) > 0) and abs(time[-1] - result.duration_s) < 1e-9  # one clock across calls


def test_a_far_position_target_is_approached_below_the_velocity_limit_and_held():
    """50 mm up and 20 mm aside under `limits { velocity 50 mm/s }`: at most half the limit on the way
    (the approach speed), then held within 0.1 mm; a 10 mm/s glide after it tracks within 5%."""
    result = episode("reach")
    assert result.outcome == "success", result.reason
    t = result.trace
    position = np.stack([t.column(c) for c in ("tcp_x", "tcp_y", "tcp_z")], axis=1)
    speed = np.linalg.norm(np.diff(position, axis=0), axis=1) / 1e-3
    assert speed.max() < 0.025 * 1.1
    held = position[segment(result, "up", last_s=1.0)]
    target = np.array([0.600 + 0.020, 0.0, TABLE_TOP + 0.060])
    assert np.abs(held - target).max() < 1e-4
    glide = np.diff(t.column("tcp_x")[segment(result, "glide")][300:]) / 1e-3
    assert abs(glide.mean() - 0.010) < 0.0005


def _landing_skill(tmp_path, force: str, line: str = "", start: str = "30 mm", timeout: str = "4 s"):
    """`force_landing` at `force`, with `line` added to `land`, begun `start` above the table, `land` lasting
    `timeout`: its model."""
    path = tmp_path / "landing.mpnet"
    path.write_text((SKILLS / "force_landing.mpnet").read_text().replace("z: position 30 mm", f"z: position {start}")
                    .replace("        z: force 8 N\n", f"        z: force {force}\n{line}")
                    .replace("timeout 4 s -> success", f"timeout {timeout} -> success"))
    return check_file(path).model


def _landing(tmp_path, line: str = "", force: str = "8 N"):
    result = run_episodes(_landing_skill(tmp_path, force, line), 1, 0, policy="zero", record=True).episodes[0]
    assert result.outcome == "success", result.reason
    rows = segment(result, "land")
    return result, rows, -np.diff(result.trace.column("tcp_z")[rows]) / 1e-3


def test_a_force_axis_crosses_free_space_at_a_bounded_speed_and_lands_gently(tmp_path):
    """`z: force 8 N` from 30 mm above the table: at most the free-space speed (10 mm/s) + 10%, a first
    contact below 20 N (ground truth), settled at 8 N within 0.3 N."""
    from amp_dsl.runtime.control import FREE_SPEED

    result, rows, speed = _landing(tmp_path)
    assert speed.max() < FREE_SPEED * 1.1 and speed.max() > FREE_SPEED * 0.95
    assert result.trace.column("contact_force_n")[rows].max() < 20.0
    settled = result.trace.column("force_z")[rows][-500:]
    assert abs(settled.mean() - 8.0) < 0.3 and settled.std() < 0.5


def test_a_speed_line_bounds_a_force_axis_in_free_space(tmp_path):
    _, _, speed = _landing(tmp_path, "        speed z: 5 mm/s\n")
    assert 0.0045 < speed.max() < 0.0055


def test_a_small_force_set_point_seeks_the_surface_at_the_free_space_speed(tmp_path):
    """`z: force 2 N`, which the admittance alone takes across at 2 N / (K T_f) = 8 mm/s: the seek takes
    it at the free-space speed, lands below 20 N and settles at 2 N within 0.1 N."""
    from amp_dsl.runtime.control import FREE_SPEED

    result, rows, speed = _landing(tmp_path, force="2 N")
    assert FREE_SPEED * 0.95 < speed.max() < FREE_SPEED * 1.1
    assert result.trace.column("contact_force_n")[rows].max() < 20.0
    settled = result.trace.column("force_z")[rows][-500:]
    assert abs(settled.mean() - 2.0) < 0.1 and settled.std() < 0.1


@pytest.mark.xfail(strict=True, reason="a known shortcoming (docs/runtime.md, 'Presses that ring'): the held part's "
                          "friction anchors keep some landings ringing; this test is to pass once they do not")
def test_a_light_press_settles_on_every_landing(tmp_path):
    """`z: force 2 N` from 30 mm above the table, seeds 0-3: the true force's standard deviation from a second
    after the touch below 0.1 N (today 0.019, 0.591, 0.018 and 0.514 N; the filtered reading the other tests
    judge varies far less)."""
    for seed, settled in _settled_landings(tmp_path, "2 N", after_s=1.0):
        assert len(settled) > 1000 and settled.std() < 0.1, (seed, settled.std())


@pytest.mark.parametrize("force", ["2 N", "8 N"])
def test_a_soft_force_axis_settles_on_the_table(tmp_path, force):
    """`stiffness z: 1000 N/m` landing from the nominal start, seeds 0-3: the true force's standard deviation
    from two seconds after the touch below 0.1 N, at the set-point. With an admittance of 1 / (K T_f), which
    grew as the stiffness fell, the wrist's reading reached the torques through the damping with 2.4 times
    the gain it has at 5000 N/m, and every landing rang at 250 Hz (0.77-0.79 N at 2 N)."""
    for seed, settled in _settled_landings(tmp_path, force, "        stiffness z: 1000 N/m\n", "10 mm", 2.0):
        assert len(settled) > 1000 and settled.std() < 0.1, (seed, settled.std())
        assert abs(settled.mean() - float(force.split()[0])) < 0.1, (seed, settled.mean())


def _settled_landings(tmp_path, force: str, line: str = "", start: str = "30 mm", after_s: float = 1.0):
    """`_landing_skill` lasting 7 s, seeds 0-3: each seed and the true contact force from `after_s` after the
    touch."""
    model = _landing_skill(tmp_path, force, line, start, "7 s")
    for result in run_episodes(model, 4, 0, policy="zero", record=True).episodes:
        truth = result.trace.column("contact_force_n")[segment(result, "land")]
        yield result.seed, truth[int(np.argmax(truth > 0.5)) + int(round(after_s * 1000)):]


def test_a_force_axis_begun_during_a_fast_move_brakes_it_and_keeps_its_free_space_speed():
    """`z: force 8 N` begun while a position move rises at 50 mm/s: the force axis's target used to stop at
    once, so the stretch the rise built up threw the TCP back down at 17.1 mm/s (0.45 mm above the switch);
    now the rise is braked as a position axis's is, and the descent keeps within the 10 mm/s bound."""
    from amp_dsl.runtime.control import FREE_SPEED

    result = episode("force_after_rise")
    assert result.outcome == "success", result.reason
    t = result.trace
    up, land = segment(result, "up"), segment(result, "land")
    z = t.column("task_z")
    assert np.diff(z[up]).max() / 1e-3 > 0.045  # the rise was fast
    touch = land[int(np.argmax(t.column("contact_force_n")[land] > 0.5))]
    descent = np.diff(z[land[0]:touch]) / 1e-3
    assert -descent.min() < FREE_SPEED * 1.1
    assert z[land[0]:touch].max() - z[land[0]] < 1e-4


def test_the_seek_acts_in_free_space_only():
    """`kernels._seek`: the whole gap to the free-space speed once the axis has read no contact for
    SEEK_AFTER_S, nothing before, nothing at once when it reads one (so that in contact the admittance
    alone sets the force loop's gain), and nothing for a set-point the admittance takes across alone, or
    for a zero one."""
    g, largest, top, dt = 1.0 / (5000.0 * 0.05), 1.0 / (5000.0 * 0.025), 0.01, 0.001
    gap = top - 2.0 * g  # 2 N: 10 mm/s wanted, 8 mm/s from the admittance
    free = np.zeros(6)

    def seek(f_d, f_meas, ticks=1):
        return [kernels._seek(f_d, f_meas, top, g, largest, free, 0, dt) for _ in range(ticks)][-1]

    assert seek(2.0, 0.0, 29) == 0.0 and seek(2.0, 0.0) == pytest.approx(gap)  # 30 ms without contact
    assert seek(2.0, -3.0) == pytest.approx(gap)  # pulled away: still free space
    assert seek(2.0, 0.25) == 0.0 and free[0] == 0.0  # a contact: at once
    assert seek(2.0, 0.19, 29) == 0.0 and seek(2.0, 0.19) == pytest.approx(gap)  # below 10% of the set-point
    for f_d, expected in ((-2.0, -gap), (8.0, 0.0), (0.0, 0.0), (0.1, 0.1 * (largest - g))):
        free[0] = 0.0  # 30 ms of free space from the start
        assert seek(f_d, 0.0, 30) == pytest.approx(expected), f_d


def test_a_light_press_in_contact_is_held_by_the_admittance_alone():
    """0.7 N on the table, below the 2.5 N from which the admittance alone crosses free space at 10 mm/s:
    the seek stays out of the contact, so the press holds at the sensor's noise and never lifts off (a
    seek fading with the force error made it chatter, pressing 7% too hard)."""
    result = episode("light_press")
    assert result.outcome == "success", result.reason
    rows = segment(result, "press", last_s=2.0)
    reading = result.trace.column("force_z")[rows]
    assert abs(reading.mean() - 0.7) < 0.005 and reading.std() < 0.03
    assert result.trace.column("contact_force_n")[rows].min() > 0.3


@pytest.mark.parametrize("force, line, expected", [
    ("2 N", "        speed z: 20 mm/s\n", 2.0 / (5000.0 * 0.025)),  # the seek's bound: |f_d| / (K T_seek)
    ("0.5 N", "", 0.5 / (5000.0 * 0.025)),
])
def test_the_seek_is_bounded_by_its_time_constant(tmp_path, force, line, expected):
    from amp_dsl.runtime.control import SEEK_TIME_CONSTANT_S

    assert SEEK_TIME_CONSTANT_S == 0.025
    _, _, speed = _landing(tmp_path, line, force)
    crossing = speed[500:2000]  # a steady part of the descent (both are still above the table at 2 s)
    assert abs(np.median(crossing) - expected) < 0.05 * expected and speed.max() < expected * 1.15


def test_an_impact_beyond_the_force_limit_ends_the_run_on_it():
    """A 40 mm/s descent onto the table: the unfiltered reading trips `limits { force 40 N }`."""
    result = episode("impact")
    assert result.outcome == "failure" and result.reason.startswith("limit: force ")
    assert float(result.reason.split()[2]) > 40.0
