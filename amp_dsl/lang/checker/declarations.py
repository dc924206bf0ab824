"""Skill-level declarations: names, world, params, frames, signals, limits, randomize, verify."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Optional, Union

from amp_dsl.lang import files, nesting
from amp_dsl.lang import model as m
from amp_dsl.lang import nodes as n
from amp_dsl.lang.checker.expressions import (
    BOOL,
    BUILTIN_FRAMES,
    ERR,
    ERROR,
    NUM,
    Context,
    ExpressionChecker,
    Info,
)
from amp_dsl.lang.diagnostics import Reporter, did_you_mean, one_of
from amp_dsl.lang.units import (
    ANGLE,
    AXES,
    DIMENSIONLESS,
    FORCE,
    LENGTH,
    LINEAR_AXES,
    LINEAR_VELOCITY,
    TIME,
    TORQUE,
    example_unit,
)
from amp_dsl.lang.worlds import WORLDS, WorldFileError, WorldSpec, read_world_file

if TYPE_CHECKING:
    from amp_dsl.lang.checker.skill import SkillChecker

RESERVED_STATES = ("success", "failure")
#: built-ins a declaration would silently shadow: a param or signal named like a built-in read alone could
#: not be read, and a frame named like a sensor would turn every `force.z` into a frame coordinate
BUILTIN_NAMES = {"time": "the primitive's clock", "steps": "the decisions taken", "pi": "the constant",
                 "contact_force_n": "the ground-truth contact force", "true": "a truth value",
                 "false": "a truth value"}
SENSOR_NAMES = {"force": "a sensor", "torque": "a sensor", "pose": "a sensor", "velocity": "a sensor"}


def collect_names(ck: "SkillChecker") -> None:
    """E010: names are unique across primitives, calls, frames, signals, params, trajectories."""
    seen: dict[str, n.Ident] = {}
    for item in ck.skill.items:
        ident = None
        if isinstance(item, (n.Primitive, n.CallState, n.FrameDecl, n.Signal, n.Param, n.Trajectory)):
            ident = item.name
        if ident is None:
            continue
        if ident.name in RESERVED_STATES:
            ck.r.report("E010", ident.span, f"`{ident.name}` is reserved for the terminal state; choose another name")
            continue
        if ident.name in BUILTIN_FRAMES and isinstance(item, n.FrameDecl):
            ck.r.report("E010", ident.span, f"`{ident.name}` is a built-in frame; choose another name")
            continue
        builtin = (BUILTIN_NAMES if isinstance(item, (n.Signal, n.Param)) else
                   SENSOR_NAMES if isinstance(item, n.FrameDecl) else {}).get(ident.name)
        if builtin is not None:
            ck.r.report("E010", ident.span, f"`{ident.name}` is a built-in name ({builtin}), which expressions "
                        "would read instead; choose another name")
            ck.duplicates.add(id(item))
            continue
        if ident.name in seen:
            first = seen[ident.name]
            ck.r.report("E010", ident.span, f"`{ident.name}` is already declared on line {first.span.line}")
            ck.duplicates.add(id(item))
            continue
        seen[ident.name] = ident
    for kind in (n.WorldBuiltin, n.StartDecl, n.Limits, n.Randomize, n.Defaults, n.Verify):
        found = [i for i in ck.skill.items if isinstance(i, kind) or (kind is n.WorldBuiltin and isinstance(i, n.WorldFile))]
        for extra in found[1:]:
            ck.r.report("E010", extra.span, f"only one `{_keyword(extra)}` per skill (the first is on line {found[0].span.line})")


def _keyword(item) -> str:
    return {n.WorldBuiltin: "world", n.WorldFile: "world", n.StartDecl: "start", n.Limits: "limits",
            n.Randomize: "randomize", n.Defaults: "defaults", n.Verify: "verify"}[type(item)]


# ---- world ----------------------------------------------------------------------


def check_world(ck: "SkillChecker") -> None:
    worlds = [i for i in ck.skill.items if isinstance(i, (n.WorldBuiltin, n.WorldFile))]
    if not worlds:
        ck.r.report("E060", ck.skill.name.span, "the skill names no world; add e.g. `world peg_in_hole`")
        return
    item = worlds[0]
    if isinstance(item, n.WorldFile):
        try:
            world_file = read_world_file(ck.base_dir / item.path, item.path)
        except WorldFileError as error:
            ck.r.report(error.code, item.path_span, str(error))
            return
        spec = WORLDS[world_file.extends]
        objects = {o: spec.objects[o] + tuple(world_file.sites.get(o, {})) for o in spec.objects}
        ck.world_spec = WorldSpec(spec.name, spec.scene, spec.params, objects, extends=spec.name)
        values = _world_file_params(ck, item, spec, world_file.params)
        ck.world = m.World.make(name=spec.name, params=values, file=str(item.path), sites=world_file.sites)
        return
    spec = WORLDS.get(item.name.name)
    if spec is None:
        ck.r.report("E060", item.name.span, f"unknown world `{item.name.name}`" + did_you_mean(item.name.name, WORLDS)
                    + f"; built-in worlds are {one_of(WORLDS)}")
        return
    ck.world_spec = spec
    values = {k: p.default for k, p in spec.params.items()}
    given: set[str] = set()
    for kw in item.args:
        if kw.name.name in given:
            ck.r.report("E010", kw.name.span, f"world parameter `{kw.name.name}` is given twice")
            continue
        given.add(kw.name.name)
        param = spec.params.get(kw.name.name)
        if param is None:
            ck.r.report("E060", kw.name.span, f"world `{spec.name}` has no parameter `{kw.name.name}`"
                        + did_you_mean(kw.name.name, spec.params) + f"; its parameters are {one_of(spec.params)}")
            continue
        declared = _declared(ck, kw.value)
        if declared is not None:  # the world is built before the skill's params and signals are read
            kind, name = declared
            ck.scope.used.add(name)
            ck.r.report("E031", kw.value.span, f"world parameter `{kw.name.name}` takes a constant, not the {kind} "
                        f"`{name}`: the world is built before the skill's params are read; write the value")
            continue
        value = _param_value(ck.expr, kw.value, param, f"world parameter `{kw.name.name}`")
        if value is not None:
            values[kw.name.name] = value
    ck.world = m.World.make(name=spec.name, params=values)


def _declared(ck: "SkillChecker", node: n.Expr) -> Optional[tuple[str, str]]:
    """(`param` or `signal`, name) if `node` is the name of a param or signal the skill declares."""
    if not isinstance(node, n.Name) or len(node.parts) != 1:
        return None
    for item in ck.skill.items:
        if isinstance(item, (n.Param, n.Signal)) and item.name.name == node.parts[0]:
            return ("param" if isinstance(item, n.Param) else "signal"), node.parts[0]
    return None


def _param_value(expr: ExpressionChecker, node: n.Expr, param, what: str) -> Optional[Union[float, bool]]:
    """A world parameter's value: a boolean, or a constant of its dimension within its range (E060)."""
    info = expr.check(node, Context())
    if info.type == ERROR:
        return None
    if param.is_bool:
        if info.type != BOOL or info.const is None:
            expr.r.report("E031", node.span, f"{what} is `true` or `false`")
            return None
        return bool(info.const)
    if not expr.expect_dim(node, info, param.dim, "E030", what):
        return None
    value = expr.constant(node, info, what)
    if value is not None and not param.in_range(value):
        expr.r.report("E060", node.span, f"{what} = `{expr.text(node)}` lies outside {param.range_text}, the "
                      "range in which the scene is physically meaningful; choose a value in that range")
        return None
    return value


