"""The cost parts are declared once (``COST_PARTS``); every record of a step or an episode has
exactly those parts, so a new kind of cost cannot be left out of one of them."""

from __future__ import annotations

from dataclasses import fields

import pytest

from smallctl.core.constraint import COST_PARTS, cost_part_name
from smallctl.envs import registered_envs
from smallctl.envs.batch_api import GROUND_TRUTH_COSTS, BatchStep
from smallctl.rl.applicable import HEADERS
from smallctl.rl.train.evaluate import EpisodeResult
from smallctl.rl.train.rollout import EpisodeSummary


@pytest.mark.parametrize("record", [BatchStep, EpisodeResult, EpisodeSummary])
def test_every_record_has_exactly_the_declared_cost_parts(record) -> None:
    names = [f.name for f in fields(record) if f.name.startswith("cost_") and f.name != "cost_predicted"]
    assert names == list(COST_PARTS)


def test_totals_and_headers_follow_the_declaration() -> None:
    assert GROUND_TRUTH_COSTS == ("cost", *COST_PARTS)
    assert [HEADERS[p] for p in COST_PARTS] == [f"gt {cost_part_name(p)}" for p in COST_PARTS]
    assert cost_part_name("cost_vase") == "vase"


def test_every_registered_env_declares_known_parts() -> None:
    for spec in registered_envs():
        assert spec.cost_parts and set(spec.cost_parts) <= set(COST_PARTS), spec.id
