"""The interpreter: runs a checked net in its world, one control tick at a time.

The tick protocol (1 kHz, the world's physics step):

    read the robot and the wrist sensor
    update the signal table and the windowed functions
    check the limits of every running skill
    evaluate the active primitive's stop conditions in order (not on its first tick);
        the first that holds fires: exit, enter the target (or end the episode)
    if an adaptive primitive's decision is due: query the policy (or pause for an external caller)
    compute the set-points, the controller's torques, command them, step the physics

`time` is the number of ticks since the primitive started over the control
rate, exactly, so `timeout 3 s` fires on tick 3000.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from amp_dsl.lang import model as m
from amp_dsl.runtime import kernels
from amp_dsl.runtime.control import (
    DEFAULT_STIFFNESS,
    FORCE,
    MOTION,
    VELOCITY,
    ControlFault,
    HybridController,
)
from amp_dsl.runtime.expressions import AXIS_INDEX, Compiler, Signals
from amp_dsl.runtime.frames import FrameResolver
from amp_dsl.runtime.policy import Policy, adaptive_primitives
from amp_dsl.runtime.randomize import sample
from amp_dsl.runtime.trace import Trace
from amp_dsl.sim.robot import REST_POSTURE
from amp_dsl.sim.world import World
from amp_dsl.transforms import Pose

CONTROL_RATE_HZ = 1000.0
#: a run without a `time` limit ends after this much simulated time (s)
DEFAULT_TIME_LIMIT_S = 60.0


@dataclass
class Transition:
    condition: object
    target: str
    reason: Optional[str]
    text: str
    line: int


@dataclass
class CompiledPrimitive:
    model: m.Primitive
    transitions: list[Transition]
    windows: list
    modes: np.ndarray
    stiffness: np.ndarray
    axis_values: list            # per axis: compiled base set-point (callable) or None
    learned: list[tuple[int, m.AxisCommand]]
    observe: list
    ticks_per_decision: int = 0


@dataclass
class CompiledSkill:
    model: m.Skill
    signals: Signals
    frames: FrameResolver
    primitives: dict[str, CompiledPrimitive]


@dataclass
class EpisodeResult:
    seed: int
    outcome: str
    reason: Optional[str]
    duration_s: float
    path: list[str]
    peak_force_n: float
    ticks: int
    trace: Optional[Trace] = None
    mean_axis_force_n: tuple[float, float, float] = (0.0, 0.0, 0.0)   # |contact force| per world axis
    peak_axis_force_n: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def as_json(self) -> dict:
        return {"seed": self.seed, "outcome": self.outcome, "reason": self.reason,
                "duration_s": round(self.duration_s, 6), "path": self.path,
                "peak_force_n": round(self.peak_force_n, 4)}


@dataclass
class _Frame:
    """One running skill on the call stack."""

    skill: CompiledSkill
    state: str
    call: Optional[str] = None  # the caller's call state that started this skill
    prefix: str = ""


class Runner:
    """Runs episodes of one checked skill in one world."""

    def __init__(self, skill: m.Skill, world: World, policies: dict[tuple[str, str], Policy], record: bool = False):
        self.model = skill
        self.world = world
        self.policies = policies
        self.record = record
        self.dt = 1.0 / CONTROL_RATE_HZ
        robot = world.robot
        self.controller = HybridController(REST_POSTURE, robot.lower, robot.upper)
        self.skills: dict[str, CompiledSkill] = {}
        self._compile(skill)
        self.learned_columns = sorted({axis for _, p in adaptive_primitives(skill) for axis in p.learned_axes},
                                      key="xyzabc".index)
        self.external = False  # True, or (skill file, primitive): who chooses the actions there
        self.watch: Optional[tuple[str, str]] = None  # `advance` returns when this primitive is left
        self.ignore_stops: Optional[tuple[str, str]] = None  # its stop conditions are not evaluated
        self.on_tick = None  # called after every tick (recording)
        self.spreads: Optional[dict[str, float]] = None
        self._part_offset = world.tcp_local.r @ world.part_in_tcp.p

    # ---- compilation -------------------------------------------------------------------

    def _compile(self, skill: m.Skill) -> CompiledSkill:
        if skill.file in self.skills:
            return self.skills[skill.file]
        learned_axes = sorted({a for _, p in adaptive_primitives(skill) for a in p.learned_axes})
        signals = Signals(list(skill.frames), learned_axes)
        frames = FrameResolver(skill, self._site)
        compiled = CompiledSkill(skill, signals, frames, {})
        for name, state in skill.states.items():
            if isinstance(state, m.Primitive):
                compiled.primitives[name] = self._compile_primitive(state, signals)
        self.skills[skill.file] = compiled
        for used in skill.uses.values():
            self._compile(used)
        return compiled

    def _compile_primitive(self, prim: m.Primitive, signals: Signals) -> CompiledPrimitive:
        compiler = Compiler(signals, self.dt)
        transitions = [Transition(compiler.compile(t.condition.expr), t.target, t.reason, t.condition.text,
                                  t.span.line) for t in prim.transitions]
        modes = np.zeros(6, dtype=int)
        stiffness = DEFAULT_STIFFNESS.copy()
        values: list = [None] * 6
        learned = []
        for axis, cmd in prim.axes.items():
            i = AXIS_INDEX[axis]
            if cmd.mode == "follow":
                raise NotImplementedError(f"primitive `{prim.name}`: following a trajectory is not supported yet")
            if cmd.residual and cmd.mode == "force" and cmd.learned_mode != "force":
                raise NotImplementedError(f"primitive `{prim.name}`: a {cmd.learned_mode} residual on force axis "
                                          f"`{axis}` has nothing to move; use a force residual")
            modes[i] = {"force": FORCE, "velocity": VELOCITY}.get(cmd.mode, MOTION)
            if cmd.value is not None:
                values[i] = compiler.compile(cmd.value.expr)
            if cmd.learned:
                learned.append((i, cmd))
            if axis in prim.stiffness:
                stiffness[i] = prim.stiffness[axis]
        observe = [compiler.compile(e.expr) for e in prim.learn.observe] if prim.learn else []
        ticks = int(round(CONTROL_RATE_HZ / prim.learn.rate)) if prim.learn else 0
        return CompiledPrimitive(prim, transitions, compiler.windows, modes, stiffness, values, learned, observe,
                                 max(1, ticks) if prim.learn else 0)

    def _site(self, obj: str, site: Optional[str], truth: bool) -> Pose:
        scene_object = self.world.objects[obj]
        frame = scene_object.true_pose if truth else self.believed[obj]
        return frame if site is None else scene_object.site(site, frame)

    # ---- episodes ----------------------------------------------------------------------

    def reset(self, seed: int) -> None:
        """Randomize, place the robot at the nominal start, and enter the start state."""
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        nominal = {name: obj.nominal for name, obj in self.world.objects.items()}
        true, believed, start = sample(self.model.randomize, nominal, self.rng, self.spreads)
        self.believed = believed
        start_frame = true if self.world.start_from_truth else believed
        self.world.reset(true, start_frame, start, self.rng)
        self.stack: list[_Frame] = [_Frame(self.skills[self.model.file], self.model.start)]
        self.net_tick = 0
        self.path: list[str] = []
        self.outcome: Optional[str] = None
        self.reason: Optional[str] = None
        self.peak_force = 0.0
        self.axis_force_sum = [0.0, 0.0, 0.0]
        self.axis_force_peak = [0.0, 0.0, 0.0]
        self.trace = Trace(self.learned_columns) if self.record else None
        self.awaiting_action = False
        self.action = None
        self._enter(self.model.start)

    def run_episode(self, seed: int) -> EpisodeResult:
        self.reset(seed)
        self.advance()
        return self.result()

    def result(self) -> EpisodeResult:
        mean = [total / max(1, self.net_tick) for total in self.axis_force_sum]
        return EpisodeResult(self.seed, self.outcome or "failure", self.reason, self.net_tick * self.dt,
                             self.path, self.peak_force, self.net_tick, self.trace,
                             tuple(float(v) for v in mean), tuple(float(v) for v in self.axis_force_peak))

    @property
    def done(self) -> bool:
        return self.outcome is not None

    @property
    def current(self) -> tuple[str, str]:
        """(skill file, primitive name) of the active primitive."""
        return self.stack[-1].skill.model.file, self.prim.model.name

    def advance(self) -> None:
        """Run ticks until the episode ends; or until a decision is due where `external` is True or
        names the active primitive (skill file, name); or, with `watch` set, once that primitive has
        been left (it was active and a stop condition fired)."""
        while self.outcome is None:
            if not self.awaiting_action:
                watched = self.watch is not None and self.current == self.watch
                self._sense_and_transition()
                if self.outcome is not None or (watched and self.current != self.watch):
                    return
                prim = self._prim
                if prim.learned and self.tick % prim.ticks_per_decision == 0:  # a decision is due
                    if self.external is True or self.external == self.current:
                        self.awaiting_action = True
                        return
                    self._decide(None)
            else:
                self.awaiting_action = False
            self._command_and_step()

    def act(self, action: np.ndarray) -> None:
        """The external caller's action for the pending decision."""
        self._decide(action)

    # ---- the tick ----------------------------------------------------------------------

    def _sense_and_transition(self) -> None:
        frame = self.stack[-1]
        prim = self._prim
        s = frame.skill.signals
        world = self.world
        controller = self.controller
        # under a moving frame the dynamics terms are refreshed every tick (they depend on its axes)
        state = self._read_robot(self.tracking_moving or controller.needs_dynamics)
        self.robot_state = state
        measured = world.sense(state.tcp_p)
        twist = state.twist
        tcp = Pose(state.tcp_p, state.tcp_r)
        if self.tracking_moving:
            self.task = frame.skill.frames.pose(prim.model.frame, tcp)
            s.task_r = self.task.r
            controller.move_frame(self.task.r)
        s.tcp = tcp
        s.tcp_xyz = state.tcp_p.tolist()
        s.time = self.tick / CONTROL_RATE_HZ
        s.net_time = self.net_tick / CONTROL_RATE_HZ
        kernels.task_signals(controller.r6t, state.tcp_p, self.task.p, measured, twist, s.world_force, s.world_twist,
                             s.task_force, s.task_velocity, s.task_pose)
        s.tick_id += 1  # values cached for one tick are stale from here
        if not controller.rotation_motion:
            s.task_angles()
        s.tool_done = world.gripper.done
        s.tool_closed = world.gripper.closed
        if world.contact_force > self.peak_force:
            self.peak_force = world.contact_force
        if world.contact_force:
            total, peak = self.axis_force_sum, self.axis_force_peak
            for i in range(3):
                f = abs(world.true_wrench[i])
                total[i] += f
                if f > peak[i]:
                    peak[i] = f
        if self._check_limits(measured, twist, tcp):
            return
        for window in prim.windows:
            window.update(s)
        if self.tick > 0 and (self.ignore_stops is None or self.current != self.ignore_stops):
            for t in prim.transitions:
                if t.condition(s):
                    self._fire(t)
                    return

    def _read_robot(self, with_dynamics: bool):
        world = self.world
        return world.robot.state(self._part_offset, world.part.mass if world.gripper.closed else 0.0,
                                 with_dynamics=with_dynamics)

    def _decide(self, action: Optional[np.ndarray]) -> None:
        frame = self.stack[-1]
        prim = self.prim
        s = frame.skill.signals
        if action is None:
            policy = self.policies[(frame.skill.model.file, prim.model.name)]
            observation = np.array([f(s) for f in prim.observe], dtype=float)
            action = policy.act(observation, self.rng)
        action = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        self.action = action
        s.steps += 1
        for k, (i, cmd) in enumerate(prim.learned):
            s.action["xyzabc"[i]] = float(action[k])
            value = cmd.low + (action[k] + 1.0) * 0.5 * (cmd.high - cmd.low)
            self.learned_value[i] = value
            if cmd.learned_mode == "step":
                self.x_target[i] += value

    def _command_and_step(self) -> None:
        prim = self._prim
        s = self.stack[-1].skill.signals
        x_d, v_d, f_d, extra = self.x_target, self.v_target, self.f_target, self.extra_force
        for target, i, value in self.expression_axes:
            target[i] = value(s)
        for i in self.learned_axes:
            mode = self.axis_modes[i]
            learned = self.learned_value[i]
            base = prim.axis_values[i]
            if learned is not None and not self.residual[i]:
                value = learned
            else:
                value = base(s) if base is not None else 0.0
                if learned is not None:
                    # a residual of the base's kind adds to it; a force on a motion axis feeds forward; a
                    # velocity on a position base moves an offset; a position on a velocity base is an
                    # offset of the moving target (bounded by its range, unlike an integrated velocity)
                    kind = self.learned_modes[i]
                    if kind == mode:
                        value += learned
                    elif kind == "force":
                        extra[i] = learned
                    elif kind == "velocity":
                        self.residual_offset[i] += learned * self.dt
                    else:
                        x_d[i] += learned - self.residual_offset[i]
                        self.residual_offset[i] = learned
            if mode == "position":
                x_d[i] = value + self.residual_offset[i]
            elif mode == "velocity":
                v_d[i] = value  # the controller moves the target x_d
            else:
                f_d[i] = value
        state = self.robot_state
        if state.mass is None and self.controller.needs_dynamics:  # a primitive began within this tick
            state = self._read_robot(True)
        try:
            if state.mass is not None:
                self.controller.check_limits(state.q)
            tau = self.controller.torques(state, s.task_pose, s.task_velocity, x_d, v_d, f_d, s.task_force,
                                          self.dt, extra if self.has_extra else None)
        except ControlFault as fault:
            self._end("failure", f"control: {fault} (in `{prim.model.name}`)")
            return
        torques = tau.tolist()
        if not math.isfinite(sum(torques)):
            self._end("failure", f"control: non-finite torques (in `{prim.model.name}`)")
            return
        self.world.robot.command(torques)
        if self.trace is not None:
            self.trace.add(s.net_time, self.state_label, state.tcp_p, state.tcp_r, s.task_force,
                           self.world.contact_force, self._action_columns())
        self.world.step(state.tcp_p)
        self.tick += 1
        self.net_tick += 1
        if self.on_tick is not None:
            self.on_tick(self)

    # ---- states ------------------------------------------------------------------------------

    @property
    def prim(self) -> CompiledPrimitive:
        return self._prim

    def _enter(self, name: str) -> None:
        """Enter state `name` of the running skill (following calls into sub-skills)."""
        frame = self.stack[-1]
        while True:
            if name in ("success", "failure"):
                self._leave_skill(name, None)
                return
            state = frame.skill.model.states[name]
            frame.state = name
            self.path.append(frame.prefix + name)
            if isinstance(state, m.CallState):
                sub = self.skills[frame.skill.model.uses[name].file]
                frame = _Frame(sub, sub.model.start, call=name, prefix=f"{frame.prefix}{name}.")
                self.stack.append(frame)
                name = sub.model.start
                continue
            break
        self._start_primitive(frame, frame.skill.primitives[name])

    def _start_primitive(self, frame: _Frame, prim: CompiledPrimitive) -> None:
        self._prim = prim
        model = prim.model
        s = frame.skill.signals
        tcp = self.world.robot.tcp_pose()
        resolver = frame.skill.frames
        for name in (*frame.skill.model.frames, "world", "base", "tcp"):
            pose = resolver.pose(name, tcp)
            s.frames[name] = pose
            s.frame_refs[name] = resolver.angle_reference(name)
            s.frame_coords[name] = np.array(pose.coordinates())
            s.frame_axes[name] = (pose.r.T.tolist(), pose.p.tolist())
        self.task = s.frames[model.frame]
        self.angle_ref = resolver.angle_reference(model.frame)
        s.task_r, s.angle_ref = self.task.r, self.angle_ref
        self.tracking_moving = model.tracking == "moving"
        self.state_label = frame.prefix + model.name
        s.tick_id += 1  # new frames: cached signal values are stale
        self.tick = 0
        s.steps = 0
        for axis in s.action:
            s.action[axis] = 0.0
        current = HybridController.coordinates(tcp.p, tcp.r, self.task.r, self.task.p, self.angle_ref)
        self.x_target = current.copy()
        self.v_target = np.zeros(6)
        self.f_target = np.zeros(6)
        self.extra_force = np.zeros(6)
        self.residual_offset = np.zeros(6)
        self.axis_modes = [model.axes[a].mode for a in "xyzabc"]
        self.learned_value: list[Optional[float]] = [None] * 6
        self.learned_modes: list[Optional[str]] = [model.axes[a].learned_mode for a in "xyzabc"]
        self.residual = [model.axes[a].residual for a in "xyzabc"]
        self._plan_setpoints(prim, s)
        self.action = None
        for window in prim.windows:
            window.reset()
        self.controller.begin(self.task.r, self.angle_ref, prim.modes, prim.stiffness)
        self.has_extra = any(cmd.residual and cmd.learned_mode == "force" and cmd.mode != "force"
                             for cmd in model.axes.values())
        if model.tool is not None:
            self.world.gripper.command(model.tool == "close")

    def _plan_setpoints(self, prim: CompiledPrimitive, s) -> None:
        """Write the set-points that stay constant during the primitive (constant, not learned) once;
        sort the others into `expression_axes` (target array, axis, compiled value), evaluated
        every tick, and `learned_axes` (combined with the policy's action). Axes moved at
        decisions only (`step`) are in neither."""
        self.expression_axes, self.learned_axes = [], []
        targets = {"position": self.x_target, "velocity": self.v_target, "force": self.f_target}
        for i, axis in enumerate("xyzabc"):
            cmd = prim.model.axes[axis]
            mode = self.axis_modes[i]
            if mode == "step":
                continue
            if cmd.learned:
                self.learned_axes.append(i)
                continue
            value = prim.axis_values[i]
            if value is None:
                targets[mode][i] = 0.0
            elif cmd.value.expr.kind == "const":
                targets[mode][i] = value(s)
            else:
                self.expression_axes.append((targets[mode], i, value))
            if mode == "position":
                self.v_target[i] = 0.0

    def _fire(self, t: Transition) -> None:
        if t.target == "failure":
            reason = t.reason or f"`{self.prim.model.name}`: {t.text} (line {t.line})"
            self._leave_skill("failure", reason)
        elif t.target == "success":
            self._leave_skill("success", None)
        else:
            self._enter(t.target)

    def _leave_skill(self, outcome: str, reason: Optional[str]) -> None:
        """A skill reached a terminal: end the episode, or continue in the caller's branch."""
        frame = self.stack.pop()
        if not self.stack:
            self._end(outcome, reason)
            return
        caller = self.stack[-1]
        call = caller.skill.model.states[frame.call]
        target = call.on_success if outcome == "success" else call.on_failure
        branch_reason = call.success_reason if outcome == "success" else call.failure_reason
        if target == "failure":
            self._leave_skill("failure", branch_reason or reason or f"`{frame.call}` failed")
        elif target == "success":
            self._leave_skill("success", None)
        else:
            self._enter(target)

    def _end(self, outcome: str, reason: Optional[str]) -> None:
        """End the episode; the trace's last row is this tick, labelled with the outcome."""
        self.outcome = outcome
        self.reason = reason
        state = getattr(self, "robot_state", None)
        if self.trace is not None and state is not None and self.net_tick > 0:
            s = self.stack[-1].skill.signals if self.stack else self.skills[self.model.file].signals
            self.trace.add(self.net_tick / CONTROL_RATE_HZ, outcome, state.tcp_p, state.tcp_r, s.task_force,
                           self.world.contact_force, [math.nan] * len(self.learned_columns))

    # ---- limits ---------------------------------------------------------------------------------

    def _check_limits(self, measured: np.ndarray, twist: np.ndarray, tcp: Pose) -> bool:
        net_time = self.net_tick / CONTROL_RATE_HZ
        fx, fy, fz, tx, ty, tz = measured.tolist()
        force = math.sqrt(fx * fx + fy * fy + fz * fz)
        for frame in self.stack:
            lim = frame.skill.model.limits
            message = None
            if lim.force is not None and force > lim.force:
                message = f"limit: force {force:.1f} N > {lim.force:g} N"
            elif lim.torque is not None and math.hypot(tx, ty, tz) > lim.torque:
                message = f"limit: torque {math.hypot(tx, ty, tz):.2f} Nm > {lim.torque:g} Nm"
            elif lim.velocity is not None and math.hypot(*twist[:3].tolist()) > lim.velocity:
                message = (f"limit: velocity {math.hypot(*twist[:3].tolist()) * 1e3:.1f} mm/s > "
                           f"{lim.velocity * 1e3:g} mm/s")
            elif lim.time is not None and net_time > lim.time:
                message = f"limit: time {lim.time:g} s"
            elif lim.workspace is not None:
                low, high = lim.workspace
                if any(tcp.p[i] < low[i] or tcp.p[i] > high[i] for i in range(3)):
                    message = "limit: workspace (tcp at " + ", ".join(f"{v * 1e3:.1f}" for v in tcp.p) + " mm)"
            if message is None and frame is self.stack[0] and lim.time is None and net_time > DEFAULT_TIME_LIMIT_S:
                message = f"limit: time {DEFAULT_TIME_LIMIT_S:g} s (the default; set `limits {{ time Q }}`)"
            if message:
                self._end("failure", message)
                return True
        return False

    def _action_columns(self):
        learned = self.prim.model.learned_axes
        action = self.stack[-1].skill.signals.action
        return [action[axis] if axis in learned else math.nan for axis in self.learned_columns]