def _world_file_params(ck, item: n.WorldFile, spec: WorldSpec, params: dict) -> dict:
    """The parameter values of a world file; each finding is reported at the `world "FILE"` path."""
    from amp_dsl.lang.parser import parse_expression

    values = {k: p.default for k, p in spec.params.items()}
    for key, raw in params.items():
        param = spec.params.get(key)
        if param is None:
            ck.r.report("E060", item.path_span, f"world file sets unknown parameter `{key}` of `{spec.name}`"
                        + did_you_mean(key, spec.params))
            continue
        if isinstance(raw, bool) and param.is_bool:
            values[key] = raw
            continue
        node = parse_expression(str(raw).lower() if isinstance(raw, bool) else str(raw))
        if node is None:
            ck.r.report("E060", item.path_span, f"world file: `{key} = {raw!r}` is not a quantity")
            continue
        local = ExpressionChecker(Reporter(ck.path), ck.scope)
        value = _param_value(local, node, param, f"world parameter `{key}` (in the world file)")
        for found in local.r.diagnostics:  # the spans are those of the file's text, not of the skill
            ck.r.report(found.code, item.path_span, found.message)
        if value is not None:
            values[key] = value
    return values


# ---- params, frames, signals -------------------------------------------------------


def check_params(ck: "SkillChecker") -> None:
    """Params are constants that may read other params, declared before or after them (each is checked
    after those it reads; one defined through itself is E011); `--set` overrides apply."""
    decls: dict[str, n.Param] = {}
    for item in ck.skill.items:
        if isinstance(item, n.Param):
            decls.setdefault(item.name.name, item)  # a second one of a name is E010, elsewhere
    circular: dict[str, Info] = {}
    order = _dependency_order(ck, decls, circular, "param")
    ck.scope.params.update(dict.fromkeys(circular, ERR))  # reported once, where the cycle closes
    for name in order:
        item = decls[name]
        if name in circular:
            ck.expr.check(item.value, Context())  # marks what it reads as used
            continue
        override = ck.overrides.get(item.name.name)
        info = ck.expr.check(item.value, Context())
        if info.type == ERROR:
            ck.scope.params[item.name.name] = ERR  # known, so that its uses do not report again
            continue
        if info.type == BOOL or info.const is None or isinstance(info.const, bool):
            ck.r.report("E031", item.value.span, f"param `{item.name.name}` must be a constant quantity "
                        "(numbers with units and other params)")
            ck.scope.params[item.name.name] = ERR
            continue
        value, dim = float(info.const), info.dim
        if override is not None:
            value = override.apply(ck, item, dim, value)
        ck.scope.params[item.name.name] = Info(NUM, m.Const.make(value=value), dim, const=value)
        ck.params[item.name.name] = m.Param.make(name=item.name.name, value=value, unit=dim.si_unit(), span=item.span)
    ck.params = {name: ck.params[name] for name in decls if name in ck.params}  # as written
    for name, override in ck.overrides.items():
        if name not in ck.params:
            override.unknown(ck, name, list(ck.params))


