"""The Python API builds its queries from typed values: checked as they are, never
turned into wire dicts to be parsed again (so nothing is dropped on the way, such as
a block's ``id``), and refused with the same field named as the wire's."""

from __future__ import annotations

import pytest

from cobra_ppm.core.queries import Defaults, action_query, counterfactual_query, stability_query
from cobra_ppm.core.types import Block, Noise, PlacedBlock, PositionPrior, Tower
from cobra_ppm.errors import InvalidInput

TOWER = Tower((Block((0.0, 0.0, 0.0375), id="base"), Block((0.01, 0.0, 0.1125), id="top")))
LOOK = Tower((Block((0.001, 0.0, 0.0375), id="base"), Block((0.012, 0.0, 0.1125), id="top")))
PRIOR = PositionPrior(0, (0.0, 0.0), (0.001, 0.001))
NOISE = Noise.isotropic(0.004, 0.012)
PLACED = PlacedBlock(size=(0.05, 0.05, 0.05), mass=0.08, id="next")


def test_typed_values_give_the_query_their_wire_form_gives():
    typed = action_query(
        {"observations": (TOWER, LOOK), "prior": [PRIOR], "noise": NOISE, "block": PLACED}
        | {"grid": [3, 3], "samples": 7, "seed": 2},
        Defaults(),
    )
    wire = action_query(
        {
            "observations": [TOWER.to_dict(), LOOK.to_dict()],
            "prior": [PRIOR.to_dict()],
            "noise": NOISE.to_dict(),
            "block": {"size": [0.05, 0.05, 0.05], "mass": 0.08, "id": "next"},
            "grid": [3, 3],
            "samples": 7,
            "seed": 2,
        },
        Defaults(),
    )
    assert typed == wire
    assert typed.block.id == "next"  # the placed block keeps its name
    assert [b.id for b in typed.tower.blocks] == ["base", "top"]
    stability = stability_query({"tower": TOWER, "noise": NOISE, "seed": 1}, Defaults())
    assert stability == stability_query(
        {"tower": TOWER.to_dict(), "noise": NOISE.to_dict(), "seed": 1}, Defaults()
    )


def test_the_reasoner_keeps_the_placed_blocks_id():
    from cobra_ppm.core.reasoner import Reasoner

    with Reasoner() as reasoner:
        query = reasoner.action_query(TOWER, block=PLACED, samples=4, seed=1)
        what_if = reasoner.counterfactual_query(
            TOWER, action=(0.01, 0.0), stood=False, block=PLACED, samples=4, seed=1
        )
    assert query.block == PLACED
    assert what_if.base.block == PLACED
    assert what_if == counterfactual_query(
        {"tower": TOWER, "block": PLACED, "samples": 4, "seed": 1}
        | {"action": {"x": 0.01, "y": 0.0}, "outcome": {"stood": False}},
        reasoner.defaults,
    )


@pytest.mark.parametrize(
    ("fields", "field"),
    [
        # a typed tower obeys the wire's rules: mass ratio, sizes
        (
            {"tower": Tower((Block((0, 0, 0.0375), mass=0.01), Block((0, 0, 0.1125), mass=5.0)))},
            "tower.blocks[1].mass",
        ),
        (
            {"tower": Tower((Block((0, 0, 0.0375), size=(0.075, 0.0, 0.075)),))},
            "tower.blocks[0].size[1]",
        ),
        (
            {"tower": TOWER, "prior": [PositionPrior(2, (0.0, 0.0), (0.001, 0.001))]},
            "prior[0].block",
        ),
        (
            {"tower": TOWER, "prior": [PositionPrior(0, (0.0, 0.0), (0.0, 0.001))]},
            "prior[0].sigma[0]",
        ),
        ({"tower": TOWER, "noise": Noise.isotropic(-0.01, 0.01)}, "noise.observation_sigma[0]"),
        ({"tower": TOWER, "block": PlacedBlock(mass=-1.0)}, "block.mass"),
        ({"observations": (TOWER, Tower(TOWER.blocks[:1]))}, "observations[1].blocks"),
    ],
)
def test_a_bad_typed_value_is_refused_naming_the_field(fields, field):
    with pytest.raises(InvalidInput) as caught:
        action_query(fields, Defaults())
    assert caught.value.field == field
