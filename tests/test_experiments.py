"""Experiment plumbing: stored flights are reused only for the model file that flew them; results sections."""

from __future__ import annotations

import json

from sb3_uam.experiments import policy_identity, write_section


def test_policy_identity_follows_the_model_file(tmp_path):
    model = tmp_path / "best_model.zip"
    model.write_bytes(b"first")
    first = policy_identity(str(model))
    assert first.startswith(f"{model}#") and first == policy_identity(str(model))
    model.write_bytes(b"retrained")
    assert policy_identity(str(model)) != first
    for controller in ("straight", "cv-planner", "planner:glppm", "oracle"):
        assert policy_identity(controller) == controller
    shipped = policy_identity("pretrained:glppm-fused")
    assert shipped.startswith("pretrained:glppm-fused#") and len(shipped.split("#")[1]) == 16


def test_write_section_replaces_only_its_own_block(tmp_path):
    doc = tmp_path / "results.md"
    write_section("a", "## A\n\none", doc)
    write_section("b", "## B\n\ntwo", doc)
    write_section("a", "## A\n\nthree", doc)
    text = doc.read_text()
    assert "three" in text and "one" not in text and "two" in text
    assert text.index("## A") < text.index("## B")


def test_save_json_replaces_the_file_whole(tmp_path):
    from sb3_uam.experiments import save_json

    path = tmp_path / "sub" / "cells.json"
    save_json(path, {"a": 1})
    save_json(path, {"b": [1, 2]})
    assert json.loads(path.read_text()) == {"b": [1, 2]}
    assert [p.name for p in path.parent.iterdir()] == ["cells.json"]  # no temporary file left behind
    save_json(path, {"b": [1, 2]}, indent=2)  # the published result files keep their indented layout
    assert path.read_text() == json.dumps({"b": [1, 2]}, indent=2)
