"""The HTML reports without a browser (lightcrew.evaluation.report, ``lightcrew report``):
escaping of user input, folders with and without videos, ``lighting_held`` present and absent,
lost shots marked the same way everywhere, the batch table's rows, filters and links, and the
command's refusals. The browser itself: tests/test_report_browser.py.
"""

from __future__ import annotations

import html
import json
import re
import tomllib
from html.parser import HTMLParser
from pathlib import Path

import pytest
from markupsafe import escape
from report_folders import (
    BATCH_RUNS,
    HOSTILE,
    HOSTILE_OOI,
    batch_folder,
    contact_sheet,
    metrics,
    run_folder,
)

from lightcrew.cli import main
from lightcrew.evaluation.report import (
    REPORT_NAME,
    write_batch_report,
    write_run_report,
)
from lightcrew.evaluation.report_common import FAILED_MARK, TEMPLATES
from lightcrew.evaluation.report_run import crop_frame

ROOT = Path(__file__).resolve().parents[1]


class Page(HTMLParser):
    """Every start tag with its attributes, the text, and the inline scripts of a page."""

    def __init__(self, text: str) -> None:
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, dict[str, str | None]]] = []
        self.text: list[str] = []
        self.scripts: list[str] = []
        self._in_script = False
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))
        self._in_script = tag == "script"

    def handle_endtag(self, tag):
        if tag == "script":
            self._in_script = False

    def handle_data(self, data):
        (self.scripts if self._in_script else self.text).append(data)

    def find(self, tag: str, **attrs: str) -> list[dict[str, str | None]]:
        out = []
        for name, found in self.tags:
            if name != tag:
                continue
            if all(
                value in (found.get(key.rstrip("_")) or "").split()
                if key.endswith("_")
                else found.get(key) == value
                for key, value in attrs.items()
            ):
                out.append(found)
        return out

    def has_class(self, tag: str, name: str) -> list[dict[str, str | None]]:
        return [a for t, a in self.tags if t == tag and name in (a.get("class") or "").split()]


def _page(path: Path) -> tuple[str, Page]:
    text = path.read_text(encoding="utf-8")
    return text, Page(text)


def _assert_self_contained(page: Page) -> None:
    for tag, attrs in page.tags:
        for key in ("src", "href"):
            value = attrs.get(key)
            if value is None:
                continue
            assert not re.match(r"^[a-z][a-z0-9+.-]*:", value, re.I), (tag, key, value)
            assert not value.startswith("//"), (tag, key, value)
        assert tag != "link", attrs  # no external stylesheet, font or icon
        if tag == "script":
            assert "src" not in attrs, attrs


def test_run_report_escapes_a_hostile_mission_and_ooi_name(tmp_path: Path) -> None:
    document = metrics(mission=HOSTILE, oois=(HOSTILE_OOI, "pulpit"), fault=True)
    document["events"].append(
        {"t": 25.0, "uav": HOSTILE, "kind": "role_change", "detail": HOSTILE_OOI}
    )
    folder = run_folder(tmp_path / "run", document, sheets=False)
    # A contact sheet whose file name carries the hostile OoI (characters a file name allows)
    sheet = f"segment_00_{HOSTILE_OOI.replace('/', '_')}.png"
    contact_sheet(folder / "lighting" / sheet)
    text, page = _page(write_run_report(folder))

    for raw in (HOSTILE, HOSTILE_OOI, "<script>alert", "<b>bold</b>", "<img src=x"):
        assert raw not in text
    assert str(escape(HOSTILE)) in text
    assert HOSTILE in "".join(page.text)  # shown to the reader as typed ({{ 7*7 }} included)
    assert not page.find("img", src="x")
    assert not [a for _, a in page.tags if any(k.startswith("on") for k in a)]
    assert not [a for t, a in page.tags if t == "b"]
    # The only script is the page's own (the seek links need videos: none here).
    assert page.scripts == [] or all("alert" not in s for s in page.scripts)
    # The sheet's link is percent-encoded and points at the file.
    srcs = [a["src"] for a in page.find("img") if "lighting/" in (a.get("src") or "")]
    assert srcs and all("<" not in s and "#" not in s and "?" not in s for s in srcs)
    from urllib.parse import unquote

    assert unquote(srcs[0]) == f"lighting/{sheet}"
    _assert_self_contained(page)


