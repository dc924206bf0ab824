"""The two compiled halves of a control tick, and whole ticks, over arrays bound once per activation.

A tick is a link-state query, a contact-point query, a torque command and
a physics step; what the interpreter computes between them is arithmetic
on a handful of numbers. Done as one Python call per step (robot state,
contact wrench, sensor filter, task signals, limits, torque law,
saturation), the calls cost more than the arithmetic (docs/results.md,
"Control loop speed"), so each half of the tick is one compiled call:

    sense:   TCP pose and twist from the link state, the contact wrench moved to the TCP, its
             statistics, the sensor's noise and filter, the signals in the task frame and the
             TCP's pose in the frames the stop conditions read, the limits, and the stop conditions
             where they are compiled (`conditions`)
    command: the torque law (`kernels.torques`), saturated at the effort limit
    run:     whole ticks, the two halves with the tick's PyBullet calls between them made through
             Bullet's C API (`sim.bullet_calls`), where the ticks need nothing else (`compiled_ticks`)

The kernels compose the ones that define each step (`robot.tcp_motion`,
`wrench.sensor_filter`, `kernels.task_signals`, `limits.check`), so there
is still one implementation of each; their arrays arrive as a few records
(numpy structured arrays of one element, owned by the robot, the sensor,
the signals, the set-points and the controller, whose attributes are views
of them): a compiled call's cost grows with the number of its arguments.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from amp_dsl.lang.worlds import CONTROL_RATE_HZ as RATE  # the clock: ticks / RATE, as program.seconds
from amp_dsl.runtime import kernels
from amp_dsl.runtime.stack_machine import first_firing, update_windows
from amp_dsl.runtime.limits import check
from amp_dsl.runtime.results import AXIS_PEAK, AXIS_SUM, FORCE, PEAK
from amp_dsl.sim.bullet_calls import read_contact_wrench, read_link, send_torques, step
from amp_dsl.sim.robot import tcp_motion
from amp_dsl.sim.wrench import sensor_filter, wrench_at
from amp_dsl.transforms import coordinates_kernel

#: example values of `sense`'s per-tick arguments before its records: the link state (`robot.link`), the
#: contact wrench (`world.contact_sum`), whether to fill the task signals, the net's time, and what the stop
#: conditions read besides the records (the primitive's time, its decisions, the tool's state) with whether
#: to evaluate them
SENSE_TICK_EXAMPLE = (np.zeros(16), np.zeros(6), True, 0.0, 0.0, 0.0, True, True, True)

#: the columns of a row of `sense`'s `frames`: the frame's position, rotation and angle reference, and the
#: TCP's coordinates in it
FRAME_COLUMNS = 27
FRAME_POSE = slice(21, 27)


@njit(cache=True)
def sense(link, contact, fill, net_time, time, steps, tool_done, tool_closed, stops, noise, cursor, tcp, sensor,
          statistics, signals, frames, bounds, ops, ints, numbers, starts, stack, window_starts, windows):
    """One tick's sensing, written in place; returns the broken limit (`limits.check`'s code and value) and,
    with `stops` and no limit broken, the first of the primitive's compiled stop conditions that holds
    (`stack_machine.first_firing` over the programs `ops` ... `windows`, -1 for none). With no limit broken,
    the compiled windows take their sample first, stops or not (`stack_machine.update_windows`).

    `link`: the last link's state packed as in `robot.tcp_motion`; `contact`: the contact wrench on the
    held part about the world origin (`wrench.origin_wrench`); `noise[cursor[0]]`: this tick's sensor
    noise (the cursor advances); `tcp`, `sensor`, `signals`: the records `robot.TCP_STATE`,
    `wrench.SENSOR_STATE`, `expressions.SIGNAL_STATE`; `statistics`: `results.ContactStatistics.values`;
    `fill`: whether to compute the task-frame signals (a moving frame is recomputed from the TCP first,
    and the caller fills them); `frames[k]`: a frame the stop conditions read the TCP's pose in, as
    its position (3), rotation (9) and angle reference (9), followed by the TCP's coordinates in it
    (6, written here); `bounds`: `limits.Bounds.packed`."""
    t, w, s = tcp[0], sensor[0], signals[0]
    tcp_motion(link, t.local_p, t.local_r, t.p, t.r, t.twist)
    norm = wrench_at(contact, t.p, w.truth)
    statistics[FORCE] = norm
    if norm > 0.0:
        statistics[PEAK] = max(statistics[PEAK], norm)
        for i in range(3):
            f = abs(w.truth[i])
            statistics[AXIS_SUM + i] += f
            statistics[AXIS_PEAK + i] = max(statistics[AXIS_PEAK + i], f)
    sensor_filter(w.truth, noise[cursor[0]], w.alpha, w.raw, w.value)
    cursor[0] += 1
    if fill:
        kernels.task_signals(t.p, t.r, s.task_p, s.task_r, s.angle_ref, w.value, t.twist, s.world_force,
                             s.world_twist, s.task_force, s.task_velocity, s.task_pose)
    for k in range(frames.shape[0]):
        frame = frames[k]
        coordinates_kernel(t.p, t.r, frame[0:3], frame[3:12].reshape((3, 3)), frame[12:21].reshape((3, 3)),
                           frame[21:27])
    code, value = check(bounds, w.raw, t.twist, t.p, net_time)
    if code:
        return code, value, -1
    update_windows(ops, ints, numbers, window_starts, stack, windows, s.task_force, s.task_pose, s.task_velocity,
                   frames, time, net_time, steps, tool_done, tool_closed, statistics[FORCE])
    if not stops:
        return code, value, -1
    return code, value, first_firing(ops, ints, numbers, starts, stack, windows, s.task_force, s.task_pose,
                                     s.task_velocity, frames, time, net_time, steps, tool_done, tool_closed,
                                     statistics[FORCE])


@njit(cache=True)
def command(signals, setpoints, tcp, controller, dt) -> bool:
    """The torque law's joint torques (`kernels.torques`) into `controller[0].tau`, saturated at its
    effort limit, counting the tick in its `age` (ticks since the dynamics terms were refreshed); False
    if any torque was not finite (they are then not to be sent). The records are
    `expressions.SIGNAL_STATE`, `setpoints.SETPOINT_STATE`, `robot.TCP_STATE` and
    `control.CONTROLLER_STATE`; `dt` is the control period (s)."""
    s, p, c = signals[0], setpoints[0], controller[0]
    c.age += 1
    kernels.torques(s.task_pose, s.task_velocity, p.x, p.v, p.a, p.f, s.task_force, p.extra, tcp[0].r,
                    c.frame_r, c.angle_ref, c.gains, c.approach, c.commanded, c.commanded_velocity, c.brake, c.turn,
                    c.free, c.jt, c.bias, dt, c.tau, c.spring)
    effort = c.effort
    tau = c.tau
    for j in range(tau.shape[0]):
        v = tau[j]
        if not math.isfinite(v):
            return False
        tau[j] = min(max(v, -effort), effort)
    return True


#: how `run` ended: after its `n` whole ticks; in the tick after those it ran, after that tick's sensing (a
#: limit or a stop condition, or the scene's own force may act this tick: the episode carries the tick on
#: from there); or with torques that were not finite (computed, not sent)
WHOLE, SENSED, NOT_FINITE = range(3)
#: example values of `run`'s per-call arguments after the compiled calls' arrays: the ticks to run, the
#: primitive's and the net's tick, the decisions so far, the tool's state (closed: the part's contacts
#: count), whether the stop conditions are evaluated
RUN_CALL_EXAMPLE = (1, 0, 0, 0.0, True, True, True)


@njit(cache=True)
def run(functions, ids, dofs, link_state, contact_info, contact_rows, guard, link, contact, no_rows, n, first_tick,
        first_net_tick, steps, tool_done, tool_closed, stops, noise, cursor, tcp, sensor, statistics,
        signals, frames, bounds, ops, ints, numbers, starts, stack, window_starts, windows, command_signals,
        setpoints, command_tcp, controller, dt):
    """Up to `n` whole control ticks without Python: each senses (`sense`, its PyBullet reads made through
    `bullet_calls`), commands (`command`) and steps, as the episode's tick does for a primitive with a
    fixed frame, compiled stop conditions, constant targets and nothing else to do on these ticks (no
    decision, dynamics refresh or sensor noise due: the caller sizes `n`). Returns the ticks done, the
    last sensing's limit code, value and fired stop condition, and how it ended (`WHOLE`, `SENSED`,
    `NOT_FINITE`). `guard`: where the scene's own force may act (`World.force_guard`): the run stops
    after the sensing of a tick whose TCP is below its height. The other arguments are `sense`'s and
    `command`'s, after the compiled calls' arrays (`bullet_calls.Calls.arrays`) and the link and
    contact arrays they fill."""
    for k in range(n):
        tick, net_tick = first_tick + k, first_net_tick + k
        read_link(functions, ids, link_state, link)
        if tool_closed:  # the held part's contacts: none while the gripper is open (`World.contact_sum`)
            read_contact_wrench(functions, ids, contact_info, contact_rows, no_rows, contact)
        else:
            contact[:] = 0.0
        code, value, fired = sense(link, contact, True, net_tick / RATE, tick / RATE, steps, tool_done, tool_closed,
                                   stops and tick > 0, noise, cursor, tcp, sensor, statistics, signals, frames,
                                   bounds, ops, ints, numbers, starts, stack, window_starts, windows)
        if code != 0 or fired >= 0 or (guard[0] != 0.0 and _height(tcp[0].p, guard) < guard[7]):
            return k, code, value, fired, SENSED
        if not command(command_signals, setpoints, command_tcp, controller, dt):
            return k, code, value, fired, NOT_FINITE
        send_torques(functions, ids, dofs, controller[0].tau)
        step(functions, ids)
    return n, 0, 0.0, -1, WHOLE


@njit(cache=True)
def _height(p, guard) -> float:
    """The height of `p` over the plane through `guard[1:4]` with the normal `guard[4:7]` (m)."""
    return (guard[4] * (p[0] - guard[1]) + guard[5] * (p[1] - guard[2]) + guard[6] * (p[2] - guard[3]))
