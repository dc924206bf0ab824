"""One run of a compiled net in its world, and the one stepping protocol that `run`, `verify` and the
learning environment share.

The tick (1 kHz, the world's physics step):

    read the robot and the wrist sensor
    fill the active primitive's signals in its task frame
    check the limits in force (the tightest of the call stack)
    update the windows; evaluate the stop conditions in order (not on the primitive's first tick);
        the first that holds fires: enter the target (its signals are filled in its own frame at once,
        so its first tick acts on the TCP measured there) or end the episode
    if an adaptive primitive's decision is due: its policy decides, or the caller does (`advance` pauses)
    compute the set-points and the controller's torques, command them, step the physics

`advance` runs ticks until the episode ends or, for the primitive named as
`focus`, until one of its decisions is due (`Event.DECISION`: answer with
`act`) or it has been left (`Event.LEFT`). `time` is the number of ticks
since the primitive started over the control rate, exactly, so `timeout 3 s`
fires on tick 3000.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from amp_dsl.lang import model as m
from amp_dsl.lang.checker.expressions import SEGMENTS
from amp_dsl.compiled import entry
from amp_dsl.runtime import compiled_ticks, kernels, tick
from amp_dsl.runtime.activation import Activation, capture_frames
from amp_dsl.runtime.conditions import NO_PROGRAMS
from amp_dsl.runtime.control import FORCE, ControlFault, HybridController, axis_speeds, taken_over_push
from amp_dsl.runtime.expressions import STAMPS, Signals
from amp_dsl.runtime.following import fit_movements, followed_path, followed_segments
from amp_dsl.runtime.limits import Bounds, bounds, describe
from amp_dsl.runtime.policy import Policy
from amp_dsl.runtime.program import AXES, DT, CompiledPrimitive, CompiledSkill, learned_columns, seconds
from amp_dsl.runtime.randomize import sample
from amp_dsl.runtime.results import ContactStatistics, EpisodeResult
from amp_dsl.runtime.setpoints import Setpoints
from amp_dsl.runtime.trace import Trace
from amp_dsl.sim.robot import REST_POSTURE
from amp_dsl.transforms import Pose, coordinates


class Event(enum.Enum):
    END = "end"             # the episode has an outcome
    DECISION = "decision"   # the focused primitive needs an action: call `act`
    LEFT = "left"           # the focused primitive was left (a stop condition fired)
    TICKS = "ticks"         # `max_ticks` ticks ran


@dataclass
class _Call:
    """A running skill on the call stack."""

    skill: CompiledSkill
    prefix: str = ""
    call: Optional[str] = None       # the caller's call state that started it


_SENSE, _DECIDE, _AWAIT, _COMMAND = range(4)
NON_FINITE = "control: non-finite torques (in `{}`)"


class Episode:
    """Episodes of one compiled net in one world; `policies` choose the actions, keyed by qualified name."""

    def __init__(self, program: CompiledSkill, world, policies: dict[str, Policy], record: bool = False,
                 observer: Optional[Callable[["Episode"], None]] = None):
        self.program = program
        self.world = world
        self.policies = policies
        self.record = record
        self.observer = observer   # called after every tick (recording)
        robot = world.robot
        self.controller = HybridController(REST_POSTURE, robot.lower, robot.upper)
        self.learned_columns = learned_columns(program)
        self.movements = fit_movements(program, world)
        self._part_offset = world.tcp_local.r @ world.part_in_tcp.p
        self.outcome: Optional[str] = None

    # ---- the protocol ------------------------------------------------------------------------------

    def reset(self, seed: int, spreads: Optional[dict[str, float]] = None) -> None:
        """Randomize (`spreads`: a curriculum's spread per randomize entry), place the robot at the nominal
        start, and enter the start state."""
        self.world.check_open()
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        model = self.program.model
        nominal = {name: obj.nominal for name, obj in self.world.objects.items()}
        true, self.believed, start = sample(model.randomize, nominal, self.rng, spreads)
        self.world.reset(true, true if self.world.start_from_truth else self.believed, start, self.rng)
        self.stack = [_Call(self.program)]
        self.bounds: Bounds = bounds([model.limits])
        self.net_tick = 0
        self.path: list[str] = []
        self.outcome = None
        self.reason: Optional[str] = None
        self.fired = None  #: the last stop condition that fired (its `text` and `line`)
        self.contacts = ContactStatistics()
        self.trace = Trace(self.learned_columns) if self.record else None
        self.left: Optional[Activation] = None
        self.follow_starts: dict[tuple[int, str], Pose] = {}   # where each trajectory's following began
        self.segment_phases: dict[int, dict[str, list]] = {}   # per skill: `TRAJ.SEGMENT` -> [phase]
        self._phase = _SENSE
        self.sensed = None  # a tick begun without Python, for `_sense_and_transition` to carry on
        self.world.robot.read_tcp()
        self.controller.at_rest()
        self._ticking = False  # the start primitive's first sample is the first tick's sensing
        self._enter(model.start)
        self._ticking = True

    def advance(self, focus: Optional[str] = None, ignore_stops: bool = False,
                max_ticks: Optional[int] = None) -> Event:
        """Run ticks until the episode ends, or (for the primitive named `focus`) a decision of it is due
        or it has been left, or `max_ticks` ticks ran. `ignore_stops`: the focused primitive's stop
        conditions are not evaluated (fixed-horizon training); limits still are."""
        if self._phase == _AWAIT:
            raise RuntimeError("a decision is pending: call act(action) first")
        self.world.check_open()
        ticks = 0
        ignore = focus if ignore_stops else None
        while self.outcome is None:
            if self._phase == _SENSE:
                ticks += compiled_ticks.run(self, ignore, math.inf if max_ticks is None else max_ticks - ticks)
                if ticks and max_ticks is not None and ticks >= max_ticks:  # they ran whole ticks, up to there
                    return Event.TICKS
                left = self._sense_and_transition(ignore)
                if self.outcome is not None:
                    break
                self._phase = _DECIDE
                if left is not None and left.name == focus:
                    self.left = left
                    return Event.LEFT
            if self._phase == _DECIDE:
                active = self.active
                learning = active.primitive.learning
                self._phase = _COMMAND
                if learning is not None and active.tick % learning.ticks_per_decision == 0:
                    if active.name == focus:
                        self._phase = _AWAIT
                        return Event.DECISION
                    seen = active.observation()
                    if not self._decide(active.policy.act(seen, self.rng), seen):
                        break
            self._command_and_step()
            self._phase = _SENSE
            ticks += 1
            if max_ticks is not None and ticks >= max_ticks and self.outcome is None:
                return Event.TICKS
        return Event.END

    def act(self, action: np.ndarray) -> None:
        """The caller's action (in [-1, 1] per learned axis) for the pending decision."""
        if self._phase != _AWAIT:
            raise RuntimeError("no decision is pending")
        self._decide(np.asarray(action, dtype=float))
        self._phase = _COMMAND

    def run(self, seed: int) -> EpisodeResult:
        self.reset(seed)
        self.advance()
        return self.result()

    @property
    def done(self) -> bool:
        return self.outcome is not None

    def result(self) -> EpisodeResult:
        c = self.contacts
        mean = [total / max(1, self.net_tick) for total in c.axis_sum]
        return EpisodeResult(self.seed, self.outcome or "failure", self.reason, seconds(self.net_tick), self.path,
                             c.peak, self.net_tick, self.trace, tuple(float(v) for v in mean),
                             tuple(float(v) for v in c.axis_peak))

    # ---- the tick ------------------------------------------------------------------------------------

    def _sense_and_transition(self, ignore: Optional[str]) -> Optional[Activation]:
        """Sense, check limits and stop conditions; the activation that was left, if one was."""
        active = self.active
        world = self.world
        sensor = world.sensor
        moving = active.moving
        s, gripper = active.signals, world.gripper
        evaluate = active.tick > 0 and active.name != ignore
        sensed, self.sensed = self.sensed, None
        if sensed is not None:  # ticks without Python ended in this tick, after its sensing or its command
            code, value, fired, finite = sensed
        else:
            finite = True
            if sensor.cursor[0] == sensor.BLOCK:
                sensor.refill()
            code, value, fired = active.sense(world.robot.link(), world.contact_sum(), not moving,
                                              seconds(self.net_tick), seconds(active.tick), float(s.steps),
                                              gripper.done, gripper.closed, evaluate and active.compiled_stops,
                                              *active.sensing)
        self._fill(active, frame_signals=moving)
        if not finite:
            self._end("failure", NON_FINITE.format(active.name))
            return None
        if code:
            self.fired = None  # a limit, not a stop condition, ended it
            self._end("failure", describe(self.bounds, code, value, world.robot.tcp_p))
            return None
        for window in s.windows:
            window.update(s)
        if active.compiled_stops:
            if fired < 0:
                return None
            self._fire(active, active.primitive.transitions[fired])
            return active
        if evaluate:
            for t in active.primitive.transitions:
                if t.condition(s):
                    self._fire(active, t)
                    return active
        return None

    def _fill(self, active: Activation, frame_signals: bool) -> None:
        """The active primitive's clocks and tool state, with `frame_signals` also its task frame (if it
        moves) and the signals in it, which `tick.sense` fills under a fixed frame."""
        s = active.signals
        if frame_signals:
            robot = self.world.robot
            if active.moving:
                before = active.task
                active.task = active.skill.frames.pose(active.primitive.model.frame,
                                                       Pose(robot.tcp_p, robot.tcp_r), self._site)
                self.controller.move_frame(active.task.r)
                active.setpoints.carry(before, active.task, active.angle_ref)
            kernels.task_signals(robot.tcp_p, robot.tcp_r, active.task.p, active.task.r, active.angle_ref,
                                 self.world.sensor.value, robot.twist, s.world_force, s.world_twist, s.task_force,
                                 s.task_velocity, s.task_pose)
        s.time, s.net_time = seconds(active.tick), seconds(self.net_tick)
        if active.setpoints.paths:
            active.setpoints.advance_phases(s.time)
        s.stamp = next(STAMPS)
        gripper = self.world.gripper
        s.tool_done, s.tool_closed = gripper.done, gripper.closed

    def _decide(self, action: np.ndarray, seen: Optional[np.ndarray] = None) -> bool:
        """Take a decision; False (the episode ended) for a non-finite observation `seen` or action."""
        active = self.active
        bad = [] if seen is None else np.flatnonzero(~np.isfinite(seen))
        if len(bad) or not np.isfinite(action).all():
            fault = (f"observe: `{active.primitive.model.learn.observe[bad[0]].text}` is {seen[bad[0]]}" if len(bad)
                     else f"policy: a non-finite action {np.asarray(action).tolist()}")
            self._end("failure", f"{fault} (in `{active.name}`)")
            return False
        action = np.clip(action, -1.0, 1.0)
        s = active.signals
        s.steps += 1
        for k, axis in enumerate(active.primitive.learning.axes):
            s.action[AXES[axis.index]] = float(action[k])
        active.setpoints.decide(action)
        return True

    def _command_and_step(self) -> None:
        active = self.active
        targets = active.setpoints
        if targets.changing:
            targets.update(active.signals)
        controller, world, robot = self.controller, self.world, self.world.robot
        try:
            if controller.needs_dynamics:
                controller.refresh(self._read_dynamics())
        except ControlFault as fault:
            self._end("failure", f"control: {fault} (in `{active.name}`)")
            return
        if not active.command(*active.commanding):
            self._end("failure", NON_FINITE.format(active.name))
            return
        robot.send(controller.tau.tolist())
        if self.trace is not None:
            self.trace.add(seconds(self.net_tick), active.name, robot.tcp_p, robot.tcp_r, active.signals.task_force,
                           active.signals.task_pose, world.contact_force, active.action_columns(self.learned_columns))
        world.step(robot.tcp_p)
        active.tick += 1
        self.net_tick += 1
        if self.observer is not None:
            self.observer(self)

    def _read_dynamics(self):
        world = self.world
        return world.robot.dynamics(self._part_offset, world.part.mass if world.gripper.closed else 0.0)

    # ---- states ----------------------------------------------------------------------------------------

    def _site(self, obj: str, site: Optional[str], truth: bool) -> Pose:
        scene_object = self.world.objects[obj]
        frame = scene_object.true_pose if truth else self.believed[obj]
        return frame if site is None else scene_object.site(site, frame)

    def _enter(self, name: str) -> None:
        """Enter state `name` of the running skill, following calls into sub-skills."""
        frame = self.stack[-1]
        while name not in ("success", "failure"):
            state = frame.skill.model.states[name]
            self.path.append(frame.prefix + name)
            if not isinstance(state, m.CallState):
                self._activate(frame, frame.skill.primitives[name])
                return
            frame = _Call(frame.skill.calls[name], f"{frame.prefix}{name}.", call=name)
            self.stack.append(frame)
            self.bounds = bounds([f.skill.model.limits for f in self.stack], [f.prefix[:-1] for f in self.stack])
            name = frame.skill.model.start
        self._leave_skill(name, None)

    def _activate(self, frame: _Call, prim: CompiledPrimitive) -> None:
        """Start a primitive from where the TCP is: frames captured and targets set at the current pose,
        its signals filled in its own task frame for this tick."""
        skill, model, world, robot = frame.skill, prim.model, self.world, self.world.robot
        tcp = Pose(robot.tcp_p.copy(), robot.tcp_r.copy())
        s = Signals(skill.learned_axes)
        s.tcp_p, s.tcp_r = robot.tcp_p, robot.tcp_r  # the robot's, overwritten in place every tick
        s.contacts = self.contacts.values  # the same, filled by the sensing every tick
        frames = capture_frames(skill, prim, s, tcp, self._site)
        task, angle_ref = s.frames[model.frame], skill.frames.references[model.frame]
        s.state["task_p"], s.state["task_r"], s.state["angle_ref"] = task.p, task.r, angle_ref
        moving = model.tracking == "moving"
        stops = prim.stops if prim.stops is not None and not moving else None  # a moving frame's signals: `_fill`
        programs = (stops or NO_PROGRAMS).arrays()  # with the compiled windows' history, this activation's own
        s.windows = [] if len(programs[-1]) else [spec.start() for spec in prim.windows]
        s.segments = self.segment_phases.setdefault(
            id(skill), {f"{name}.{segment}": [0.0] for name in skill.demonstrations for segment in SEGMENTS})
        current = coordinates(tcp.p, tcp.r, task.p, task.r, angle_ref)
        setpoints = Setpoints(prim, current, s)
        for (name, segment), axes in followed_segments(model).items():
            # re-targeted where its frame is believed now, from where the trajectory's first following began
            start = self.follow_starts.setdefault((id(skill), name), Pose(tcp.p.copy(), tcp.r.copy()))
            relative = skill.model.trajectories[name].relative_to
            plan = self.movements[(id(skill), name)].plan(start, s.frames[relative] if relative else Pose.identity())
            setpoints.follow(followed_path(plan, segment, axes, task, angle_ref, s.segments[f"{name}.{segment}"]))
        name = frame.prefix + model.name
        policy = self.policies.get(name) if prim.learning is not None else None
        if policy is not None:
            policy.reset()
        controller, sensor = self.controller, world.sensor
        controller.begin(task.r, angle_ref, prim.modes, prim.stiffness, current,
                         axis_speeds(prim.modes, prim.speeds, self.bounds.velocity),
                         np.concatenate((task.r.T @ robot.twist[:3], task.r.T @ robot.twist[3:])), prim.offset_reach)
        sensing = (sensor.noise, sensor.cursor, robot.tcp, sensor.state, self.contacts.values, s.state, frames,
                   self.bounds.packed, *programs)
        commanding = (s.state, setpoints.state, robot.tcp, controller.state, DT)
        self.active = Activation(name, skill, prim, s, setpoints, task, angle_ref, moving, policy, sensing, commanding,
                                 entry(tick.sense, *tick.SENSE_TICK_EXAMPLE, *sensing),
                                 entry(tick.command, *commanding), compiled_stops=stops is not None,
                                 programs=programs, frames=frames)
        compiled_ticks.bind(self.active, world)
        if model.tool is not None:
            world.gripper.command(model.tool == "close")
        # a force axis takes over the push the arm made on the last tick (bumpless): its target starts at the
        # stretch that pushes with it, not at the TCP, whose zero stretch let go of a press carried on
        setpoints.x += taken_over_push(controller.spring, np.asarray(current, dtype=float), prim.modes == FORCE,
                                       prim.stiffness)
        self._fill(self.active, frame_signals=True)
        if self._ticking:  # entered by a stop condition: this tick, measured in its frame, is its first sample
            self.active.sample_windows()

    def _fire(self, active: Activation, t) -> None:
        self.fired = t
        if t.target == "failure":
            self._leave_skill("failure", t.reason or f"`{active.name}`: {t.text} (line {t.line})")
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
        self.bounds = bounds([f.skill.model.limits for f in self.stack], [f.prefix[:-1] for f in self.stack])
        call = self.stack[-1].skill.model.states[frame.call]
        target = call.on_success if outcome == "success" else call.on_failure
        branch_reason = call.success_reason if outcome == "success" else call.failure_reason
        if target == "failure":
            self._leave_skill("failure", branch_reason or reason or f"`{frame.prefix[:-1]}` failed")
        elif target == "success":
            self._leave_skill("success", None)
        else:
            self._enter(target)

    def _end(self, outcome: str, reason: Optional[str]) -> None:
        """End the episode; the trace's last row is this tick, labelled with the outcome."""
        self.outcome, self.reason = outcome, reason
        if self.trace is not None and self.net_tick > 0:
            robot = self.world.robot
            self.trace.add(seconds(self.net_tick), outcome, robot.tcp_p, robot.tcp_r, self.active.signals.task_force,
                           self.active.signals.task_pose, self.world.contact_force,
                           [math.nan] * len(self.learned_columns))