def place_param_misreads(ck: "SkillChecker") -> None:
    """A param every read of which wants one other dimension (`param contact = 2 mm` read as a force
    everywhere) is wrong where it is declared: one E030 there, naming the reads, instead of one at each."""
    declared = {}
    for item in ck.skill.items:
        if isinstance(item, n.Param):
            declared[item.name.name] = None if item.name.name in declared else item  # twice: E010 already
    for name, misreads in ck.expr.param_misreads.items():
        item, wanted, reads = declared.get(name), {dim for dim, _, _ in misreads}, {at for _, at, _ in misreads}
        if item is None or name in ck.overrides or len(wanted) != 1 or ck.expr.param_reads.get(name, set()) - reads:
            continue
        wrong = {id(d) for _, _, d in misreads}
        ck.r.diagnostics = [d for d in ck.r.diagnostics if id(d) not in wrong]
        dim, info = wanted.pop(), ck.scope.params[name]
        lines = sorted({span.line for span in reads})
        where = f"line {lines[0]}" if len(lines) == 1 else "lines " + ", ".join(map(str, lines))
        example = (f"`{item.value.text} {example_unit(dim)}`" if isinstance(item.value, n.Number)
                   else f"a value in {example_unit(dim)}")
        ck.r.report("E030", item.value.span, f"param `{name}` is {info.dim.describe()} (`{ck.expr.text(item.value)}`), "
                    f"but {where} read it as {dim.describe()}; if it is meant as one, write e.g. {example}")


