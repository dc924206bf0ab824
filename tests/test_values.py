"""Values are checked before anything runs: each case once crashed or misbehaved at run time."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from conftest import EXAMPLES

from amp_dsl.lang.checker.learning import POLICY_EXTENSION
from amp_dsl.lang.units import to_si
from amp_dsl.pipeline import check_file, check_text

LIMITS = "limits { force 50 N  time 60 s }"


def skill(primitive: str = "", world: str = "surface", declarations: str = "", learn: str = "") -> str:
    """A one-primitive skill; `learn` makes it adaptive with the given extra learn lines."""
    axes = primitive or "x, y, z: velocity 0 mm/s\n        a, b, c: velocity 0 deg/s"
    if learn:
        axes = "x, y: velocity in [-5, 5] mm/s\n        z: velocity 0 mm/s\n        a, b, c: velocity 0 deg/s"
        body = (f"        learn {{\n            observe force.x\n            reward 0\n            success time > 1 s\n"
                f"            {learn}\n        }}\n")
    else:
        body = ""
    return (f"skill s {{\n    world {world}\n    {LIMITS}\n    {declarations}\n    start p\n"
            f"    {'adaptive ' if learn else ''}primitive p {{\n        frame world fixed\n        {axes}\n"
            f"        timeout 2 s -> success\n{body}    }}\n}}\n")


def codes(text: str, path: str = "<test>") -> list[str]:
    return [d.code for d in check_text(text, path).diagnostics]


def test_the_helper_skill_checks_clean():
    assert codes(skill()) == [] and codes(skill(learn="rate 10 Hz")) == []


@pytest.mark.parametrize("hyper", [
    'learning_rate = "abc"', "n_steps = 1.5", "use_sde = 3", "learning_rate = -1", "batch_size = 1",
    "gamma = 1.5", "gae_lambda = -0.1", "clip_range = 0", "ent_coef = -1", "max_grad_norm = 0",
    "sde_sample_freq = 0", "target_kl = 0", "n_epochs = 0", "stats_window_size = 2.5", 'ent_coef = "auto"',
    "normalize_advantage = 1", "net = [64, 0]", "normalize = 1", "learning_rate = [1, 2]",
])
def test_a_ppo_hyperparameter_of_the_wrong_type_or_range_is_e041(hyper: str):
    result = check_text(skill(learn=f"hyper {{ {hyper} }}"))
    (diagnostic,) = result.diagnostics
    assert diagnostic.code == "E041" and diagnostic.span.line == 16
    value = hyper.split("=", 1)[1].strip()
    assert diagnostic.span.end_column - diagnostic.span.column == len(value)


@pytest.mark.parametrize("algorithm, hyper", [
    ("sac", 'ent_coef = "auto_0.1", target_entropy = "auto", gradient_steps = -1, learning_starts = 0'),
    ("sac", "ent_coef = 0.2, target_entropy = -2, tau = 1, train_freq = 4"),
    ("tqc", 'ent_coef = "auto", top_quantiles_to_drop_per_net = 0'), ("tqc", "top_quantiles_to_drop_per_net = 24"),
    ("td3", "policy_delay = 2, target_policy_noise = 0, target_noise_clip = 0.5"),
    ("a2c", "rms_prop_eps = 1e-5, use_rms_prop = false, gae_lambda = 1"),
    ("ppo", "batch_size = 2, n_steps = 64, normalize_advantage = true, clip_range_vf = 0.2"),
])
def test_hyperparameters_in_range_are_accepted(algorithm: str, hyper: str):
    assert codes(skill(learn=f"algorithm {algorithm}\n            hyper {{ {hyper} }}")) == []


@pytest.mark.parametrize("algorithm, hyper", [
    ("sac", 'ent_coef = "auto_0"'), ("sac", 'ent_coef = "automatic"'), ("sac", "tau = 0"),
    ("sac", "gradient_steps = 0"), ("sac", "learning_starts = -1"), ("td3", "policy_delay = 0"),
    ("tqc", "top_quantiles_to_drop_per_net = -1"), ("tqc", "top_quantiles_to_drop_per_net = 25"),
    ("sac", 'target_entropy = "high"'),
    ("a2c", "rms_prop_eps = 0"), ("ddpg", "buffer_size = 0"), ("recurrent_ppo", "batch_size = 1"),
])
def test_off_policy_and_other_algorithms_values_are_checked(algorithm: str, hyper: str):
    assert codes(skill(learn=f"algorithm {algorithm}\n            hyper {{ {hyper} }}")) == ["E041"]


@pytest.mark.parametrize("hyper, says", [("seed = 1", "amp-run train --seed N"),
                                         ("total_timesteps = 1000", "`episodes N`"),
                                         ("policy_kwargs = 1", "net = [64, 64]")])
def test_an_argument_the_skill_gives_elsewhere_says_where(hyper: str, says: str):
    (diagnostic,) = check_text(skill(learn=f"hyper {{ {hyper} }}")).diagnostics
    assert diagnostic.code == "E041" and says in diagnostic.message and "allowed:" not in diagnostic.message


def test_the_message_says_what_the_hyperparameter_takes():
    (diagnostic,) = check_text(skill(learn="hyper { n_steps = 1.5 }")).diagnostics
    assert diagnostic.message == "hyperparameter `n_steps` of `PPO` takes an integer >= 1, not `1.5`"


@pytest.mark.parametrize("policy, problem", [
    (".", "is a folder"), ("policies", "is a folder"), ("skill.mpnet", "names a skill file"),
    ("policy.zip", f"does not end in `.{POLICY_EXTENSION}`"),
])
def test_a_policy_path_that_cannot_hold_a_policy_is_e041(tmp_path: Path, policy: str, problem: str):
    (tmp_path / "policies").mkdir()
    path = tmp_path / "skill.mpnet"
    path.write_text(skill(learn=f'policy "{policy}"'))
    (diagnostic,) = check_file(path).diagnostics
    assert diagnostic.code == "E041" and problem in diagnostic.message
    assert (diagnostic.span.line, diagnostic.span.column) == (16, 20)


def test_the_skill_file_itself_is_no_policy_path(tmp_path: Path):
    path = tmp_path / f"skill.{POLICY_EXTENSION}"
    path.write_text(skill(learn=f'policy "skill.{POLICY_EXTENSION}"'))
    (diagnostic,) = check_file(path).diagnostics
    assert diagnostic.code == "E041" and "this skill file itself" in diagnostic.message


def test_a_decision_rate_above_the_control_rate_is_e023():
    assert codes(skill(learn="rate 1000 Hz")) == []
    (diagnostic,) = check_text(skill(learn="rate 1001 Hz")).diagnostics
    assert diagnostic.code == "E023" and "1000 Hz" in diagnostic.message


@pytest.mark.parametrize("world", [
    "peg_in_hole(clearance = 1e308 m)", "peg_in_hole(clearance = -5 mm)", "peg_in_hole(clearance = 1 m)",
    "peg_in_hole(peg = 4 mm)", "peg_in_hole(depth = 51 mm)", "peg_in_hole(chamfer = 6 mm)",
    "peg_in_hole(friction = 2.5)", "surface(friction = -0.1)", "han_modular(clearance = 0.05 mm)",
    "han_modular(chamfer = 4 mm)", "han_modular(snap_force = 60 N)", "han_modular(snap_force = -1 N)",
    "han_modular(friction = 3)", "gear_shaft(clearance = 2.5 mm)", "slot_extraction(rotation = 400 deg)",
    "slot_extraction(rotation = -361 deg)", "slot_extraction(friction = 2.1)",
])
def test_a_world_parameter_outside_its_physical_range_is_e060(world: str):
    (diagnostic,) = check_text(skill(world=world)).diagnostics
    assert diagnostic.code == "E060" and "outside" in diagnostic.message


@pytest.mark.parametrize("world", [
    "peg_in_hole(peg = 5 mm, clearance = 3 mm, depth = 50 mm, chamfer = 5 mm, friction = 0)",
    "han_modular(clearance = 0.1 mm, chamfer = 0 mm, snap_force = 50 N, friction = 2)",
    "gear_shaft(clearance = 2 mm, key = false)", "slot_extraction(rotation = -360 deg)",
])
def test_the_range_bounds_are_included(world: str):
    assert codes(skill(world=world)) == []


def write_cell(folder: Path, toml: str) -> Path:
    (folder / "cell.toml").write_text(toml)
    path = folder / "skill.mpnet"
    path.write_text(skill(world='"cell.toml"'))
    return path


@pytest.mark.parametrize("clearance", ["1e308 m", "-5 mm", "1 m"])
def test_a_world_files_parameter_outside_its_range_is_e060(tmp_path: Path, clearance: str):
    path = write_cell(tmp_path, f'extends = "peg_in_hole"\n[params]\nclearance = "{clearance}"\n')
    (diagnostic,) = check_file(path).diagnostics
    assert diagnostic.code == "E060" and (diagnostic.span.line, diagnostic.span.column) == (2, 11)


def test_a_world_file_site_far_from_its_object_is_e060(tmp_path: Path):
    path = write_cell(tmp_path, 'extends = "surface"\n[sites.table]\ncorner = [1e300, 0.0, 0.0]\n')
    (diagnostic,) = check_file(path).diagnostics
    assert diagnostic.code == "E060" and "site `table.corner` lies 1e+300 m from its object" in diagnostic.message


def test_a_misspelt_table_in_a_world_file_is_e060_with_a_suggestion(tmp_path: Path):
    path = write_cell(tmp_path, 'extends = "peg_in_hole"\n[param]\nclearance = "0.2 mm"\n')
    (diagnostic,) = check_file(path).diagnostics
    assert diagnostic.code == "E060" and "unknown key `param`" in diagnostic.message
    assert "did you mean `params`?" in diagnostic.message


@pytest.mark.parametrize("position", ["[nan, 0.0, 0.0]", "[0.0, inf, 0.0]", "[0.0, 0.0, -inf]", "[1, 2]",
                                      '["a", 0, 0]', "[true, 0, 0]"])
def test_a_world_file_site_that_is_not_three_finite_numbers_is_e002(tmp_path: Path, position: str):
    path = write_cell(tmp_path, f'extends = "surface"\n[sites.table]\ncorner = {position}\n')
    assert [d.code for d in check_file(path).diagnostics] == ["E002"]


def test_a_world_file_parameter_in_an_expression_is_reported_on_the_world_line(tmp_path: Path):
    path = write_cell(tmp_path, 'extends = "peg_in_hole"\n[params]\nclearance = "2 * nothing"\nfriction = true\n')
    found = check_file(path).diagnostics
    assert sorted(d.code for d in found) == ["E011", "E031"]
    assert {(d.span.line, d.span.column) for d in found} == {(2, 11)}


def test_the_checked_world_carries_the_world_files_sites():
    model = check_file(EXAMPLES / "custom_cell.mpnet").model
    assert model.world.sites == {"block": {"corner": (0.04, 0.04, 0.0)}}
    assert check_text(skill()).model.world.sites == {}


@pytest.mark.parametrize("line, code", [
    ("stiffness x, y: 5000 N/m", None), ("stiffness z: 5 N/mm", None), ("stiffness a b c: 300 Nm/rad", None),
    ("stiffness x: 5001 N/m", "E023"), ("stiffness z: 6 N/mm", "E023"), ("stiffness c: 301 Nm/rad", "E023"),
    ("stiffness x: 0 N/m", "E023"), ("stiffness x: -1 N/m", "E023"), ("stiffness x: 1e308 N/mm", "E031"),
    ("stiffness x: 1 N/m", None), ("stiffness a: 0.1 Nm/rad", None), ("stiffness x: 0.9 N/m", "E023"),
    ("stiffness y: 1e-320 N/m", "E023"), ("stiffness b: 0.09 Nm/rad", "E023"),
])
def test_stiffness_lies_in_the_iiwas_cartesian_impedance_range(line: str, code):
    axes = f"x, y, z: velocity 0 mm/s\n        a, b, c: velocity 0 deg/s\n        {line}"
    assert codes(skill(axes)) == ([code] if code else [])


@pytest.mark.parametrize("condition, code", [
    ("mean(force.z, 60 s) > 1 N", None), ("mean(force.z, 1e6 s) > 1 N", "E032"),
    ("max_over(force.z, 61 s) > 1 N", "E032"), ("min_over(force.z, 0 s) > 1 N", "E032"),
    ("change(force.z, 100 s) > 1 N", "E032"), ("holds_for(force.z > 1 N, 1 s * 1e6) ", "E032"),
    ("lowpass(force.z, 500 Hz) > 1 N", None), ("lowpass(force.z, 501 Hz) > 1 N", "E032"),
    ("lowpass(force.z, 0 Hz) > 1 N", "E032"),
])
def test_windows_are_at_most_a_minute_and_cutoffs_at_most_half_the_control_rate(condition: str, code):
    axes = f"x, y, z: velocity 0 mm/s\n        a, b, c: velocity 0 deg/s\n        until {condition} -> success"
    assert codes(skill(axes)) == ([code] if code else [])


@pytest.mark.parametrize("text, message", [
    ("x: velocity 10 mm/s * cos(360 deg * time / 0 s)", "division by zero: `0 s` is zero"),
    ("x: velocity 1 mm/s / (2 - 2)", "division by zero: `2 - 2` is zero"),
    ("x: velocity 1e308 mm/s * 1e308", "`1e308 mm/s * 1e308` is not a finite number"),
    ("x: velocity exp(1000) * 1 mm/s", "`exp(1000)` is not a finite number"),
    ("x: velocity log(0) * 1 mm/s", "`log(0)` is not a finite number"),
    ("x: velocity 1e308 m/s + 1e308 m/s", "is not a finite number"),
    ("x: force 1e308 N/mm * 1 mm", "`1e308 N/mm` is not a finite number"),
])
def test_a_constant_that_is_not_finite_or_a_zero_divisor_is_e031(text: str, message: str):
    axes = f"{text}\n        y, z: velocity 0 mm/s\n        a, b, c: velocity 0 deg/s"
    (diagnostic,) = check_text(skill(axes)).diagnostics
    assert diagnostic.code == "E031" and message in diagnostic.message


def test_limits_and_params_that_overflow_are_e031():
    text = skill(declarations="param big = 1e300 N * 1e300").replace(LIMITS, "limits { force 1e308 N * 10 }")
    errors = {(d.span.line, d.code) for d in check_text(text).diagnostics if d.is_error}
    assert errors == {(3, "E031"), (4, "E031")}


def test_graph_json_is_strict():
    import json

    import networkx as nx

    from amp_dsl.graph.build import to_json

    g = nx.MultiDiGraph(limits={"force": float("inf")})
    with pytest.raises(ValueError):
        to_json(g)
    assert json.loads(to_json(nx.MultiDiGraph(limits={"force": 1.0})))["graph"]["limits"] == {"force": 1.0}


def test_limits_with_defaults_fills_only_what_is_missing():
    from amp_dsl.lang import model as m

    filled = m.Limits.make(force=30.0).with_defaults()
    assert (filled.force, filled.torque, filled.velocity, filled.time) == (
        30.0, m.DEFAULT_TORQUE_LIMIT_NM, m.DEFAULT_VELOCITY_LIMIT_M_S, m.DEFAULT_TIME_LIMIT_S)
    assert (m.DEFAULT_FORCE_LIMIT_N, m.DEFAULT_TORQUE_LIMIT_NM, m.DEFAULT_VELOCITY_LIMIT_M_S,
            m.DEFAULT_TIME_LIMIT_S) == (150.0, 15.0, 0.25, 60.0)


def test_the_checked_model_keeps_the_limits_as_written():
    assert check_text(skill()).model.limits.model_dump(exclude_none=True) == {"force": 50.0, "time": 60.0}


@pytest.mark.parametrize("axes, fragment", [
    ("z: velocity -1e308 mm/s", "default velocity limit of 250 mm/s"),
    ("z: velocity 251 mm/s", "default velocity limit of 250 mm/s"),
    ("z: force 151 N", "default force limit of 150 N"),
    ("c: force 16 Nm", "default torque limit of 15 Nm"),
])
def test_set_points_beyond_the_default_limits_are_e050(axes: str, fragment: str):
    rest = {"z": "x, y: velocity 0 mm/s\n        a, b, c: velocity 0 deg/s",
            "c": "x, y, z: velocity 0 mm/s\n        a, b: velocity 0 deg/s"}[axes[0]]
    text = skill(f"{axes}\n        {rest}").replace(f"    {LIMITS}\n", "")
    found = check_text(text).diagnostics
    assert sorted(d.code for d in found) == ["E050", "W108"]
    assert fragment in next(d for d in found if d.code == "E050").message


def test_a_learned_range_beyond_a_default_limit_is_e050():
    text = skill(learn="rate 10 Hz").replace(f"    {LIMITS}\n", "").replace("[-5, 5] mm/s", "[-300, 300] mm/s")
    assert {d.code for d in check_text(text).diagnostics} == {"E050", "W108"}


def test_w108_is_reported_once_per_file_also_in_used_files(tmp_path: Path):
    (tmp_path / "lib.mpnet").write_text(skill().replace(f"    {LIMITS}\n", "").replace("skill s", "skill lib"))
    main = skill(declarations='use one from "lib.mpnet"\n    use two from "lib.mpnet"').replace(
        "    start p\n", "    start one\n    call one { on success -> two }\n    call two { on success -> p }\n")
    (tmp_path / "main.mpnet").write_text(main)
    found = check_file(tmp_path / "main.mpnet").diagnostics
    assert [(Path(d.file).name, d.code, d.span.line) for d in found] == [("lib.mpnet", "W108", 1)]


@pytest.mark.parametrize("written, unit, si", [
    ("700", "ms", 0.7), ("0.3", "mm", 0.0003), ("2300", "ms", 2.3), ("7", "mm/s", 0.007), ("1.5", "N/mm", 1500.0),
    ("35", "%", 0.35), ("-10", "mm/s", -0.01), ("12.5", "cm", 0.125),
])
def test_a_power_of_ten_unit_gives_the_si_value_its_decimal_is(written, unit, si):
    """`700 ms` is the 0.7 that `0.7 s` is (700 * 1e-3 is a step above it, and `0.7 s == 700 ms` was false)."""
    assert to_si(float(written), unit) == si
    model = check_text(skill(declarations=f"param given = {written} {unit}")).model
    assert model.params["given"].value == si


def test_a_norm_of_constants_folds_as_the_runtime_computes_it():
    """Without squaring out of range: the checker had refused `norm(1e200 m, 1e200 m)` as not finite and
    folded `norm(1e-200 m, 1e-200 m)` to 0, where the runtime's `math.hypot` gives both."""
    big = check_text(skill(declarations="param given = norm(1e200 m, 1e200 m)")).model
    small = check_text(skill(declarations="param given = norm(3e-200 m, 4e-200 m)")).model
    assert big.params["given"].value == math.hypot(1e200, 1e200) and small.params["given"].value == 5e-200


