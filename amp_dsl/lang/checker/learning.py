"""The `learn` block of an adaptive primitive (E040-E043, W107)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Optional

from amp_dsl.lang import model as m
from amp_dsl.lang import nodes as n
from amp_dsl.lang.algorithms import ALGORITHMS, OFF_POLICY, ON_POLICY
from amp_dsl.lang.checker.declarations import randomize_target
from amp_dsl.lang.checker.expressions import BOOL, ERROR, NUM, Context
from amp_dsl.lang.diagnostics import did_you_mean, one_of
from amp_dsl.lang.files import same_file
from amp_dsl.lang.hyperparameters import HYPERPARAMETERS
from amp_dsl.lang.units import ANGLE, DIMENSIONLESS, FREQUENCY, LENGTH, LINEAR_AXES
from amp_dsl.lang.worlds import CONTROL_RATE_HZ

if TYPE_CHECKING:
    from amp_dsl.lang.checker.skill import SkillChecker

DEFAULT_ALGORITHM = "ppo"
DEFAULT_RATE_HZ = 10.0
DEFAULT_EPISODES = 500
DEFAULT_HORIZON = 100
POLICY_EXTENSION = "safetensors"


OFF_POLICY_NAMES = tuple(name for name, spec in ALGORITHMS.items() if spec.family == OFF_POLICY)


def _count(ck, node: n.Expr, what: str) -> Optional[int]:
    value = ck.expr.quantity(node, DIMENSIONLESS, what)
    if value is None:
        return None
    if value < 1 or value != int(value):
        ck.r.report("E023", node.span, f"{what} must be a whole number of at least 1")
        return None
    return int(value)


def _reward(ck, node: n.Expr, ctx: Context, what: str) -> Optional[m.Expression]:
    info = ck.expr.check(node, ctx)
    if info.type == ERROR or not ck.expr.expect_num(node, info, what):
        return None
    if not info.dim.is_dimensionless:
        ck.r.report("E030", node.span, f"{what} must be a plain number, but it is {info.dim.describe()}; "
                    "divide by a unit, e.g. `-depth / 1 mm`")
        return None
    return ck.expr.checked(node, info)


def check_learn(ck: "SkillChecker", prim: n.Primitive, learn: n.Learn, ctx: Context,
                transitions: list[n.Transition]) -> Optional[m.Learn]:
    ok = True
    privileged = Context(privileged_ok=True, learned_axes=ctx.learned_axes, in_adaptive=True)
    values: dict = {}
    observe: list[m.Expression] = []
    seen: dict[str, n.Node] = {}
    for item in learn.items:
        key = _key(item)
        if key != "observe" and key in seen:
            ck.r.report("E010", item.span, f"`{key}` is given twice in this learn block (first on line "
                        f"{seen[key].span.line})")
            ok = False
            continue
        seen[key] = item
        if isinstance(item, n.LearnAlgorithm):
            name = item.name.name
            if name not in ALGORITHMS:
                ck.r.report("E040", item.name.span, f"unknown algorithm `{name}`" + did_you_mean(name, ALGORITHMS)
                            + f"; choose one of {one_of(ALGORITHMS)}")
                ok = False
            values["algorithm"] = name
        elif isinstance(item, n.LearnObserve):
            for node in item.values:
                info = ck.expr.check(node, ctx)
                if info.type == ERROR:
                    ok = False
                elif info.type != NUM:
                    ck.r.report("E043", node.span, f"an observation must be a number, but `{_text(node)}` is a condition")
                    ok = False
                else:
                    observe.append(ck.expr.checked(node, info))
        elif isinstance(item, n.LearnReward):
            what = "the reward" if item.event is None else f"the reward on {item.event}"
            expr = _reward(ck, item.value, privileged, what)
            ok = ok and expr is not None
            values["reward" if item.event is None else f"reward_{item.event}"] = expr
        elif isinstance(item, n.LearnValue) and item.key == "rate":
            rate = ck.expr.quantity(item.value, FREQUENCY, "the decision rate")
            if rate is not None and rate <= 0:
                ck.r.report("E023", item.value.span, "the decision rate must be positive")
            elif rate is not None and rate > CONTROL_RATE_HZ:
                ck.r.report("E023", item.value.span, f"the decision rate of {rate:g} Hz is above the control rate "
                            f"of {CONTROL_RATE_HZ:g} Hz; decide at most once per control tick")
            elif rate is not None:
                values["rate"], values["rate_span"] = rate, item.value.span
        elif isinstance(item, n.LearnValue) and item.key == "episodes":
            values["episodes"] = _count(ck, item.value, "`episodes`")
        elif isinstance(item, n.LearnValue) and item.key == "success":
            info = ck.expr.check(item.value, privileged)
            if info.type != ERROR and ck.expr.expect_bool(item.value, info, "the success predicate"):
                values["success"] = ck.expr.checked(item.value, info)
            else:
                ok = False
        elif isinstance(item, n.LearnHorizon):
            values["horizon"] = _count(ck, item.value, "`horizon`")
            values["horizon_fixed"] = item.fixed
        elif isinstance(item, n.LearnNoise):
            values["noise"] = _noise(ck, item)
        elif isinstance(item, n.LearnCurriculum):
            values["curriculum"] = _curriculum(ck, item)
        elif isinstance(item, n.LearnHyper):
            pass  # needs the algorithm; checked below
        elif isinstance(item, n.LearnPolicy):
            values["policy"] = _policy(ck, item, _default_policy(ck, prim))
            ok = ok and values["policy"] is not None
    algorithm = values.get("algorithm", DEFAULT_ALGORITHM)
    hyper, net, normalize = _hyper(ck, seen.get("hyper"), algorithm)
    if "noise" in seen and algorithm in ALGORITHMS and ALGORITHMS[algorithm].family == ON_POLICY:
        ck.r.report("E041", seen["noise"].span, f"`noise` is action noise for the off-policy algorithms "
                    f"({one_of(OFF_POLICY_NAMES)}); `{algorithm}` explores with its own policy's spread")
        ok = False
    if not observe and "observe" not in seen:
        ck.r.report("E043", learn.span, "the learn block has no `observe` line; list what the policy sees, "
                    "e.g. `observe force.x, force.y, pose.z`", about=())
        ok = False
    if "reward" not in seen:
        ck.r.report("E042", learn.span, "the learn block has no `reward`; add e.g. `reward -depth / 1 mm`", about=())
        ok = False
    if "success" not in seen:
        ck.r.report("W107", learn.span, "the learn block has no `success` predicate, so training and `eval` "
                    "cannot count successes; add e.g. `success depth < 0.5 mm`", about=())
    if not ok or any(values.get(k, 0) is None for k in ("episodes", "horizon", "noise", "curriculum", "reward")):
        return None
    rate = values.get("rate", DEFAULT_RATE_HZ)
    horizon = values.get("horizon") or _default_horizon(ck, transitions, rate)
    policy = values.get("policy") or _default_policy(ck, prim)
    return m.Learn.make(
        algorithm=algorithm, observe=tuple(observe), reward=values["reward"],
        reward_success=values.get("reward_success"), reward_failure=values.get("reward_failure"),
        reward_end=values.get("reward_end"), rate=rate, horizon=horizon,
        horizon_fixed=values.get("horizon_fixed", False), episodes=values.get("episodes") or DEFAULT_EPISODES,
        success=values.get("success"), noise=values.get("noise"), curriculum=values.get("curriculum"),
        hyper=hyper, net=net, normalize=normalize, policy=policy, span=learn.span, rate_span=values.get("rate_span"),
    )


def _policy(ck, item: n.LearnPolicy, default: str) -> Optional[str]:
    """The policy path as written, or E041 when it cannot hold a policy file."""
    path = ck.base_dir / item.path
    if item.path.endswith(".mpnet"):
        problem = "names a skill file"
    elif path.is_dir():
        problem = "is a folder"
    elif not item.path.endswith("." + POLICY_EXTENSION):
        problem = f"does not end in `.{POLICY_EXTENSION}`"
    elif not ck.path.startswith("<") and same_file(path, Path(ck.path)):
        problem = "is this skill file itself"
    else:
        return item.path
    ck.r.report("E041", item.path_span, f"the policy path `{item.path}` {problem}; name a file ending in "
                f"`.{POLICY_EXTENSION}`, e.g. `policy \"{default}\"`")
    return None


def _default_policy(ck, prim: n.Primitive) -> str:
    return f"policies/{ck.skill.name.name}.{prim.name.name}.{POLICY_EXTENSION}"


def _key(item) -> str:
    if isinstance(item, n.LearnReward):
        return "reward" if item.event is None else f"reward on {item.event}"
    if isinstance(item, n.LearnValue):
        return item.key
    return type(item).__name__.removeprefix("Learn").lower()


def _text(node) -> str:
    from amp_dsl.lang.printer import expression
    return expression(node)


def _default_horizon(ck, transitions: list[n.Transition], rate: float) -> int:
    """Enough decisions to reach the primitive's shortest timeout, else DEFAULT_HORIZON."""
    timeouts = []
    for t in transitions:
        if t.kind == "timeout":
            info = ck.expr.check(t.condition, Context())
            if info.const is not None:
                timeouts.append(float(info.const))
    decisions = min(timeouts) * rate if timeouts else math.inf
    return max(1, math.ceil(decisions)) if math.isfinite(decisions) else DEFAULT_HORIZON  # 1e308 s: none