def test_a_run_without_videos_has_no_video_element_and_says_so(tmp_path: Path) -> None:
    folder = run_folder(tmp_path / "run", metrics(), videos=False)
    text, page = _page(write_run_report(folder))
    assert not page.find("video")
    assert "No video in this folder" in text
    assert page.find("svg", class_="timeline")  # the timeline stands without videos
    assert not page.scripts  # no seek script without a video
    segments = page.has_class("tr", "segment-row")
    assert [a["data-segment"] for a in segments] == ["0", "1"]
    # The frame is cut out of the contact sheet: the first of its five panels.
    frames = [a["src"] for a in page.find("img") if "frame_" in (a.get("src") or "")]
    assert frames == ["report_files/frame_00.png", "report_files/frame_01.png"]
    for src in frames:
        assert (folder / src).is_file()
    for plot in ("plots/trajectories.png", "plots/cost.png", "plots/lighting.png"):
        assert page.find("img", src=plot)
    _assert_self_contained(page)


def test_a_run_with_videos_shows_both_with_the_seek_script(tmp_path: Path) -> None:
    folder = run_folder(tmp_path / "run", metrics(fault=True), videos=True)
    _, page = _page(write_run_report(folder))
    assert [a["src"] for a in page.find("video")] == ["preview.mp4", "overview.mp4"]
    assert len(page.scripts) == 1 and "currentTime" in page.scripts[0]
    seeks = page.has_class("a", "seek")
    assert {a["data-t"] for a in seeks} >= {"0.0", "22.0", "20.0", "21.5"}


def test_lighting_held_absent_says_not_computed(tmp_path: Path) -> None:
    folder = run_folder(tmp_path / "run", metrics())
    text, _ = _page(write_run_report(folder))
    assert "light-hold check not computed" in text
    lit_cells = re.findall(r'data-label="lit %"[^>]*>(.*?)</td>', text, re.S)
    assert len(lit_cells) == 2 and all("not computed" in c for c in lit_cells)
    assert "2 of 2 shots lit" in text


def test_lighting_held_present_shows_lit_share_and_its_lost_shots(tmp_path: Path) -> None:
    folder = run_folder(tmp_path / "run", metrics(held_lost=(False, True)))
    text, page = _page(write_run_report(folder))
    lit_cells = re.findall(r'data-label="lit %"[^>]*>(.*?)</td>', text, re.S)
    assert "93 %" in lit_cells[0] and "88 %" in lit_cells[0]
    assert "41 %" in lit_cells[1] and "blocked 1.5 s" in lit_cells[1]
    assert "not computed" not in "".join(lit_cells)
    assert "p90 21°" in text  # the gate's 90th percentile beside the flight's median
    # Segment 1 is lost by the gate alone: marked like any lost shot.
    rows = page.has_class("tr", "segment-row")
    assert [("failed" in a["class"].split()) for a in rows] == [False, True]
    assert "light hold: fill: lit 41 % &lt; 80 %" in text
    verdict = re.search(r'<p class="verdict[^"]*">(.*?)</p>', text, re.S).group(1)
    assert "1 of 2 shots lit, 1 lost (pulpit: light hold: fill: lit 41 %" in html.unescape(verdict)
    assert "not computed" not in verdict


def test_a_lost_shot_is_marked_the_same_way_wherever_it_appears(tmp_path: Path) -> None:
    folder = run_folder(tmp_path / "run", metrics(lost=(False, True), fault=True))
    text, page = _page(write_run_report(folder))
    # segment row, timeline bar, timeline rect and contact sheet figure: one class + the marker
    failed = [(t, a) for t, a in page.tags if "failed" in (a.get("class") or "").split()]
    kinds = {t for t, _ in failed}
    assert {"tr", "g", "rect", "figure"} <= kinds
    assert all(a.get("data-segment", "1") == "1" for t, a in failed if t == "tr")
    assert text.count(f"{FAILED_MARK} lost") >= 2  # table row and contact sheet caption
    assert f"{FAILED_MARK} pulpit" in text  # the timeline's label
    verdict = re.search(r'<p class="verdict ([^"]*)">', text).group(1)
    assert verdict == "bad"


