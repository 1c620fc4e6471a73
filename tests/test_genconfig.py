"""The generate config's content part is one filter (`legoeca.genconfig.content_config`) that
the card, the resume and the merge all use: a run-only setting changes none of them, a content
setting changes each (no data is generated: manifests alone are enough)."""

from __future__ import annotations

from dataclasses import fields, replace

import pytest

from legoeca.card_facts import content_digest
from legoeca.errors import UserError
from legoeca.genconfig import (
    RUN_ONLY,
    GenerateConfig,
    content_config,
    generate_command,
    parse_steps,
)
from legoeca.generate import _resume_plan
from legoeca.manual import ManualConfig
from legoeca.shards.manifest import Manifest
from legoeca.shards.merge import merge_parts

BASE = GenerateConfig(manuals=4, seed=3, shard_size=2, part_crop=32, workers=1)
RUN_ONLY_CHANGE = {"workers": 5, "backend": "egl"}
CONTENT_CHANGE = {"part_crop": 64}


def manifest_of(config: GenerateConfig) -> Manifest:
    return Manifest(config.to_dict(), config.seed, config.n_shards, legoeca_version="test")


def test_run_only_names_fields_and_the_filter_drops_exactly_them():
    assert set(RUN_ONLY) < {f.name for f in fields(GenerateConfig)}
    d = BASE.to_dict()
    assert content_config(d) == {k: v for k, v in d.items() if k not in RUN_ONLY}
    assert BASE.content_dict() == content_config(d)
    assert set(RUN_ONLY_CHANGE) == set(RUN_ONLY)


def test_card_digest_and_command_see_only_the_content():
    other = replace(BASE, **RUN_ONLY_CHANGE)
    assert content_digest(manifest_of(other)) == content_digest(manifest_of(BASE))
    assert generate_command(other.to_dict()) == generate_command(BASE.to_dict())
    changed = replace(BASE, **CONTENT_CHANGE)
    assert content_digest(manifest_of(changed)) != content_digest(manifest_of(BASE))
    assert "--part-crop 64" in generate_command(changed.to_dict())


def test_resume_sees_only_the_content(tmp_path):
    manifest_of(BASE).write(tmp_path)
    plan = _resume_plan(replace(BASE, **RUN_ONLY_CHANGE), tmp_path, lambda m: None)
    assert content_config(plan.config) == BASE.content_dict()
    with pytest.raises(UserError, match="part_crop differ"):
        _resume_plan(replace(BASE, **CONTENT_CHANGE), tmp_path, lambda m: None)


def test_merge_sees_only_the_content(tmp_path):
    parts = []
    for i, config in enumerate(
        (BASE, replace(BASE, **RUN_ONLY_CHANGE), replace(BASE, **CONTENT_CHANGE))
    ):
        parts.append(tmp_path / f"p{i}")
        parts[-1].mkdir()
        manifest_of(config).write(parts[-1])
    p0, p1, p2 = parts
    # same run: the merge gets past the config check to the (absent) shards
    with pytest.raises(UserError, match="are in no part"):
        merge_parts(tmp_path / "out1", [p0, p1])
    with pytest.raises(UserError, match=r"another config .*\(part_crop differ\)"):
        merge_parts(tmp_path / "out2", [p0, p2])


def test_the_card_command_rebuilds_the_config():
    config = replace(BASE, manual=ManualConfig(image_size=96, **parse_steps("3-5")), workers=3)
    command = generate_command(config.to_dict())
    assert "--steps 3-5" in command and "--workers" not in command
    # a content setting the command line cannot give: no command
    assert generate_command(replace(config, splits=(0.5, 0.25, 0.25)).to_dict()) is None
