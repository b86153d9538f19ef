"""The page draws a scene (several towers, loose blocks) and its supports, and lets a
person pick the placement target by clicking a block (SPEC §9), in a real browser
against a real server on loopback."""

from __future__ import annotations

import json
from typing import Any

from tests.ui.test_page import Visit, _set_tower, visit

__all__ = ["visit"]  # the fixture, used by name

# two towers of two cubes 30 cm apart, and a loose cube on the table
TWO_TOWERS = {
    "blocks": [
        {"position": [0.0, 0.0, 0.0375]},
        {"position": [0.0, 0.0, 0.1125]},
        {"position": [0.3, 0.0, 0.0375]},
        {"position": [0.3, 0.0, 0.1125]},
        {"position": [0.15, 0.2, 0.0375]},
    ]
}
# a small cube off-centre on a large one, and a loose cube 30 cm away
NOT_A_COLUMN = {
    "blocks": [
        {"position": [0, 0, 0.05], "size": [0.1, 0.1, 0.1]},
        {"position": [0.035, 0, 0.125], "size": [0.05, 0.05, 0.05]},
        {"position": [0.3, 0.1, 0.0375]},
    ]
}


def _tiny_query(visit: Visit) -> None:
    visit.page.fill("#samples", "4")
    visit.page.fill("#grid_l", "2")
    visit.page.fill("#grid_w", "2")


def _inside(inner: dict[str, float], outer: dict[str, float]) -> bool:
    return (
        inner["x"] >= outer["x"] - 0.5
        and inner["y"] >= outer["y"] - 0.5
        and inner["x"] + inner["width"] <= outer["x"] + outer["width"] + 0.5
        and inner["y"] + inner["height"] <= outer["y"] + outer["height"] + 0.5
    )


def _block(visit: Visit, index: int) -> Any:
    return visit.page.locator(f"[data-testid=topview] polygon.block[data-index='{index}']")


def test_two_towers_and_a_loose_block_are_all_drawn_inside_both_views(visit: Visit) -> None:
    _set_tower(visit, TWO_TOWERS)
    page = visit.page
    page.wait_for_selector("[data-testid=topview][data-blocks='5']")
    view = page.locator("[data-testid=topview]").bounding_box()
    assert view is not None
    footprints = page.locator("[data-testid=topview] polygon.block")
    assert footprints.count() == 5
    for k in range(5):
        box = footprints.nth(k).bounding_box()
        assert box is not None and box["width"] > 20, f"footprint {k} is drawn too small"
        assert _inside(box, view), f"footprint {k} lies outside the top view"
    canvas = page.locator("[data-testid=view3d]")
    assert canvas.get_attribute("data-blocks") == "5"
    assert canvas.get_attribute("data-in-view") == "5"  # every corner of every block
    # the default target (the highest block, ties to the last listed) is highlighted
    assert page.get_attribute("[data-testid=topview]", "data-target") == "[3]"
    assert "target" in (_block(visit, 3).get_attribute("class") or "")
    assert visit.console_errors == []


def test_the_support_structure_of_the_stability_answer_is_drawn_with_a_legend(
    visit: Visit,
) -> None:
    _set_tower(visit, NOT_A_COLUMN)
    _tiny_query(visit)
    visit.run("run-stability", "stability-result")
    page = visit.page
    assert page.get_attribute("#stability-result", "data-state") == "done"
    answer = json.loads(page.text_content("[data-testid=response]") or "")
    assert [s["rests_on"] for s in answer["support"]] == [[], [0], []]
    support = page.locator("[data-testid=support]")
    edges = support.locator("[data-from]").evaluate_all(
        "edges => edges.map(e => [Number(e.dataset.from), Number(e.dataset.to)])"
    )
    assert edges == [[1, 0]]
    assert support.locator("line").count() == 1  # 3.5 cm apart: an arrow, not a ring
    on_table = support.locator(".table-support").evaluate_all(
        "marks => marks.map(m => Number(m.dataset.block))"
    )
    assert sorted(on_table) == [0, 2]
    assert page.get_attribute("[data-testid=view3d]", "data-supports") == "3"
    legend = page.inner_text("#legend")
    assert "rests on" in legend and "on the table" in legend
    assert visit.console_errors == []


def test_clicking_blocks_picks_the_target_and_the_next_best_action_sends_it(
    visit: Visit,
) -> None:
    _set_tower(visit, TWO_TOWERS)
    _tiny_query(visit)
    page = visit.page
    _block(visit, 4).click(force=True)  # the loose cube
    assert page.input_value("[data-testid=target]") == "4"
    assert page.get_attribute("[data-testid=topview]", "data-target") == "[4]"
    assert "picked" in (_block(visit, 4).get_attribute("class") or "")
    assert "target" not in (_block(visit, 3).get_attribute("class") or "")
    _block(visit, 1).click(force=True)  # another click: that block instead
    _block(visit, 3).click(modifiers=["Shift"], force=True)  # and a second: across both
    assert page.input_value("[data-testid=target]") == "[1, 3]"
    assert page.get_attribute("[data-testid=topview]", "data-target") == "[1,3]"
    body = visit.run("run-nba", "nba-result")
    assert body["target"] == [1, 3]
    assert page.get_attribute("#nba-result", "data-state") == "done"
    summary = page.locator("#nba-summary")
    assert summary.get_attribute("data-target") == "[1,3]"
    assert "across blocks 1 and 3" in summary.inner_text()
    # the heatmap lies on the hull of the two top faces, between the towers
    cells = page.locator("[data-testid=heatmap] > polygon")
    xs = cells.evaluate_all("cells => cells.map(c => Number(c.dataset.x))")
    assert len(xs) == 4 and min(xs) < 0.15 < max(xs)
    _block(visit, 1).click(force=True)  # picked again alone, then again: the default
    _block(visit, 1).click(force=True)
    assert page.input_value("[data-testid=target]") == ""
    assert visit.console_errors == []
