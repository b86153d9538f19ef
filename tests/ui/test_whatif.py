"""The page's "what if" view in a real browser against a real server on loopback."""

from __future__ import annotations

from typing import Any

from tests.conftest import LiveServer
from tests.ui.test_page import QUERY_TIMEOUT_MS, Visit, _choose_example, _post, visit

__all__ = ["visit"]  # the fixture, used by name


def _run_whatif(visit: Visit) -> list[dict[str, Any]]:
    sent = len(visit.api_bodies)
    visit.page.click("[data-testid=run-whatif]")
    visit.page.wait_for_selector(
        "#whatif-result[data-state=done], #whatif-result[data-state=error]",
        timeout=QUERY_TIMEOUT_MS,
    )
    return visit.api_bodies[sent:]


def test_what_if_draws_both_heatmaps_and_the_causes_of_the_api(
    visit: Visit, ui_server: LiveServer
) -> None:
    _choose_example(visit, "offset_2")
    visit.page.fill("[data-testid=whatif-x]", "0.05")
    visit.page.fill("[data-testid=whatif-y]", "0")
    visit.page.select_option("[data-testid=whatif-outcome]", "fell")
    nba_body, cf_body = _run_whatif(visit)
    assert visit.page.get_attribute("#whatif-result", "data-state") == "done"
    assert cf_body["action"] == {"x": 0.05, "y": 0} and cf_body["outcome"] == {"stood": False}
    assert cf_body["seed"] == nba_body["seed"] and cf_body["tower"] == nba_body["tower"]
    answer = _post(ui_server, "/v1/counterfactual", cf_body).json()
    intervention = _post(ui_server, "/v1/next-best-action", nba_body).json()
    assert answer["supported"]
    for testid, expected in (
        ("whatif-counterfactual", answer["candidates"]),
        ("whatif-interventional", intervention["candidates"]),
    ):
        cells = visit.page.locator(f"[data-testid={testid}] rect[data-p]")
        shown = [float(cells.nth(k).get_attribute("data-p") or "nan") for k in range(cells.count())]
        assert shown == [c["p_stable"] for c in expected]
    assert visit.page.locator("[data-testid=whatif-action-cell]").count() == 2
    causes = visit.page.locator("[data-testid=causes]")
    assert float(causes.get_attribute("data-actuation") or "nan") == answer["causes"]["actuation"]
    assert float(causes.get_attribute("data-perception") or "nan") == answer["causes"]["perception"]
    assert visit.console_errors == [] and visit.foreign == []


def test_what_if_shows_the_servers_error_naming_the_field(visit: Visit) -> None:
    _choose_example(visit, "offset_2")
    visit.page.fill("[data-testid=whatif-x]", "0.5")  # off the top face
    visit.page.fill("[data-testid=whatif-y]", "0")
    _run_whatif(visit)
    assert visit.page.get_attribute("#whatif-result", "data-state") == "error"
    assert "off the top face" in visit.page.inner_text("[data-testid=error]")