def test_the_verdict_names_collisions_view_intrusion_and_the_exit(tmp_path: Path) -> None:
    document = metrics(
        collisions=2,
        fov_intrusion_s=1.3,
        exit_status="collision",
        exit_reason="key touched pier_3",
        collision_events=[
            {"t_s": 12.3, "uav": "key", "geom": "key_arm", "other": "pier_3", "distance_m": 0.0}
        ],
    )
    text, page = _page(write_run_report(run_folder(tmp_path / "run", document)))
    verdict = html.unescape(re.search(r'<p class="verdict[^"]*">(.*?)</p>', text, re.S).group(1))
    assert "NOT SAFE: 2 collisions (first: key touched pier_3 at 12.3 s)" in verdict
    assert "a follower in the camera's view for 1.3 s" in verdict
    assert "run ended with collision (key touched pier_3)" in verdict
    assert page.has_class("tr", "cat-collision")  # the collision is in the event table


def test_events_collapse_the_start_up_routine_and_keep_the_rest(tmp_path: Path) -> None:
    text, page = _page(write_run_report(run_folder(tmp_path / "run", metrics(fault=True))))
    shown = page.has_class("tr", "event")
    assert [a["class"].split()[1] for a in shown] == [
        "cat-fault",
        "cat-reaction",
        "cat-mode",
        "cat-detection",
        "cat-fault",
        "cat-reaction",
    ]
    assert "5 routine flight-controller events at the start" in text
    assert page.find("details")


def test_a_segment_the_run_never_reached_is_not_flown(tmp_path: Path) -> None:
    document = metrics(sim_time_s=20.0)
    document["lighting"][1] = {
        k: document["lighting"][1][k]
        for k in (
            "ooi",
            "technique",
            "t_start_s",
            "t_end_s",
            "light_angle_error_deg",
            "light_distance_m",
            "illuminance_lux",
            "followers_in_frame_px",
            "crew_out_s",
            "shot_lost",
        )
    }
    text, page = _page(write_run_report(run_folder(tmp_path / "run", document)))
    rows = page.has_class("tr", "segment-row")
    assert [a["data-status"] for a in rows] == ["lit", "not_flown"]
    assert "1 of 2 shots lit, 1 not flown" in text
    assert page.has_class("rect", "unflown")


def test_an_old_run_folder_with_only_metrics_builds(tmp_path: Path) -> None:
    document = metrics()
    for key in ("lighting_dose_by_ooi", "lighting_scoring", "events", "timing", "faults"):
        document.pop(key)
    folder = tmp_path / "old"
    folder.mkdir()
    (folder / "metrics.json").write_text(json.dumps(document))
    text, page = _page(write_run_report(folder))
    assert len(page.has_class("tr", "segment-row")) == 2
    assert not page.find("img")
    assert "Not recorded in this run folder" in text


def test_crop_frame_cuts_the_first_panel_of_a_contact_sheet(tmp_path: Path) -> None:
    from PIL import Image

    sheet = contact_sheet(tmp_path / "sheet.png")
    frame = crop_frame(sheet, tmp_path / "frame.png")
    assert frame is not None
    with Image.open(frame) as image:
        width, height = image.size
    assert 1.2 < width / height < 1.45  # the panel's 4:3 image
    with Image.open(sheet) as image:
        assert width < image.size[0] / 4
    blank = tmp_path / "blank.png"
    Image.new("RGB", (400, 100), "white").save(blank)
    assert crop_frame(blank, tmp_path / "none.png") is None