def check_frames(ck: "SkillChecker") -> None:
    decls = {i.name.name: i for i in ck.skill.items if isinstance(i, n.FrameDecl)}
    objects = ck.world_spec.objects if ck.world_spec else {}
    privileged: dict[str, bool] = {}

    def resolve(name: str, trail: tuple[str, ...]) -> Optional[bool]:
        if name in privileged:
            return privileged[name]
        decl = decls[name]
        ref = decl.ref
        result: Optional[bool] = False
        if ref.kind == "frame":
            target = ref.name.name
            if target in BUILTIN_FRAMES:
                result = False
            elif target in decls:
                if target in trail:
                    ck.r.report("E011", ref.name.span, f"frame `{name}` is defined through itself ("
                                + " -> ".join(trail + (target,)) + ")")
                    result = None
                else:
                    ck.scope.used.add(target)
                    result = resolve(target, trail + (target,))
            else:
                names = list(decls) + list(BUILTIN_FRAMES)
                ck.r.report("E011", ref.name.span, f"unknown frame `{target}`" + did_you_mean(target, names)
                            + "; use `object OBJ.SITE` for a world object")
                result = None
        else:
            obj = ref.name.name
            if ck.world_spec is not None and obj not in objects:
                ck.r.report("E060", ref.name.span, f"world `{ck.world_spec.name}` has no object `{obj}`"
                            + did_you_mean(obj, objects) + f"; its objects are {one_of(objects)}")
                result = None
            elif ref.site is not None and ck.world_spec is not None and ref.site.name not in objects[obj]:
                ck.r.report("E060", ref.site.span, f"object `{obj}` has no site `{ref.site.name}`"
                            + did_you_mean(ref.site.name, objects[obj]) + f"; its sites are {one_of(objects[obj])}")
                result = None
            else:
                result = ref.kind == "truth"
        privileged[name] = result
        return result

    for name, decl in decls.items():
        flag = resolve(name, (name,))
        offset = _triple(ck, decl.offset, LENGTH, "an offset") if decl.offset else (0.0, 0.0, 0.0)
        rotate = _triple(ck, decl.rotate, ANGLE, "a rotation") if decl.rotate else (0.0, 0.0, 0.0)
        if flag is None or offset is None or rotate is None:
            ck.scope.frames[name] = False
            continue
        ck.scope.frames[name] = flag
        ref = decl.ref
        if ref.kind == "frame":
            target = ref.name.name
            kind = target if target in BUILTIN_FRAMES else "frame"
            parent = None if target in BUILTIN_FRAMES else target
            ck.frames[name] = m.Frame.make(name=name, ref=kind, parent=parent, offset=offset, rotate=rotate, span=decl.span)
        else:
            ck.frames[name] = m.Frame.make(name=name, ref=ref.kind, object=ref.name.name,
                                      site=ref.site.name if ref.site else None,
                                      offset=offset, rotate=rotate, span=decl.span)


def frame_root(ck: "SkillChecker", name: str) -> str:
    """The built-in frame or reference kind a frame is ultimately built on."""
    root = root_frame(ck, name)
    return root.ref if isinstance(root, m.Frame) else root


def root_frame(ck: "SkillChecker", name: str) -> Union[m.Frame, str]:
    """The declared frame a frame is ultimately built on (not on another declared frame), or the name of
    the built-in frame (or the unknown name) at the end of its chain."""
    seen = set()
    while name in ck.frames and name not in seen:
        seen.add(name)
        frame = ck.frames[name]
        if frame.ref != "frame":
            return frame
        name = frame.parent
    return name


def _triple(ck, triple: n.Triple, dim, what: str) -> Optional[tuple[float, float, float]]:
    values = [ck.expr.quantity(node, dim, what) for node in triple.items]
    return None if None in values else tuple(values)


def prepare_signals(ck: "SkillChecker") -> None:
    """Check every signal after the signals it reads, so that a long chain of signals costs no recursion.

    A signal defined through itself is E011 at the signal where the cycle closes.
    """
    decls = {i.name.name: i for i in ck.skill.items if isinstance(i, n.Signal)}
    ck.scope.signal_names = set(decls)
    done: dict[str, Info] = {}

    def resolve(name: str, use: Optional[n.Name]) -> Optional[Info]:
        return done.get(name)  # every signal a signal reads is checked before it

    ck.scope.signal_resolver = resolve
    for name in _dependency_order(ck, decls, done, "signal"):
        info = ck.expr.check(decls[name].value, Context(privileged_ok=True))  # also marks what it reads as used
        if name in done:
            continue  # defined through itself, already reported
        done[name] = info
        if info.type != ERROR:
            ck.signals[name] = m.Signal.make(name=name, value=ck.expr.checked(decls[name].value, info))


