"""Syntax nodes and the checked model: the fast constructor agrees with pydantic's validation."""

from __future__ import annotations

import pytest
from conftest import all_skill_files
from pydantic import ValidationError

from amp_dsl.lang import model as m
from amp_dsl.lang import nodes as n
from amp_dsl.lang.parser import parse
from amp_dsl.pipeline import check_file


def test_make_equals_model_construct():
    span = n.Span(1, 2, 1, 5)
    made = n.Number.make(span=span, text="5", unit="mm", unit_span=span)
    assert made == n.Number.model_construct(span=span, text="5", unit="mm", unit_span=span)
    assert n.Target.make(span=span, kind="success") == n.Target.model_construct(span=span, kind="success")
    with pytest.raises(ValidationError, match="frozen"):
        made.text = "6"


@pytest.mark.parametrize("path", all_skill_files(), ids=lambda p: p.stem)
def test_parsed_tree_and_checked_model_validate(path):
    source, _ = parse(path.read_text(), str(path), comments=True)
    skill = source.skill
    assert n.Skill.model_validate(skill.model_dump()) == skill
    model = check_file(path).model
    assert m.Skill.model_validate(model.model_dump()) == model