def _noise(ck, item: n.LearnNoise) -> Optional[m.Noise]:
    allowed = ("std",) if item.kind == "gaussian" else ("theta", "sigma")
    got = {}
    for kw in item.args:
        if kw.name.name in got:
            ck.r.report("E010", kw.name.span, f"noise `{kw.name.name}` is given twice")
            return None
        if kw.name.name not in allowed:
            ck.r.report("E032", kw.name.span, f"`{item.kind}` takes {one_of(allowed)}, not `{kw.name.name}`")
            return None
        value = ck.expr.quantity(kw.value, DIMENSIONLESS, f"noise `{kw.name.name}`")
        if value is None:
            return None
        if value < 0:
            ck.r.report("E023", kw.value.span, f"noise `{kw.name.name}` cannot be negative")
            return None
        got[kw.name.name] = value
    missing = [a for a in allowed if a not in got]
    if missing:
        ck.r.report("E032", item.span, f"`{item.kind}` needs {one_of(missing)}")
        return None
    schedule = _noise_schedule(ck, item)
    if schedule is None:
        return None
    if item.kind == "gaussian":
        return m.Noise.make(kind="gaussian", std=got["std"], **schedule)
    return m.Noise.make(kind="ornstein_uhlenbeck", std=got["sigma"], theta=got["theta"], **schedule)


