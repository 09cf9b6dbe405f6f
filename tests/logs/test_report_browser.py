"""The HTML reports in a real browser: headless Chromium renders every plot, with no console error."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from hil.cli import main

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
playwright = pytest.importorskip("playwright.sync_api", reason="playwright is in the test extra")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed (.ci/run installs it)")


def _render(page_file: Path, shot: Path) -> tuple[list[tuple[int, int]], list[str]]:
    """Open the file, screenshot it; the rendered size of every image, and the console's errors."""
    errors: list[str] = []
    with playwright.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=[
            "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
            "--disable-component-update", "--disable-sync"])
        try:
            page = browser.new_page()
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(page_file.resolve().as_uri(), wait_until="load")
            sizes = page.eval_on_selector_all(
                "img, canvas", "els => els.map(e => [e.getBoundingClientRect().width, e.getBoundingClientRect().height])")
            page.screenshot(path=str(shot), full_page=True)
        finally:
            browser.close()
    return [(int(w), int(h)) for w, h in sizes], errors


def test_a_dive_report_and_a_campaign_report_render_their_plots(tmp_path: Path) -> None:
    runner = CliRunner()
    dive = runner.invoke(main, ["dive", "--scenario", "depth", "--controller", "pid", "--duration", "30",
                                "--log-dir", str(tmp_path / "dives")])
    assert dive.exit_code == 0, dive.output
    log = Path(re.search(r"^log: (.+)$", dive.output, re.M).group(1))  # type: ignore[union-attr]
    out = runner.invoke(main, ["report", str(log), "-o", str(tmp_path / "dive.html")])
    assert out.exit_code == 0, out.output
    scenario = tmp_path / "short.toml"
    text = (Path(__file__).parents[2] / "hil" / "scenarios" / "waypoint.toml").read_text()
    scenario.write_text(text.replace("duration_s = 12.0", "duration_s = 4.0"))
    camp = runner.invoke(main, ["campaign", str(scenario), "--run-dir", str(tmp_path / "run"), "--episodes", "1",
                                "--random-episodes", "1", "--yes"])
    assert camp.exit_code == 0, camp.output
    out = runner.invoke(main, ["report", str(tmp_path / "run"), "-o", str(tmp_path / "campaign.html")])
    assert out.exit_code == 0, out.output
    for name, least in (("dive", 8), ("campaign", 3)):
        html = (tmp_path / f"{name}.html").read_text()
        assert "http://" not in html and "https://" not in html and "<script" not in html, "opens with no network"
        sizes, errors = _render(tmp_path / f"{name}.html", tmp_path / f"{name}.png")
        assert len(sizes) >= least and all(w > 100 and h > 100 for w, h in sizes), (name, sizes)
        assert errors == [], (name, errors)
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000
