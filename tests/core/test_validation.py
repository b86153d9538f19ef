"""Bad input raises InvalidInput naming the offending field."""

from __future__ import annotations

import math

import pytest

from cobra_ppm.core.queries import Defaults, action_query, stability_query
from cobra_ppm.core.types import Block, Limits, Tower
from cobra_ppm.errors import CobraError, InvalidInput

CUBE = {"position": [0.0, 0.0, 0.0375]}


def body(**over):
    base = {"tower": {"blocks": [dict(CUBE)]}}
    base.update(over)
    return base


def block(**over):
    b = dict(CUBE)
    b.update(over)
    return {"tower": {"blocks": [b]}}


@pytest.mark.parametrize(
    ("request_body", "field"),
    [
        (block(position=[0.0, math.nan, 0.0]), "tower.blocks[0].position[1]"),
        (block(position=[0.0, math.inf, 0.0]), "tower.blocks[0].position[1]"),
        (block(position=[0.0, 0.0]), "tower.blocks[0].position"),
        (block(position="up"), "tower.blocks[0].position"),
        (block(size=[0.075, 0.0, 0.075]), "tower.blocks[0].size[1]"),
        (block(size=[0.075, -1.0, 0.075]), "tower.blocks[0].size[1]"),
        (block(size=[50.0, 0.075, 0.075]), "tower.blocks[0].size[0]"),
        (block(mass=0.0), "tower.blocks[0].mass"),
        (block(mass=-1.0), "tower.blocks[0].mass"),
        (block(mass=5e-324), "tower.blocks[0].mass"),
        (block(mass=0.0009), "tower.blocks[0].mass"),
        (block(mass=1e9), "tower.blocks[0].mass"),
        (block(friction=-0.1), "tower.blocks[0].friction"),
        (block(orientation=[0.0, 0.0, 0.0, 0.0]), "tower.blocks[0].orientation"),
        (block(orientation=[0.0, 0.0, 1.0]), "tower.blocks[0].orientation"),
        (block(colour="red"), "tower.blocks[0].colour"),
        ({"tower": {"blocks": []}}, "tower.blocks"),
        ({"tower": {}}, "tower.blocks"),
        ({}, "tower"),
        ({"tower": {"blocks": [dict(CUBE)] * 11}}, "tower.blocks"),
        (body(samples=0), "samples"),
        (body(samples=10_001), "samples"),
        (body(samples=2.5), "samples"),
        (body(samples="50"), "samples"),
        (body(seed=-1), "seed"),
        (body(seed=2**63), "seed"),
        (body(threshold=1.5), "threshold"),
        (body(threshold=math.nan), "threshold"),
        (body(noise={"observation_sigma": 0.0}), "noise.observation_sigma"),
        (body(noise={"observation_sigma": [0.01, -0.01, 0.01]}), "noise.observation_sigma[1]"),
        (body(noise={"action_mean": [0.0, 0.0]}), "noise.action_mean"),
        (body(noise={"jitter": 1}), "noise.jitter"),
        (body(return_samples="yes"), "return_samples"),
        (body(verbose=True), "verbose"),
    ],
)
def test_stability_input_errors_name_the_field(request_body, field):
    with pytest.raises(InvalidInput) as caught:
        stability_query(request_body)
    assert caught.value.field == field
    assert caught.value.message.startswith(field)
    assert isinstance(caught.value, CobraError)


@pytest.mark.parametrize(
    ("extra", "field"),
    [
        ({"grid": [0, 5]}, "grid[0]"),
        ({"grid": [5, 16]}, "grid[1]"),
        ({"grid": [5]}, "grid"),
        ({"grid": "5x5"}, "grid"),
        ({"tau_stable": -0.1}, "tau_stable"),
        ({"tau_cluster": 2}, "tau_cluster"),
        ({"block": {"mass": -2}}, "block.mass"),
        ({"block": {"size": [0.075, 0.075]}}, "block.size"),
        ({"block": {"orientation": [0, 0, 0, 0]}}, "block.orientation"),
    ],
)
def test_action_input_errors_name_the_field(extra, field):
    with pytest.raises(InvalidInput) as caught:
        action_query(body(**extra))
    assert caught.value.field == field


def test_tower_over_the_configured_block_limit_is_rejected():
    limits = Limits(max_blocks=3)
    tower = Tower(tuple(Block((0.0, 0.0, 0.0375 + 0.075 * i)) for i in range(4)))
    with pytest.raises(InvalidInput, match="limit is 3") as caught:
        tower.validated(limits=limits)
    assert caught.value.field == "tower.blocks"
    with pytest.raises(InvalidInput) as caught:
        action_query({"tower": {"blocks": [dict(CUBE)] * 3}}, Defaults(limits=limits))
    assert caught.value.field == "tower.blocks"