def _noise_schedule(ck, item: n.LearnNoise) -> Optional[dict]:
    """`scale K` (above 0) and `decay to F over N steps` (F at least 0, N a whole number)."""
    schedule: dict = {}
    if item.scale is not None:
        scale = ck.expr.quantity(item.scale.value, DIMENSIONLESS, "the noise's `scale`")
        if scale is None:
            return None
        if scale <= 0:
            ck.r.report("E023", item.scale.value.span, "the noise's `scale` must be above 0; "
                        "leave `noise` out for no exploration noise")
            return None
        schedule["scale"] = scale
    if item.decay is not None:
        final = ck.expr.quantity(item.decay.final, DIMENSIONLESS, "the noise's final factor (`decay to`)")
        steps = _count(ck, item.decay.steps, "the noise's decay (`over N steps`)")
        if final is None or steps is None:
            return None
        if final < 0:
            ck.r.report("E023", item.decay.final.span, "the noise's final factor (`decay to`) cannot be negative")
            return None
        schedule |= {"final": final, "decay_steps": steps}
    return schedule


def _curriculum(ck, item: n.LearnCurriculum) -> Optional[m.Curriculum]:
    resolved = randomize_target(ck, item.target)
    if resolved is None:
        return None
    if item.target.dotted not in {e.target for e in ck.randomize}:
        ck.r.report("E061", item.target.span, f"the curriculum moves `{item.target.dotted}`, which the "
                    "`randomize` block does not randomize; add it there first")
        return None
    dim = LENGTH if resolved[2] in LINEAR_AXES else ANGLE
    got = []
    for node, want, what in ((item.start, dim, "`from`"), (item.stop, dim, "`to`"), (item.step, dim, "`step`"),
                             (item.raise_at, DIMENSIONLESS, "`raise when`"),
                             (item.lower_at, DIMENSIONLESS, "`lower when`")):
        value = ck.expr.quantity(node, want, f"the curriculum's {what}")
        if value is None:
            return None
        got.append(value)
    start, stop, step, raise_at, lower_at = got
    if step <= 0 or start < 0 or stop < 0:
        ck.r.report("E023", item.span, "a curriculum needs non-negative spreads and a positive step")
        return None
    if not 0 <= lower_at < raise_at <= 1:
        ck.r.report("E023", item.span, "a curriculum needs 0% <= lower < raise <= 100%")
        return None
    return m.Curriculum.make(target=item.target.dotted, start=start, stop=stop, step=step,
                        raise_at=raise_at, lower_at=lower_at)