def _dependency_order(ck: "SkillChecker", decls: dict, done: dict[str, Info], what: str) -> list[str]:
    """Declarations (signals or params) in an order where each comes after those it reads (depth-first,
    iterative); cycles get E011. One where a cycle closes is entered in `done` as an error."""
    reads = {name: [r for r in dict.fromkeys(nesting.names(d.value)) if r in decls] for name, d in decls.items()}
    order: list[str] = []
    state: dict[str, str] = {}  # "active" while on the path, "done" once placed
    for first in decls:
        if first in state:
            continue
        path, todo = [first], [iter(reads[first])]
        state[first] = "active"
        while todo:
            nxt = next(todo[-1], None)
            if nxt is None:
                todo.pop()
                name = path.pop()
                state[name] = "done"
                order.append(name)
            elif state.get(nxt) == "active":
                chain = path[path.index(nxt):] + [nxt]
                ck.r.report("E011", decls[nxt].name.span, f"{what} `{nxt}` is defined through itself ("
                            + " -> ".join(chain) + ")")
                done[nxt] = Info(ERROR)
            elif nxt not in state:
                state[nxt] = "active"
                path.append(nxt)
                todo.append(iter(reads[nxt]))
    return order


# ---- limits, randomize, verify ------------------------------------------------------------


_LIMIT_DIMS = {"force": FORCE, "torque": TORQUE, "velocity": LINEAR_VELOCITY, "time": TIME}


def check_limits(ck: "SkillChecker") -> None:
    """The skill's limits as written; W108 when it gives none (set-points are then judged by the defaults)."""
    blocks = [i for i in ck.skill.items if isinstance(i, n.Limits)]
    if not any(block.entries for block in blocks):
        defaults = m.Limits.make().with_defaults()
        ck.r.report("W108", ck.skill.name.span, f"skill `{ck.skill.name.name}` has no `limits` block, so only "
                    f"the defaults of a collaborative cell bound it (force {defaults.force:g} N, torque "
                    f"{defaults.torque:g} Nm, velocity {defaults.velocity * 1e3:g} mm/s, time {defaults.time:g} s); "
                    "add e.g. `limits { force 30 N  velocity 100 mm/s  time 20 s }` with what this skill may do")
    values: dict = {}
    for block in blocks:
        for entry in block.entries:
            key = entry.kind if isinstance(entry, n.Limit) else "workspace"
            if key in values:
                ck.r.report("E010", entry.span, f"limit `{key}` is given twice")
                continue
            if isinstance(entry, n.WorkspaceLimit):
                low = _triple(ck, entry.low, LENGTH, "a workspace corner")
                high = _triple(ck, entry.high, LENGTH, "a workspace corner")
                if low and high:
                    if any(lo >= hi for lo, hi in zip(low, high)):
                        ck.r.report("E023", entry.span, "the workspace's first corner must be below the second "
                                    "on every axis")
                    else:
                        values["workspace"] = (low, high)
                        ck.limit_spans["workspace"] = entry.span
                continue
            what = f"the `{entry.kind}` limit"
            value = ck.expr.quantity(entry.value, _LIMIT_DIMS[entry.kind], what)
            if value is not None and value <= 0:
                ck.r.report("E023", entry.value.span, f"{what} must be positive")
            elif value is not None:
                values[entry.kind] = value
                ck.limit_spans[entry.kind] = entry.value.span
    ck.limits = m.Limits.make(**values)