def test_quaternions_are_normalised_and_omitted_fields_take_the_defaults():
    query = stability_query(block(orientation=[0.0, 0.0, 0.0, 2.0]))
    top = query.tower.blocks[0]
    assert top.orientation == (0.0, 0.0, 0.0, 1.0)
    assert top.size == (0.075, 0.075, 0.075) and top.mass == 0.1 and top.friction == 0.6
    assert query.samples == 50 and query.threshold == 0.5
    assert query.noise.observation_sigma == (0.00469,) * 3
    assert 0 <= query.seed < 2**63


def test_isotropic_or_per_axis_sigma_are_both_accepted():
    iso = stability_query(body(noise={"action_sigma": 0.02})).noise
    per_axis = stability_query(body(noise={"action_sigma": [0.01, 0.02, 0.03]})).noise
    assert iso.action_sigma == (0.02, 0.02, 0.02)
    assert per_axis.action_sigma == (0.01, 0.02, 0.03)


def test_the_python_api_validates_the_same_way():
    from cobra_ppm.core.reasoner import Reasoner

    with Reasoner() as reasoner, pytest.raises(InvalidInput) as caught:
        reasoner.stability(Tower((Block((0.0, 0.0, 0.0375), mass=-1.0),)), samples=5, seed=1)
    assert caught.value.field == "tower.blocks[0].mass"
    with Reasoner() as reasoner, pytest.raises(InvalidInput) as caught:
        reasoner.next_best_action(Tower((Block((0.0, 0.0, 0.0375)),)), grid=(5, 99), seed=1)
    assert caught.value.field == "grid[1]"


def test_a_vanishing_sigma_is_rejected_before_the_weights_underflow():
    with pytest.raises(InvalidInput) as caught:
        stability_query(body(noise={"observation_sigma": 5e-324}))
    assert caught.value.field == "noise.observation_sigma"
    assert "at least" in caught.value.message


def test_invalid_input_survives_pickling_between_processes():
    import pickle

    error = InvalidInput("tower.blocks[0].mass", "must be positive")
    copy = pickle.loads(pickle.dumps(error))
    assert (copy.field, copy.message) == (error.field, error.message)


@pytest.mark.parametrize(
    ("body", "field"),
    [
        (
            {
                "tower": {
                    "blocks": [
                        {"position": [0, 0, 0.0375], "mass": 0.01},
                        {"position": [0, 0, 0.1125], "mass": 5.0},
                    ]
                }
            },
            "tower.blocks[1].mass",
        ),
        (
            {
                "tower": {
                    "blocks": [
                        {"position": [0, 0, 0.0375], "mass": 50.0},
                        {"position": [0, 0, 0.1125], "mass": 0.1},
                    ]
                }
            },
            "tower.blocks[1].mass",
        ),
    ],
)
def test_a_mass_ratio_beyond_what_pybullet_answers_is_refused(body, field):
    from cobra_ppm.core.queries import action_query, stability_query
    from cobra_ppm.errors import InvalidInput

    for parse in (stability_query, action_query):
        with pytest.raises(InvalidInput) as error:
            parse(body)
        assert error.value.field == field and "mass" in error.value.message


def test_the_placed_block_mass_ratio_is_checked_too():
    from cobra_ppm.core.queries import action_query
    from cobra_ppm.errors import InvalidInput

    tower = {"blocks": [{"position": [0, 0, 0.0375]}, {"position": [0, 0, 0.1125]}]}
    with pytest.raises(InvalidInput) as error:
        action_query({"tower": tower, "block": {"mass": 20.0}})
    assert error.value.field == "block.mass"
    assert action_query({"tower": tower, "block": {"mass": 5.0}}).block.mass == 5.0  # 50x


@pytest.mark.parametrize("mass", [5e-324, 1e-300, 0.0009])
def test_a_mass_below_one_gram_is_refused_with_the_floor_and_no_inf(mass):
    """The floor keeps every mass ratio finite: the refusal states the range, not inf×."""
    from cobra_ppm.core.queries import action_query, stability_query
    from cobra_ppm.errors import InvalidInput

    tower = {"blocks": [{"position": [0, 0, 0.0375]}, {"position": [0, 0, 0.1125], "mass": mass}]}
    with pytest.raises(InvalidInput) as error:
        stability_query({"tower": tower})
    assert error.value.field == "tower.blocks[1].mass"
    assert str(error.value) == "tower.blocks[1].mass: must be between 0.001 and 100.0 kg"
    with pytest.raises(InvalidInput) as error:
        action_query({"tower": {"blocks": tower["blocks"][:1]}, "block": {"mass": mass}})
    assert str(error.value) == "block.mass: must be between 0.001 and 100.0 kg"
