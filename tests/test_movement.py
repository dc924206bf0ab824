"""The via-point movement primitive of docs/reference.md section 8, each piece against its equation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from amp_dsl.runtime.movement import (
    Demonstration,
    MovementPrimitive,
    ShapeModulation,
    bottleneck_index,
    cubic,
    cubic_at,
    slerp,
    smoothed_speed,
    smoothing_window,
)
from amp_dsl.transforms import Pose, from_abc, matrix_to_quat, quat_to_matrix, rotvec

DOWN = matrix_to_quat(np.diag([1.0, -1.0, -1.0]))  # the tool pointing down


def teach_like(switch_s: float = 1.2, total_s: float = 3.0, rate_hz: float = 100.0, wobble_m: float = 0.0005):
    """A demonstration as a teach skill makes one: about 120 mm of fast transfer in `switch_s`, then a
    slow, slightly curved approach of 10 mm down to the goal, coming to rest there; the tool turns 30 deg
    about z on the way."""
    times = np.arange(0.0, total_s + 1e-9, 1.0 / rate_hz)
    start, above, goal = np.array([0.4, 0.1, 0.35]), np.array([0.5, 0.03, 0.30]), np.array([0.5, 0.03, 0.29])
    positions, quaternions = [], []
    for t in times:
        if t <= switch_s:
            s = t / switch_s
            p = start + (above - start) * min(1.0, 1.6 * s - 0.6 * s ** 2)
        else:
            s = (t - switch_s) / (total_s - switch_s)
            s = s * (2 - s)  # slowing to rest at the goal
            p = above + (goal - above) * s + np.array([wobble_m * math.sin(math.pi * s), 0.0, 0.0])
        positions.append(p)
        quaternions.append(matrix_to_quat(from_abc(0.0, 0.0, math.radians(30.0) * min(1.0, t / total_s))
                                          @ quat_to_matrix(DOWN)))
    return Demonstration(times, np.array(positions), np.array(quaternions))


def test_canonical_time_runs_from_zero_to_one_over_the_demonstrated_duration():
    demo = Demonstration(np.array([2.0, 2.5, 4.0]), np.zeros((3, 3)), np.tile(DOWN, (3, 1)))
    assert demo.duration == 2.0
    np.testing.assert_allclose(demo.canonical, [0.0, 0.25, 1.0])


@pytest.mark.parametrize("samples, width", [(10, 3), (20, 3), (100, 5), (200, 11), (301, 15)])
def test_the_speed_is_smoothed_over_five_percent_of_the_samples_at_least_three(samples, width):
    assert smoothing_window(samples) == width


def test_the_smoothed_speed_of_a_steady_motion_is_its_speed():
    times = np.linspace(0.0, 1.0, 101)
    positions = np.outer(times, [0.03, 0.04, 0.0])  # 50 mm/s
    np.testing.assert_allclose(smoothed_speed(times, positions), 0.05, rtol=1e-9)


def test_the_bottleneck_is_the_sharpest_switch_from_fast_to_slow_motion():
    demo = teach_like(switch_s=1.2, total_s=3.0)
    m = bottleneck_index(demo.times, demo.positions)
    assert abs(demo.canonical[m] - 1.2 / 3.0) < 0.03


def test_the_bottleneck_is_searched_for_between_five_and_ninety_five_percent():
    times = np.linspace(0.0, 1.0, 201)
    speed = np.where(times < 0.02, 0.1, 0.01)  # the only switch lies before t = 0.05
    positions = np.column_stack((np.concatenate(([0.0], np.cumsum(speed[1:] * np.diff(times)))),
                                 np.zeros(201), np.zeros(201)))
    t_m = times[bottleneck_index(times, positions)]
    assert 0.05 <= t_m <= 0.95


def test_a_cubic_meets_its_ends_and_their_velocities():
    rng = np.random.default_rng(3)
    pa, va, pb, vb = rng.normal(size=(4, 3))
    c = cubic(0.3, 0.8, pa, va, pb, vb)
    (p0, p1), (d0, d1) = cubic_at(c, 0.3, [0.3, 0.8])
    np.testing.assert_allclose([p0, d0, p1, d1], [pa, va, pb, vb], atol=1e-12)


def test_the_shape_modulation_fits_the_demonstration_and_is_zero_at_both_ends():
    t = np.linspace(0.4, 1.0, 200)
    target = np.column_stack((0.002 * np.sin(math.pi * (t - 0.4) / 0.6), 0.001 * np.sin(2 * math.pi * (t - 0.4) / 0.6),
                              np.zeros_like(t)))
    shape = ShapeModulation.fit(t, target, kernels=20, ta=0.4, tb=1.0)
    ends = shape.at([0.4, 1.0])[0]
    assert np.abs(ends).max() < 1e-12
    assert np.abs(shape.at(t)[0] - target).max() < 2e-5  # 20 um on a 2 mm bump
    np.testing.assert_allclose(shape.centres[[0, -1]], [0.4, 1.0])
    assert shape.width == pytest.approx(0.6 / 19)


def test_the_shape_modulations_derivative_is_its_slope():
    t = np.linspace(0.0, 1.0, 50)
    shape = ShapeModulation.fit(t, np.column_stack((np.sin(3 * t) * t * (1 - t),)), kernels=8, ta=0.0, tb=1.0)
    h = 1e-6
    numeric = (shape.at(0.37 + h)[0] - shape.at(0.37 - h)[0]) / (2 * h)
    np.testing.assert_allclose(shape.at(0.37)[1], numeric, rtol=1e-6)


def test_slerp_runs_the_shorter_arc_between_its_ends():
    qa = matrix_to_quat(np.eye(3))
    qb = matrix_to_quat(from_abc(0.0, 0.0, math.radians(80.0)))
    np.testing.assert_allclose(slerp(qa, qb, 0.0), qa, atol=1e-12)
    np.testing.assert_allclose(np.abs(slerp(qa, qb, 1.0)), np.abs(qb), atol=1e-12)
    half = quat_to_matrix(slerp(qa, -np.asarray(qb), 0.5))  # the same rotation written with the other sign
    np.testing.assert_allclose(rotvec(half), [0.0, 0.0, math.radians(40.0)], atol=1e-9)


def test_the_primitive_reproduces_its_demonstration_through_the_via_points():
    demo = teach_like()
    vmp = MovementPrimitive.fit(demo, Pose(np.zeros(3), np.eye(3)))
    start = Pose(demo.positions[0], quat_to_matrix(demo.quaternions[0]))
    plan = vmp.plan(start, Pose(np.zeros(3), np.eye(3)))
    m = int(np.argmin(np.abs(demo.canonical - vmp.t_m)))
    bottleneck, _ = plan.at("transfer", vmp.t_m)
    goal, goal_speed = plan.at("assembly", 1.0)
    np.testing.assert_allclose(plan.at("transfer", 0.0)[0].p, demo.positions[0], atol=1e-12)
    np.testing.assert_allclose(bottleneck.p, demo.positions[m], atol=1e-12)
    np.testing.assert_allclose(plan.at("assembly", vmp.t_m)[0].p, demo.positions[m], atol=1e-12)
    np.testing.assert_allclose(goal.p, demo.positions[-1], atol=1e-12)
    assert np.abs(goal_speed).max() < 1e-3  # nearly at rest, as demonstrated (the fit matches values, not slopes)
    np.testing.assert_allclose(goal.r, quat_to_matrix(demo.quaternions[-1]), atol=1e-9)
    # the assembly follows the demonstration's curved approach (its 0.5 mm wobble) within 0.15 mm, and its corner
    # (the smoothed speed puts the bottleneck a few samples before it) within half a millimetre
    on = demo.canonical >= vmp.t_m
    error = np.abs(np.array([plan.at("assembly", ti)[0].p for ti in demo.canonical[on]]) - demo.positions[on])
    assert error.max() < 5e-4
    assert error[demo.canonical[on] > 1.2 / 3.0 + 0.05].max() < 1.5e-4
    assert plan.segment_duration("transfer") + plan.segment_duration("assembly") == pytest.approx(demo.duration)


def test_a_retargeted_primitive_moves_its_via_points_and_shape_with_the_frame():
    demo = teach_like()
    recorded = Pose(np.array([0.5, 0.03, 0.2]), np.eye(3))
    vmp = MovementPrimitive.fit(demo, recorded)
    moved = Pose(recorded.p + np.array([0.1, 0.0, 0.0]), from_abc(0.0, 0.0, math.radians(20.0)))
    start = Pose(np.array([0.35, -0.1, 0.4]), quat_to_matrix(DOWN))
    plan = vmp.plan(start, moved)
    same = vmp.plan(Pose(demo.positions[0], quat_to_matrix(demo.quaternions[0])), recorded)

    def carried(p):  # where the moved frame carries a point of the recorded one
        return moved.p + moved.r @ recorded.r.T @ (p - recorded.p)
    for segment, t in (("transfer", vmp.t_m), ("assembly", 1.0)):
        np.testing.assert_allclose(plan.at(segment, t)[0].p, carried(same.at(segment, t)[0].p), atol=1e-12)
    np.testing.assert_allclose(plan.at("transfer", 0.0)[0].p, start.p, atol=1e-12)
    t = 0.5 * (vmp.t_m + 1.0)  # the shape modulation turns with the frame
    np.testing.assert_allclose(plan.at("assembly", t)[0].p, carried(same.at("assembly", t)[0].p), atol=1e-12)
    goal_turn = plan.at("assembly", 1.0)[0].r @ same.at("assembly", 1.0)[0].r.T
    np.testing.assert_allclose(rotvec(goal_turn), [0.0, 0.0, math.radians(20.0)], atol=1e-9)


def test_the_plans_velocity_is_its_paths_slope_in_real_time():
    demo = teach_like()
    vmp = MovementPrimitive.fit(demo, Pose(np.zeros(3), np.eye(3)))
    plan = vmp.plan(Pose(np.array([0.4, 0.12, 0.36]), quat_to_matrix(DOWN)), Pose(np.zeros(3), np.eye(3)))
    h = 1e-6
    for segment, t in (("transfer", 0.2), ("assembly", 0.8)):
        numeric = (plan.at(segment, t + h)[0].p - plan.at(segment, t - h)[0].p) / (2 * h) / demo.duration
        np.testing.assert_allclose(plan.at(segment, t)[1], numeric, rtol=1e-5, atol=1e-9)


def test_via_at_puts_the_bottleneck_where_it_says_on_the_demonstration():
    demo = teach_like()
    vmp = MovementPrimitive.fit(demo, Pose(np.zeros(3), np.eye(3)), via=0.6234)
    assert vmp.t_m == 0.6234
    expected = [np.interp(0.6234, demo.canonical, demo.positions[:, k]) for k in range(3)]
    np.testing.assert_allclose(vmp.bottleneck, expected, atol=1e-12)
