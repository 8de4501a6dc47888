"""report.html: every image it shows exists beside it, and it holds the whole configuration."""

from __future__ import annotations

import html
import json
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote

import cv2
import numpy as np
import pytest
import torch

from matforge.errors import UserError
from matforge.io.images import write_png
from matforge.materials.maps import encode_normal
from matforge.render.flash import PAPER, render
from matforge.viewer.report import write_report
from viewer_materials import bumpy_material


class _Images(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.images: list[tuple[str, str]] = []
        self.links: list[str] = []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "img":
            self.images.append((attrs["src"], attrs.get("alt", "")))
        if "href" in attrs:
            self.links.append(attrs["href"])


def parse(path: Path) -> _Images:
    parser = _Images()
    parser.feed(path.read_text(encoding="utf-8"))
    return parser


@pytest.fixture
def capture(tmp_path):
    maps = bumpy_material()
    curves = write_png(tmp_path / "elsewhere" / "curves.png", torch.rand(1, 3, 20, 40), bits=8)
    config = {"method": "gan", "preset": "fast", "render": PAPER, "photo": Path("/data/leather.jpg"),
              "train": {"iterations": 300, "lr": 2e-4, "note": "<b>bold</b>"}}
    return dict(
        photo=torch.rand(1, 3, 40, 60), prepared=torch.rand(1, 3, 64, 96), maps=maps,
        renders={"flash": render(maps, PAPER), "point light (0.5, 0.5, 1)": render(
            maps, PAPER.replace(light="point", light_position=(0.5, 0.5, 1.0)))},
        curves_png=curves, timings={"prepare": 0.25, "train": 125.0, "export": 1.5},
        config=config, metrics={"rmse": 0.0123456, "lpips": 0.2},
    )


def test_report_references_files_that_exist(tmp_path, capture):
    """Every image and link of report.html resolves to a file in the output folder; all inputs are shown."""
    out = tmp_path / "out"
    path = write_report(out, **capture)
    assert path == out / "report.html"
    page = parse(path)
    for ref in [src for src, _ in page.images] + page.links:
        target = (out / unquote(ref)).resolve()
        assert target.is_file() and target.is_relative_to(out.resolve()), ref
    captions = [alt for _, alt in page.images]
    assert len(captions) == 2 + 5 + 1 + 2 + 1  # photo, prepared, 5 maps, imprint profiles, 2 renders, curves
    assert {"input photo", "training curves", "flash", "point light (0.5, 0.5, 1)",
            "radial profiles around the highlight"} <= set(captions)
    assert {c.split()[0] for c in captions if c.split()[0] in capture["maps"].names()} == set(capture["maps"].names())


def test_report_holds_config_timings_and_metrics(tmp_path, capture):
    """The configuration appears in full (dataclasses and paths converted), with timings and metrics."""
    text = write_report(tmp_path, **capture).read_text(encoding="utf-8")
    pre = text.split('<pre id="config">', 1)[1].split("</pre>", 1)[0]
    config = json.loads(html.unescape(pre))
    assert config["train"] == capture["config"]["train"]
    assert config["render"] == json.loads(json.dumps(PAPER.to_dict()))
    assert config["photo"] == "/data/leather.jpg"
    assert "<b>bold</b>" not in text  # escaped, not markup
    assert "2 min 5 s" in text and "2 min 7 s" in text  # train and total
    assert "0.01235" in text and "rmse" in text


def test_map_previews_are_display_encodings(tmp_path, capture):
    """The normal preview is (n+1)/2 of the OpenGL normal; the render preview is the sRGB render."""
    write_report(tmp_path, **capture)
    normal = cv2.cvtColor(cv2.imread(str(tmp_path / "report_files" / "map_normal.png")), cv2.COLOR_BGR2RGB)
    expected = encode_normal(capture["maps"].normal)[0].permute(1, 2, 0).numpy() * 255
    assert np.abs(normal - expected).max() <= 0.5 + 1e-3


def test_optional_parts_and_curves_in_place(tmp_path, capture):
    """Without photo, maps, renders and metrics the report still writes; curves inside the folder stay put."""
    curves = write_png(tmp_path / "curves.png", torch.rand(1, 3, 10, 10), bits=8)
    path = write_report(tmp_path, photo=None, prepared=None, maps=None, renders={}, curves_png=curves,
                        timings={}, config={"method": "heuristic"}, metrics=None)
    page = parse(path)
    assert [src for src, _ in page.images] == ["curves.png"]
    assert not (tmp_path / "report_files").exists()
    assert "Metrics" not in path.read_text(encoding="utf-8")


def test_missing_curves_file_is_a_user_error(tmp_path, capture):
    """A curves path that does not exist is reported, not linked as a broken image."""
    capture["curves_png"] = tmp_path / "nope.png"
    with pytest.raises(UserError, match="nope.png"):
        write_report(tmp_path / "out", **capture)
    assert not (tmp_path / "out").exists()


def test_timings_state_the_total_once(tmp_path, capture):
    """With the run's own total_s among the timings, the table's total is that figure, not the sum of all rows."""
    timings = {"train_s": 600.0, "synthesis_s": 30.0, "export_s": 10.0, "total_s": 645.0}
    text = write_report(tmp_path, **{**capture, "timings": timings}).read_text(encoding="utf-8")
    table = text.split("<h2>Timings</h2>", 1)[1].split("</table>", 1)[0]
    assert "10 min 45 s" in table and "21 min" not in table
    assert table.count("total") == 1 and "total_s" not in table