#: SB3 arguments that a skill gives elsewhere than in `hyper`
ELSEWHERE = {
    "seed": "a training's seed is given when it runs (`amp-run train --seed N`, `amp-run sweep --seeds A-B`)",
    "total_timesteps": "the training budget is the learn block's `episodes N`",
    "action_noise": "off-policy exploration is the learn block's `noise ...` line",
    "policy_kwargs": "the hidden layers are `net = [64, 64]`",
}


def _hyper(ck, item: Optional[n.LearnHyper], algorithm: str):
    hyper: dict = {}
    net: tuple[int, ...] = (64, 64)
    normalize = True  # observations and rewards in the skill's units are rarely well scaled for a network
    if item is None:
        return hyper, net, normalize
    spec = ALGORITHMS.get(algorithm)
    allowed = spec.hyperparameters if spec else None
    seen = set()
    for entry in item.entries:
        name = entry.name.name
        if name in seen:
            ck.r.report("E010", entry.name.span, f"hyperparameter `{name}` is given twice")
            continue
        seen.add(name)
        if allowed is not None and name not in allowed:
            elsewhere = ELSEWHERE.get(name)
            ck.r.report("E041", entry.name.span, f"`{spec.class_name}` has no hyperparameter `{name}`"
                        + (f"; {elsewhere}" if elsewhere else did_you_mean(name, allowed)
                           + f"; allowed: {', '.join(sorted(allowed))}"))
            continue
        value = _hyper_value(ck, entry)
        if value is None:
            continue
        if name == "net":
            if not isinstance(value, tuple) or not value or any(v < 1 or v != int(v) for v in value):
                ck.r.report("E041", entry.value.span, "`net` is a list of layer widths (whole numbers of at "
                            "least 1), e.g. `net = [64, 64]`")
                continue
            net = tuple(int(v) for v in value)
        elif name == "normalize":
            if not isinstance(value, bool):
                ck.r.report("E041", entry.value.span, "`normalize` is `true` or `false`")
                continue
            normalize = value
        elif spec is not None and not (accepted := HYPERPARAMETERS[algorithm][name]).accepts(value):
            ck.r.report("E041", entry.value.span, f"hyperparameter `{name}` of `{spec.class_name}` takes "
                        f"{accepted.describe()}, not `{_hyper_text(entry.value)}`")
        else:
            hyper[name] = value
    return hyper, net, normalize


def _hyper_text(value) -> str:
    if isinstance(value, n.HyperString):
        return f'"{value.value}"'
    if isinstance(value, n.HyperList):
        return "[" + ", ".join(_text(v) for v in value.items) + "]"
    return _text(value)


def _hyper_value(ck, entry: n.HyperEntry):
    value = entry.value
    if isinstance(value, n.HyperString):
        return value.value
    nodes = value.items if isinstance(value, n.HyperList) else (value,)
    out = []
    for node in nodes:
        info = ck.expr.check(node, Context())
        if info.type == ERROR:
            return None
        if info.type == BOOL and info.const is not None and not isinstance(value, n.HyperList):
            return bool(info.const)
        if not ck.expr.expect_dim(node, info, DIMENSIONLESS, "E030", f"hyperparameter `{entry.name.name}`"):
            return None
        const = ck.expr.constant(node, info, f"hyperparameter `{entry.name.name}`")
        if const is None:
            return None
        out.append(const)
    return tuple(out) if isinstance(value, n.HyperList) else out[0]