@pytest.mark.parametrize("first, second, warned_line", [
    ("until time > 0.7 s -> success", "timeout 0.7 s -> failure", 10),   # the timeout holds a tick sooner
    ("until time >= 0.7 s -> success", "timeout 0.7 s -> failure", 11),  # the same tick: the first wins
    ("until time > 0.7 s -> success", "timeout 0.701 s -> failure", 11),
    ("timeout 0.7 s -> failure", "until time > 0.7 s -> success", 11),
    ("until time > 0.7 s -> success", "timeout 0.702 s -> failure", 11),  # a tick after the until
    ("until time > 0.7 s -> success", "timeout 0.69 s -> failure", 10),
])
def test_a_time_bound_that_never_fires_is_judged_on_the_exact_clock(first, second, warned_line):
    axes = f"x, y, z: velocity 0 mm/s\n        a, b, c: velocity 0 deg/s\n        {first}\n        {second}"
    text = skill(axes).replace("        timeout 2 s -> success\n", "")
    lines = [d.span.line for d in check_text(text).diagnostics if d.code == "W104"]
    assert lines == ([warned_line] if warned_line else []), (lines, text)


def test_a_long_literal_in_a_power_of_ten_unit_is_rounded_once():
    """Its digits shifted as written, not first read as a double and then shifted (two roundings)."""
    model = check_text(skill(declarations="param given = 0.73662585178128657 mm")).model
    assert model.params["given"].value == 0.00073662585178128657
