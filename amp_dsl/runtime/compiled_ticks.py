"""Control ticks without Python: whole ticks of a primitive run by `tick.run`, and when they may be.

Most ticks of most primitives ask nothing of Python: a fixed task frame,
stop conditions and windows compiled into the sensing, targets that stay
put (learned ones are held between decisions). For those the episode hands
whole ticks to `tick.run`, which makes the tick's PyBullet calls through
Bullet's C API (`sim.bullet_calls`) and runs the sensing and the torque law
between them, the same kernels in the same order as the tick in Python, so
an episode is the same, bit for bit, either way (tests/test_compiled_ticks.py).

The tick in Python (`episode`) stays, and takes every tick that has work
of its own: a decision, the dynamics refresh (every `DYNAMICS_PERIOD`
ticks), a new block of sensor noise, a gripper moving, a force of the scene
(the Han-Modular latch, near its seat: `World.force_guard`), a trace or an
observer (both read every tick); every tick of a primitive with a moving
frame, a condition or window read in Python, or time-dependent targets; and
every tick in a world whose calls cannot be compiled (`bullet_calls`).
"""

from __future__ import annotations

from typing import Optional

from amp_dsl.compiled import entry
from amp_dsl.runtime import tick
from amp_dsl.runtime.activation import Activation
from amp_dsl.runtime.expressions import STAMPS
from amp_dsl.runtime.program import seconds
from amp_dsl.sim.world import NO_GUARD
from amp_dsl.sim.wrench import NO_CONTACTS


def bind(active: Activation, world) -> None:
    """Give `active` its `run` where its ticks can run without Python: a fixed frame, every stop condition and
    window compiled, and the world's calls compiled."""
    calls = world.calls
    if calls is None or not active.compiled_stops or active.signals.windows:
        return
    active.running = (calls.arrays, (world.robot.packed_link, world.contact_wrench, NO_CONTACTS))
    active.run = entry(tick.run, *active.running[0], NO_GUARD, *active.running[1], *tick.RUN_CALL_EXAMPLE,
                       *active.sensing, *active.commanding)


def run(episode, ignore: Optional[str], room: float) -> int:
    """Whole ticks of `episode` from here without Python, as many as may run so and at most `room`; how
    many ran. A run that ended within a tick (`tick.SENSED`, `NOT_FINITE`) leaves the tick's sensing and
    whether its torques were finite in `episode.sensed`, for the episode to carry the tick on. `ignore`:
    the primitive whose stop conditions are not evaluated (fixed-horizon training)."""
    active, world, controller = episode.active, episode.world, episode.controller
    if (active.run is None or episode.trace is not None or episode.observer is not None or world.scene_force is not None
            or not world.gripper.done or active.setpoints.changing):
        return 0
    sensor = world.sensor
    n = min(room, sensor.BLOCK - int(sensor.cursor[0]), controller.DYNAMICS_PERIOD - int(controller.age[0]))
    learning = active.primitive.learning
    if learning is not None:  # up to the tick before the next decision's
        n = min(n, -active.tick % learning.ticks_per_decision)
    if n <= 0:
        return 0
    s, gripper = active.signals, world.gripper
    done, code, value, fired, ended = active.run(
        *active.running[0], world.force_guard(), *active.running[1], int(n), active.tick, episode.net_tick,
        float(s.steps), gripper.done, gripper.closed, active.name != ignore, *active.sensing,
        *active.commanding)
    active.tick += done
    episode.net_tick += done
    if ended == tick.WHOLE:  # the clocks as the last tick's sensing left them, as in Python
        s.time, s.net_time, s.stamp = seconds(active.tick - 1), seconds(episode.net_tick - 1), next(STAMPS)
    else:
        episode.sensed = (code, value, fired, ended != tick.NOT_FINITE)
    return done
