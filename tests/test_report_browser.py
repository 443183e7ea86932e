"""The reports in a real browser: Debian's headless ``chromium`` driven over the DevTools pipe
(tests/browser_helpers.py; no browser download). Where chromium is missing or cannot start,
these tests fail, naming the package; they never skip.

- The report of a real short flight (ci_short, 20 s, with small videos): no console error,
  every image and both videos load, one row per segment, a full-page screenshot saved
  (``$LIGHTCREW_SCREENSHOT_DIR`` when set, else the test's temporary folder).
- Synthetic folders (no flight): a hostile mission name runs no script; a tablet-wide window
  needs no sideways scrolling; the batch table filters and sorts.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from browser_helpers import BrowserError, PageReport, find_chromium, open_page
from report_folders import HOSTILE, HOSTILE_OOI, batch_folder, metrics, run_folder

from lightcrew.cli import main
from lightcrew.evaluation.report import REPORT_NAME, write_batch_report, write_run_report
from lightcrew.paths import scenes_dir

CI_SHORT = scenes_dir() / "saint_nicholas" / "missions" / "ci_short.toml"
SHORT_RUN = ["--duration", "20", "--width", "320", "--height", "240", "--fps", "2", "--quiet"]
SCREENSHOT_DIR_ENV = "LIGHTCREW_SCREENSHOT_DIR"

PAGE_FACTS_JS = """
(() => ({
  title: document.title,
  segments: Array.from(document.querySelectorAll("tr.segment-row")).map(r => r.dataset.segment),
  overflow: document.documentElement.scrollWidth - window.innerWidth,
}))()
"""

BATCH_JS = """
(() => {
  const rows = () => Array.from(document.querySelectorAll("#runs tbody tr"));
  const visible = () => rows().filter(r => !r.hidden).map(r => r.cells[0].dataset.v);
  const set = (key, value) => {
    const f = document.querySelector(`[data-filter="${key}"]`);
    f.value = value; f.dispatchEvent(new Event("change"));
  };
  const out = {};
  set("faults", "fill_stop"); out.fill_stop = visible();
  set("faults", ""); set("seed", "1"); out.seed1 = visible();
  set("seed", ""); set("kind", "follower_stop"); out.kind = visible();
  set("kind", ""); set("parameters", "fast"); out.fast = visible();
  set("parameters", ""); set("shots", "lost"); out.lost = visible();
  set("shots", "");
  const search = document.querySelector('[data-filter="text"]');
  search.value = "tour"; search.dispatchEvent(new Event("input")); out.search = visible();
  search.value = ""; search.dispatchEvent(new Event("input"));
  out.shown = document.getElementById("shown").textContent;
  const clearance = document.querySelectorAll("#runs thead th")[9];
  clearance.querySelector("button").click();
  out.ascending = rows().map(r => r.cells[0].dataset.v);
  out.sort = clearance.getAttribute("aria-sort");
  clearance.querySelector("button").click();
  out.descending = rows().map(r => r.cells[0].dataset.v);
  return out;
})()
"""


@pytest.fixture(scope="module")
def chromium() -> str:
    """The chromium executable; fails (never skips) with the package to install."""
    try:
        return find_chromium()
    except BrowserError as error:
        pytest.fail(str(error), pytrace=False)


def _open(page: Path, **kwargs) -> PageReport:
    try:
        return open_page(page, **kwargs)
    except BrowserError as error:
        pytest.fail(f"chromium could not show {page}: {error}", pytrace=False)


def _screenshot_path(tmp_path: Path, name: str) -> Path:
    folder = os.environ.get(SCREENSHOT_DIR_ENV)
    return (Path(folder) if folder else tmp_path) / name


def _assert_loaded(report: PageReport) -> None:
    assert report.errors == [], report.errors
    assert report.media_ready, (report.images, report.videos)
    for image in report.images:
        assert image["complete"] and image["naturalWidth"] > 0, image
    for video in report.videos:
        assert video["error"] is None and video["readyState"] >= 2, video
        assert video["videoWidth"] > 0 and video["videoHeight"] > 0, video


@pytest.fixture(scope="module")
def short_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("report_run") / "ci_short"
    status = main(["run", str(CI_SHORT), "--out", str(out), *SHORT_RUN])
    assert status == 0, f"lightcrew run exited {status}"
    return out


@pytest.mark.slow
@pytest.mark.render
@pytest.mark.browser
def test_report_of_a_short_run_renders_in_chromium(
    chromium: str, short_run: Path, tmp_path: Path, record_property
) -> None:
    assert main(["report", str(short_run)]) == 0
    page = short_run / REPORT_NAME
    document = json.loads((short_run / "metrics.json").read_text())
    shot = _screenshot_path(tmp_path, "report_ci_short.png")
    report = _open(page, screenshot=shot, expression=PAGE_FACTS_JS)
    record_property("screenshot", str(shot))
    print(f"screenshot of the report: {shot} ({report.version})")

    _assert_loaded(report)
    assert report.dialogs == []
    videos = {v["src"]: v for v in report.videos}
    assert set(videos) == {"preview.mp4", "overview.mp4"}
    for video in videos.values():
        assert (video["videoWidth"], video["videoHeight"]) == (320, 240)
        assert video["duration"] == pytest.approx(20.0, abs=1.0)
    sources = {i["src"] for i in report.images}
    assert {"plots/trajectories.png", "plots/cost.png"} <= sources
    sheets = sorted(p.relative_to(short_run).as_posix() for p in (short_run / "lighting").glob("*"))
    assert sheets and set(sheets) <= sources
    expected = [str(e.get("segment", i)) for i, e in enumerate(document["lighting"])]
    assert report.value["segments"] == expected
    assert shot.is_file() and shot.stat().st_size > 50_000


@pytest.mark.browser
def test_hostile_names_run_no_script_and_a_tablet_needs_no_sideways_scroll(
    chromium: str, tmp_path: Path
) -> None:
    document = metrics(
        mission=HOSTILE, oois=(HOSTILE_OOI, "pulpit"), fault=True, held_lost=(False, True)
    )
    folder = run_folder(tmp_path / "run", document, videos=True)
    page = write_run_report(folder)
    for width in (1280, 768):
        report = _open(page, width=width, expression=PAGE_FACTS_JS)
        _assert_loaded(report)
        assert report.dialogs == []
        assert report.value["title"] != "pwned" and "Saint" not in report.value["title"]
        assert HOSTILE in report.value["title"]  # shown as text, not run
        assert report.value["segments"] == ["0", "1"]
        assert len(report.videos) == 2
        assert report.value["overflow"] <= 0, f"{width} px wide: scrolls sideways"


@pytest.mark.browser
def test_batch_table_filters_and_sorts_in_chromium(chromium: str, tmp_path: Path) -> None:
    folder = batch_folder(tmp_path / "batch")
    page = write_batch_report(folder)
    shot = _screenshot_path(tmp_path, "report_batch.png")
    report = _open(page, expression=BATCH_JS, screenshot=shot)
    _assert_loaded(report)
    facts = report.value
    assert facts["fill_stop"] == ["ci_short-s0-ffill_stop-pdefault"]
    assert facts["seed1"] == ["ci_short-s1-fnone-pfast"]
    assert facts["kind"] == ["ci_short-s0-ffill_stop-pdefault"]
    assert facts["fast"] == ["ci_short-s1-fnone-pfast"]
    assert facts["lost"] == ["ci_short-s0-ffill_stop-pdefault"]
    assert facts["search"] == ["tour-s0-fnone-pdefault"]
    assert facts["shown"] == "4"
    # min clearance 1.2 - 0.1 * seed; the failed run has none and sorts last both ways
    assert facts["sort"] == "ascending"
    assert facts["ascending"][0] == "ci_short-s1-fnone-pfast"
    assert facts["ascending"][-1] == facts["descending"][-1] == "tour-s0-fnone-pdefault"
    assert facts["descending"][2] == "ci_short-s1-fnone-pfast"
    # each run's report, written by the batch report, opens cleanly too
    run_report = _open(folder / "runs" / "ci_short-s0-ffill_stop-pdefault" / REPORT_NAME)
    _assert_loaded(run_report)
