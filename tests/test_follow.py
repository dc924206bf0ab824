"""`follow TRAJ.SEGMENT`: a demonstration followed by the robot, re-targeted where its frame is believed."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from amp_dsl.pipeline import check_file
from amp_dsl.runtime.episode import Episode
from amp_dsl.runtime.policy import choose_policies
from amp_dsl.runtime.program import compile_skill
from amp_dsl.runtime.session import open_world

START = np.array([0.6, 0.0, 0.21])     # the surface world's nominal start: 10 mm above the table top
ABOVE = np.array([0.65, 0.03, 0.24])   # where the fast transfer ends
GOAL = np.array([0.65, 0.03, 0.23])    # 10 mm lower, reached slowly


def write_demonstration(path: Path) -> None:
    """A fast transfer (1.2 s, up to about 80 mm/s) and a slow approach coming to rest (1.8 s), tool down."""
    lines = ["# object table 0.6 0 0.2 0 0 0 1", "time_s,x,y,z,qx,qy,qz,qw"]
    for t in np.arange(0.0, 3.0 + 1e-9, 0.01):
        if t <= 1.2:
            s = t / 1.2
            p = START + (ABOVE - START) * (1.6 * s - 0.6 * s * s)
        else:
            s = (t - 1.2) / 1.8
            p = ABOVE + (GOAL - ABOVE) * s * (2 - s)
        lines.append(f"{t:.2f},{p[0]:.6f},{p[1]:.6f},{p[2]:.6f},1,0,0,0")
    path.write_text("\n".join(lines) + "\n")


def skill(estimate_mm: float, turn_deg: float = 0.0) -> str:
    randomize = (f"randomize {{ table.estimate.x ~ uniform({estimate_mm - 0.01} mm, {estimate_mm + 0.01} mm)"
                 f"  table.estimate.c ~ uniform({turn_deg - 0.001} deg, {turn_deg + 0.001} deg) }}"
                 if estimate_mm else "")
    return f"""skill follower {{
    world surface
    frame top = object table.top
    trajectory demo = demonstration "demo.csv" {{
        relative to top
        via auto
    }}
    limits {{ force 50 N  velocity 250 mm/s  time 20 s }}
    {randomize}
    start transfer
    primitive transfer {{
        frame world fixed
        x, y, z, a, b, c: follow demo.transfer
        until demo.transfer.done -> assemble
        timeout 5 s -> failure "transfer"
    }}
    primitive assemble {{
        frame world fixed
        x, y, z, a, b, c: follow demo.assembly
        until demo.assembly.done and time >= 2.5 s -> success
        timeout 5 s -> failure "assembly"
    }}
}}
"""


def run(tmp_path: Path, estimate_mm: float = 0.0, turn_deg: float = 0.0):
    write_demonstration(tmp_path / "demo.csv")
    (tmp_path / "follower.mpnet").write_text(skill(estimate_mm, turn_deg))
    checked = check_file(tmp_path / "follower.mpnet")
    assert not checked.diagnostics, [d.message for d in checked.diagnostics]
    world = open_world(checked.model)
    try:
        episode = Episode(compile_skill(checked.model), world, choose_policies(checked.model, "zero"), record=True)
        result = episode.run(0)
        vmp = next(iter(episode.movements.values()))
    finally:
        world.close()
    return result, vmp, episode.believed["table"]


@pytest.mark.parametrize("estimate_mm, turn_deg", [(0.0, 0.0), (30.0, 0.0), (100.0, 20.0)])
def test_a_followed_demonstration_passes_its_bottleneck_and_ends_at_its_goal(tmp_path, estimate_mm, turn_deg):
    result, vmp, table = run(tmp_path, estimate_mm, turn_deg)
    assert result.outcome == "success", result.reason
    assert np.linalg.norm(table.p - [0.6 + estimate_mm * 1e-3, 0.0, 0.2]) < 1e-4  # believed where it was asked
    trace = result.trace
    tcp = np.column_stack([trace.column(c) for c in ("tcp_x", "tcp_y", "tcp_z")])
    # the via-points are stored in the table top's frame as recorded, and placed where it is believed now
    bottleneck = table.p + table.r @ vmp.bottleneck
    goal = table.p + table.r @ (GOAL - np.array([0.6, 0.0, 0.2]))
    assert np.linalg.norm(tcp - bottleneck, axis=1).min() < 5e-4
    assert np.linalg.norm(tcp[-1] - goal) < 5e-4
    assert abs(vmp.t_m - 0.4) < 0.03  # the switch from the fast transfer to the slow approach
    states = trace.column("state")
    assert {"transfer", "assemble"} <= set(states)
    time_in_transfer = (states == "transfer").sum() / 1000.0
    assert time_in_transfer == pytest.approx(vmp.t_m * 3.0, abs=0.01)  # the segment's share of 3 s


@pytest.mark.parametrize("stiffness, within_mm", [(300, 0.5), (5000, 0.05)])
def test_a_compliant_axis_tracks_its_followed_path_because_the_paths_acceleration_is_fed_forward(
        tmp_path, stiffness, within_mm):
    """Without the path's acceleration fed forward through the task-space inertia, an axis lags a path that
    speeds up or slows down by m a / k: 2.5-3.0 mm at 300 N/m, 0.27 mm at 5000 N/m, where a gear's bore
    has 0.05 mm of radial clearance."""
    write_demonstration(tmp_path / "demo.csv")
    text = skill(0.0)
    for segment in ("transfer", "assembly"):
        line = f"x, y, z, a, b, c: follow demo.{segment}"
        text = text.replace(line, f"{line}\n        stiffness x, y, z: {stiffness} N/m")
    (tmp_path / "follower.mpnet").write_text(text)
    model = check_file(tmp_path / "follower.mpnet").model
    world = open_world(model)
    lag = []  # the TCP's distance from the path's point this tick (task frame: the world)
    try:
        episode = Episode(compile_skill(model), world, choose_policies(model, "zero"),
                          observer=lambda e: lag.append(np.linalg.norm(e.world.robot.tcp_p - e.active.setpoints.x[:3])))
        result = episode.run(0)
    finally:
        world.close()
    assert result.outcome == "success", result.reason
    assert max(lag) < within_mm * 1e-3


def test_a_segment_is_at_rest_once_it_has_ended(tmp_path):
    """Its last sample is held after its end: with the shape modulation's slope there fed forward, the TCP
    went on past the goal (0.5 mm at 300 N/m after a gear's assembly)."""
    from amp_dsl.runtime.following import followed_path
    from amp_dsl.transforms import Pose

    _, vmp, table = run(tmp_path)
    plan = vmp.plan(Pose(START, np.diag([1.0, -1.0, -1.0])), table)
    path = followed_path(plan, "assembly", (0, 1, 2), Pose.identity(), np.eye(3), [0.0])
    assert np.abs(path.velocities[-2, :3]).max() > 1e-5  # still moving a tick before its end
    assert not path.velocities[-1].any() and not path.accelerations[-1].any()


def test_follow_and_the_phase_signals_check_clean(tmp_path):
    write_demonstration(tmp_path / "demo.csv")
    (tmp_path / "follower.mpnet").write_text(skill(0.0))
    assert check_file(tmp_path / "follower.mpnet").diagnostics == []


def test_the_tool_keeps_its_demonstrated_orientation(tmp_path):
    result, _, _ = run(tmp_path)
    angles = np.column_stack([result.trace.column(c) for c in ("tcp_a", "tcp_b", "tcp_c")])
    tilt = np.degrees(np.abs(np.abs(angles[:, 0]) - math.pi))  # the tool points down: a = 180 deg
    assert tilt.max() < 0.5 and np.degrees(np.abs(angles[:, 1:])).max() < 0.5


def adaptive(kind: str, low: str, high: str) -> str:
    """The follower with a learned residual of `kind` on its approach."""
    return skill(0.0).replace('''    primitive assemble {
        frame world fixed
        x, y, z, a, b, c: follow demo.assembly''', f'''    adaptive primitive assemble {{
        frame world fixed
        x, y: follow demo.assembly with residual {kind} in [{low}, {high}]
        z, a, b, c: follow demo.assembly''').replace('''        timeout 5 s -> failure "assembly"
    }''', '''        timeout 5 s -> failure "assembly"
        learn {
            algorithm sac
            observe pose.x, pose.y, demo.assembly.phase
            reward -1
            success demo.assembly.done
        }
    }''')


@pytest.mark.parametrize("kind, low, high, bound_mm", [("position", "-1 mm", "1 mm", 1.0),
                                                       ("force", "-2 N", "2 N", 0.5)])
def test_a_residual_moves_a_followed_segment_within_its_range(tmp_path, kind, low, high, bound_mm):
    write_demonstration(tmp_path / "demo.csv")
    (tmp_path / "follower.mpnet").write_text(adaptive(kind, low, high))
    checked = check_file(tmp_path / "follower.mpnet")
    assert not checked.diagnostics, [d.message for d in checked.diagnostics]
    ends = {}
    for policy in ("zero", "random"):
        world = open_world(checked.model)
        try:
            result = Episode(compile_skill(checked.model), world, choose_policies(checked.model, policy),
                             record=True).run(3)
        finally:
            world.close()
        assert result.outcome == "success", result.reason
        rows = result.trace.column("state") == "assemble"
        ends[policy] = np.column_stack([result.trace.column(c)[rows] for c in ("tcp_x", "tcp_y")])
    assert np.linalg.norm(ends["zero"][-1] - GOAL[:2]) < 5e-4  # zero: the plain segment
    deviation = np.linalg.norm(ends["random"] - ends["zero"], axis=1)
    assert 0.05e-3 < deviation.max() < bound_mm * 1e-3 * math.sqrt(2) + 2e-4  # moved, within the range