def test_batch_report_rows_links_filters_and_run_reports(tmp_path: Path) -> None:
    folder = batch_folder(tmp_path / "batch", mission_name=HOSTILE)
    text, page = _page(write_batch_report(folder))
    rows = page.has_class("tr", "run-row")
    assert len(rows) == len(BATCH_RUNS)
    for attrs, (run_id, mission, seed, faults, parameters, lost, status) in zip(
        rows, BATCH_RUNS, strict=True
    ):
        assert attrs["data-mission"] == Path(mission).stem
        assert attrs["data-seed"] == str(seed)
        assert attrs["data-faults"] == faults
        assert attrs["data-parameters"] == parameters
        assert ("failed" in attrs["class"].split()) == any(lost)
        assert attrs["data-shots"] == ("lost" if any(lost) else "ok")
        if status == "ok":
            link = f"runs/{run_id}/{REPORT_NAME}"
            assert page.find("a", href=link), link
            assert (folder / link).is_file()  # written because it was missing
        else:
            assert page.find("a", href=f"runs/{run_id}/failure.json")
            assert not (folder / "runs" / run_id / REPORT_NAME).exists()
    assert rows[1]["data-kind"] == "follower_stop" and rows[0]["data-kind"] == "none"
    # every filter offers every value of its column
    options = {a.get("data-filter"): None for t, a in page.tags if t in ("select", "input")}
    assert set(options) >= {"mission", "seed", "faults", "kind", "parameters", "shots", "text"}
    values = {a.get("value") for a in page.find("option")}
    assert {"ci_short", "tour", "0", "1", "none", "fill_stop", "default", "fast"} <= values
    assert {"follower_stop"} <= values
    # the sorting/filtering script is inline, and sortable headers are buttons
    assert len(page.scripts) == 1 and "aria-sort" in page.scripts[0]
    assert len([a for t, a in page.tags if t == "th" and "data-col" in a]) == 13
    for plot in ("report_files/lit_rate.png", "report_files/min_clearance.png"):
        assert page.find("img", src=plot) and (folder / plot).stat().st_size > 1000
    verdict = html.unescape(re.search(r'<p class="verdict[^"]*">(.*?)</p>', text, re.S).group(1))
    assert "4 runs: 3 finished, 1 failed, 3 completed" in verdict
    assert "5 of 6 shots lit, 1 lost in 1 run" in verdict
    assert HOSTILE not in text and HOSTILE in "".join(page.text)
    assert "MissionError: bad override" in text
    _assert_self_contained(page)
    # The run reports it wrote escape the hostile name too.
    run_text = (folder / "runs" / BATCH_RUNS[0][0] / REPORT_NAME).read_text()
    assert HOSTILE not in run_text


def test_batch_report_keeps_existing_run_reports(tmp_path: Path) -> None:
    folder = batch_folder(tmp_path / "batch")
    existing = folder / "runs" / BATCH_RUNS[0][0] / REPORT_NAME
    existing.write_text("<!DOCTYPE html><title>kept</title>")
    write_batch_report(folder)
    assert existing.read_text() == "<!DOCTYPE html><title>kept</title>"


def test_report_command_builds_run_and_batch_pages(tmp_path: Path, capsys) -> None:
    run = run_folder(tmp_path / "run", metrics())
    assert main(["report", str(run)]) == 0
    assert (run / REPORT_NAME).is_file()
    assert str(run / REPORT_NAME) in capsys.readouterr().out
    batch = batch_folder(tmp_path / "batch")
    assert main(["report", str(batch)]) == 0
    assert (batch / REPORT_NAME).is_file()


@pytest.mark.parametrize(
    "case", ["missing", "not_a_run", "a_file", "bad_json", "not_an_object", "bad_table", "empty"]
)
def test_report_command_refuses_clearly(tmp_path: Path, capsys, case: str) -> None:
    target = tmp_path / "target"
    if case == "not_a_run":
        target.mkdir()
    elif case == "a_file":
        target.write_text("x")
    elif case in ("bad_json", "not_an_object"):
        target.mkdir()
        (target / "metrics.json").write_text("{" if case == "bad_json" else "[1, 2]")
    elif case == "bad_table":
        target.mkdir()
        (target / "results.parquet").write_bytes(b"not parquet")
    argv = ["report", "" if case == "empty" else str(target)]
    if case == "empty":
        with pytest.raises(SystemExit) as stop:
            main(argv)
        assert stop.value.code == 2
        assert "give a run or batch folder" in capsys.readouterr().err
        return
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Fix:" in err and "Traceback" not in err


def test_templates_are_package_data() -> None:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    patterns = config["tool"]["setuptools"]["package-data"]["lightcrew.evaluation"]
    evaluation = ROOT / config["tool"]["setuptools"]["package-dir"]["lightcrew.evaluation"]
    files = [p for p in TEMPLATES.iterdir() if p.is_file()]
    assert files
    for path in files:
        relative = path.relative_to(evaluation).as_posix()
        assert any(Path(relative).match(p) for p in patterns), f"{relative} would not be installed"
    assert any(d.startswith("jinja2") for d in config["project"]["dependencies"])