def randomize_target(ck: "SkillChecker", target: n.Dotted) -> Optional[tuple]:
    """(scope, object, axis) of a randomize target, or report E061."""
    parts = target.parts
    objects = ck.world_spec.objects if ck.world_spec else {}
    axis = parts[-1]
    if parts[0] == "start" and len(parts) == 2 and axis in AXES:
        return "start", None, axis
    if parts[0] in objects and len(parts) == 2 and axis in AXES:
        return "object", parts[0], axis
    if parts[0] in objects and len(parts) == 3 and parts[1] == "estimate" and axis in AXES:
        return "estimate", parts[0], axis
    choices = ["start.x"] + [f"{o}.x" for o in objects] + [f"{o}.estimate.x" for o in objects]
    if ck.world_spec is None:
        return None
    ck.r.report("E061", target.span, f"unknown randomize target `{target.dotted}`" + did_you_mean(target.dotted, choices)
                + "; targets are `start.AXIS`, `OBJ.AXIS` or `OBJ.estimate.AXIS` with OBJ one of "
                + one_of(objects) + " and AXIS one of x y z a b c")
    return None


def check_randomize(ck: "SkillChecker") -> None:
    seen: dict[str, n.RandomEntry] = {}
    for block in (i for i in ck.skill.items if isinstance(i, n.Randomize)):
        for entry in block.entries:
            resolved = randomize_target(ck, entry.target)
            if resolved is None:
                continue
            scope, obj, axis = resolved
            key = entry.target.dotted
            if key in seen:
                ck.r.report("E010", entry.target.span, f"`{key}` is randomized twice (first on line {seen[key].span.line})")
                continue
            seen[key] = entry
            dim = LENGTH if axis in LINEAR_AXES else ANGLE
            if len(entry.args) != 2:
                ck.r.report("E032", entry.span, f"`{entry.distribution}` takes two arguments, got {len(entry.args)}")
                continue
            args = [ck.expr.quantity(node, dim, f"a randomization of `{key}`") for node in entry.args]
            if None in args:
                continue
            if entry.distribution == "normal" and args[1] < 0:
                ck.r.report("E023", entry.args[1].span, "a standard deviation cannot be negative")
                continue
            if entry.distribution == "uniform" and args[0] > args[1]:
                ck.r.report("E023", entry.span, "`uniform(LOW, HIGH)` needs LOW <= HIGH")
                continue
            ck.randomize.append(m.RandomEntry.make(target=key, scope=scope, object=obj, axis=axis,
                                              distribution=entry.distribution, args=tuple(args), span=entry.span))


_VERIFY_DIMS = {"runs": DIMENSIONLESS, "success": DIMENSIONLESS, "duration": TIME, "peak_force": FORCE}


#: the most runs a verify block asks for: one episode seed each, and seeds are 0 to 2**32 - 1
MAX_RUNS = 2**32


def check_verify(ck: "SkillChecker") -> None:
    blocks = [i for i in ck.skill.items if isinstance(i, n.Verify)]
    if not blocks:
        return
    values: dict = {}
    given: set[str] = set()
    for item in blocks[0].items:
        if item.kind in given:
            ck.r.report("E010", item.span, f"verify `{item.kind}` is given twice")
            continue
        given.add(item.kind)
        value = ck.expr.quantity(item.value, _VERIFY_DIMS[item.kind], f"verify `{item.kind}`")
        if value is None:
            continue
        if item.kind == "runs" and not (1 <= value <= MAX_RUNS and value == int(value)):
            ck.r.report("E023", item.value.span, f"`runs` must be a whole number from 1 to {MAX_RUNS}")
            continue
        if item.kind == "success" and not 0 <= value <= 1:
            ck.r.report("E023", item.value.span, "`success` is a fraction between 0% and 100%")
            continue
        if item.kind in ("duration", "peak_force") and value <= 0:
            ck.r.report("E023", item.value.span, f"verify `{item.kind}` must be positive")
            continue
        values[item.kind] = int(value) if item.kind == "runs" else value
    ck.verify = m.Verify.make(span=blocks[0].span, **values)


def skill_dir(path: str) -> Path:
    """The folder paths in the skill are relative to (the current one for text without a file)."""
    if path.startswith("<"):
        return Path.cwd()
    try:
        return files.resolved(Path(path)).parent
    except files.FileProblem:
        return Path(path).absolute().parent
