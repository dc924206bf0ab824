"""The checked net as a networkx graph (`graph --format json` is its node-link form): one node per state, one edge per transition."""

from __future__ import annotations

import json
import os
from typing import Any

import networkx as nx

from amp_dsl.lang import model as m

TERMINALS = ("success", "failure")


def _axis(cmd: m.AxisCommand) -> dict[str, Any]:
    out: dict[str, Any] = {"mode": cmd.mode, "unit": cmd.unit}
    if cmd.value is not None:
        const = cmd.value.expr
        out["value"] = float(const.value) if isinstance(const, m.Const) else None
        if not isinstance(const, m.Const):
            out["expression"] = cmd.value.text
    if cmd.trajectory is not None:
        out["trajectory"] = f"{cmd.trajectory}.{cmd.segment}"
    if cmd.learned:
        out.update(learned=True, learned_mode=cmd.learned_mode, low=cmd.low, high=cmd.high, residual=cmd.residual,
                   learned_unit=cmd.learned_unit)
    return out


def _learn(learn: m.Learn) -> dict[str, Any]:
    data = learn.model_dump(mode="json", exclude={"span", "rate_span"})
    for key in ("observe",):
        data[key] = [e.text for e in getattr(learn, key)]
    for key in ("reward", "reward_success", "reward_failure", "reward_end", "success"):
        value = getattr(learn, key)
        data[key] = value.text if value is not None else None
    return data


def _primitive(p: m.Primitive) -> dict[str, Any]:
    attrs: dict[str, Any] = {
        "kind": p.kind,
        "description": p.description,
        "frame": p.frame,
        "tracking": p.tracking,
        "axes": {axis: _axis(cmd) for axis, cmd in p.axes.items()},
        "tool": p.tool,
        "stiffness": dict(sorted(p.stiffness.items())),
        "speed": dict(sorted(p.speed.items())),
        "line": p.span.line,
    }
    if p.learn is not None:
        attrs["learn"] = _learn(p.learn)
    return attrs


def build_graph(skill: m.Skill) -> nx.MultiDiGraph:
    """A MultiDiGraph (a DiGraph that keeps parallel transitions, keyed by priority)."""
    g = nx.MultiDiGraph(
        skill=skill.name,
        world={"name": skill.world.name, "params": dict(sorted(skill.world.params.items())),
               **({"file": skill.world.file} if skill.world.file else {})},
        start=skill.start,
        params={k: {"value": p.value, "unit": p.unit} for k, p in skill.params.items()},
        frames={k: f.model_dump(mode="json", exclude={"span", "name"}) for k, f in skill.frames.items()},
        signals={k: s.value.text for k, s in skill.signals.items()},
        limits=skill.limits.model_dump(mode="json", exclude_none=True),
        randomize=[r.model_dump(mode="json", exclude={"span"}) for r in skill.randomize],
    )
    if skill.verify is not None:
        g.graph["verify"] = skill.verify.model_dump(mode="json", exclude={"span"}, exclude_none=True)
    for name, state in skill.states.items():
        if isinstance(state, m.CallState):
            used = skill.uses[name]
            file = os.path.relpath(used.file, os.path.dirname(os.path.abspath(skill.file)))
            g.add_node(name, kind="call", skill=used.name, file=file, line=state.span.line)
        else:
            g.add_node(name, **_primitive(state))
    for terminal in TERMINALS:
        g.add_node(terminal, kind="terminal")
    for name, state in skill.states.items():
        if isinstance(state, m.CallState):
            for priority, (outcome, target, reason) in enumerate(
                    (("success", state.on_success, state.success_reason),
                     ("failure", state.on_failure, state.failure_reason))):
                g.add_edge(name, target, key=priority, priority=priority, condition=f"on {outcome}",
                           reason=reason, line=state.span.line)
            continue
        for t in state.transitions:
            g.add_edge(name, t.target, key=t.priority, priority=t.priority, condition=t.condition.text,
                       reason=t.reason if t.target == "failure" else None, line=t.span.line)
    return g


def graph_data(g: nx.MultiDiGraph) -> dict[str, Any]:
    return nx.node_link_data(g, edges="edges")


def to_json(g: nx.MultiDiGraph) -> str:
    """Canonical JSON: sorted keys, nodes and edges in a stable order, SI floats."""
    data = graph_data(g)
    data["nodes"] = sorted(data["nodes"], key=lambda d: d["id"])
    data["edges"] = sorted(data["edges"], key=lambda d: (d["source"], d["priority"], d["target"]))
    return json.dumps(data, sort_keys=True, indent=2, ensure_ascii=False, allow_nan=False) + "\n"
