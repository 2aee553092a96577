"""The demo end to end at a small size, and its report in a real browser (headless Chromium)."""

from __future__ import annotations

import os
import re
import shutil
import time
from dataclasses import replace
from pathlib import Path

import pandas as pd
import pytest
from plotly.offline import get_plotlyjs

from muas.data import read_table
from muas.pipeline import STAGES, DemoResult, DemoSettings, run_demo
from muas.simulation.airspace_campaign import TrafficSpec

ARTIFACTS = Path(
    os.environ.get("MUAS_TEST_ARTIFACTS", Path(__file__).parents[1] / "build" / "test-artifacts")
)
# The flags of DEVELOPERS.md (README "Developing"): headless, no sandbox (containers),
# no network side traffic, a fresh profile; software WebGL for plotly's 3-D scenes.
CHROMIUM_FLAGS = (
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--enable-unsafe-swiftshader",
    "--window-size=1280,2000",
)

SMALL = DemoSettings(
    per_class=3,
    epochs=2,
    encounters=2,
    daa_encounters=2,
    trials=200,
    jobs=2,
    airspace=TrafficSpec(n_uavs=3, n_manned=2, area_km=3.0, duration_s=60.0),
)
DAA_METHODS = ["none", "vo-mpc-alert", "risk-mpc"]


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[DemoResult, list[str]]:
    stages: list[str] = []
    result = run_demo(
        replace(SMALL, out_dir=tmp_path_factory.mktemp("demo") / "demo"), stages.append
    )
    return result, stages


def test_demo_writes_every_stage(demo_run: tuple[DemoResult, list[str]]) -> None:
    result, stages = demo_run
    out = result.out_dir
    assert len(stages) == STAGES
    assert result.reused == ()
    assert read_table(out / "maneuvers.parquet").n_trajectories == 15
    table2 = pd.read_csv(out / "table2.csv")
    assert set(table2["model"]) == {"cv", "ctr", "ekf", "cnn", "lstm", "ekf-lstm"}
    assert "average" in set(table2["maneuver"])
    risk = pd.read_csv(out / "risk.csv")
    assert risk["p_total"].between(0, 1).all()
    for png in ("probability.png", "cones.png", "avoidance.png"):
        assert (out / "figures" / png).is_file()
    assert len(list((out / "figures").glob("samples_*.png"))) == 5
    table3 = pd.read_csv(out / "campaign" / "table3.csv")
    assert set(table3["method"]) == {"mpc", "vo-mpc"}
    assert sorted(set(table3["noise"])) == [0.5, 1.0, 2.0]
    assert (table3["n"] == 2).all()
    daa = pd.read_csv(out / "daa" / "daa.csv")
    assert list(daa["method"]) == DAA_METHODS
    assert list(daa["noise"]) == [2.0] * 3
    assert (daa["n"] + daa["failed_runs"] == 2).all()
    assert (pd.read_csv(out / "daa" / "daa_convergence.csv")["method"] != "none").all()
    assert "demo size: 2 encounters per method" in (out / "daa" / "daa.md").read_text()
    text = result.summary.read_text()
    assert "Table 2" in text
    assert "Table 3" in text
    assert "## Detect and avoid (encounter-model suite" in text
    assert sum(line.startswith("- σ = 2 m, ") for line in text.splitlines()) == 3
    page = result.report.read_text()
    # Self-contained: nothing to fetch outside the inlined plotly.js (whose source
    # quotes attribution links as strings).
    rest = page.replace(get_plotlyjs(), "")
    assert "<script src=" not in rest
    assert re.search(r"(?:src|href)=[\"']?(?:https?:)?//", rest) is None
    assert 'id="table2"' in page
    assert 'id="table3"' in page
    assert 'id="daa"' in page


def test_a_rerun_reuses_finished_stages(demo_run: tuple[DemoResult, list[str]]) -> None:
    result, _ = demo_run
    before = (result.out_dir / "table2.csv").stat().st_mtime_ns
    again = run_demo(replace(SMALL, out_dir=result.out_dir))
    assert len(again.reused) == STAGES - 1  # all but the report
    assert (result.out_dir / "table2.csv").stat().st_mtime_ns == before
    changed = run_demo(replace(SMALL, out_dir=result.out_dir, encounters=3))
    assert "running a campaign: 3 encounters per cell (Table 3)" not in changed.reused
    assert (pd.read_csv(result.out_dir / "campaign" / "table3.csv")["n"] == 3).all()


def test_the_report_renders_in_headless_chromium(demo_run: tuple[DemoResult, list[str]]) -> None:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    result, _ = demo_run
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    driver_path = shutil.which("chromedriver")
    assert browser, "install Debian's chromium (bash scripts/bootstrap.sh --dev does)"
    assert driver_path, "install Debian's chromium-driver (bash scripts/bootstrap.sh --dev does)"
    options = webdriver.ChromeOptions()
    options.binary_location = browser
    for flag in CHROMIUM_FLAGS:
        options.add_argument(flag)
    profile = result.out_dir.parent / "chromium-profile"
    options.add_argument(f"--user-data-dir={profile}")
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(executable_path=driver_path), options=options)
    try:
        driver.get(result.report.resolve().as_uri())
        deadline = time.monotonic() + 60
        figures = rendered = 0
        while time.monotonic() < deadline:
            figures, rendered = driver.execute_script(
                "const plots = document.querySelectorAll('.js-plotly-plot');"
                "return [plots.length, [...plots].filter(p => p.querySelector('.main-svg')"
                " && (p.querySelector('.gl-container canvas, .scatterlayer'))).length];"
            )
            if figures and rendered == figures:
                break
            time.sleep(0.5)
        # samples, 5 predictions, cones, probability, avoidance, separation, convergence,
        # the airspace's top view
        assert figures == 1 + 5 + 2 + 2 + 1 + 1
        assert rendered == figures
        sliders = driver.execute_script(
            "return [...document.querySelectorAll('.js-plotly-plot')]"
            ".filter(p => p.layout && p.layout.sliders && p.layout.sliders.length).length"
        )
        assert sliders == 1  # the airspace's time slider
        table2_rows = driver.execute_script("return document.querySelectorAll('#table2 tr').length")
        table3_rows = driver.execute_script("return document.querySelectorAll('#table3 tr').length")
        assert table2_rows == 1 + 6 * 3  # header + 5 classes and the average × 3 metrics
        assert table3_rows == 1 + 3 * 2  # header + 3 noise levels × 2 methods
        daa_methods = driver.execute_script(
            "return [...document.querySelectorAll('#daa tr')].slice(1)"
            ".map(r => r.querySelectorAll('td')[1].textContent)"
        )
        assert daa_methods == DAA_METHODS  # one row per method
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        driver.save_screenshot(str(ARTIFACTS / "report.png"))
        errors = [entry for entry in driver.get_log("browser") if entry["level"] == "SEVERE"]
        assert errors == []
    finally:
        driver.quit()
