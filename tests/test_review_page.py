"""The review page: content, relative paths, sorting hooks, and a headless Chromium load."""
from __future__ import annotations

import json
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from foldgen.errors import RenderError
from foldgen.render.preview import atomic_save_png
from foldgen.render.review import write_review_page
from foldgen.render.turntable import write_animation


def _variant(root: Path, vid: str, lam: float, gain: float, with_renders=True):
    folder = root / vid
    files = []
    if with_renders:
        rng = np.random.default_rng(len(vid))
        frames = []
        for k in range(2):
            img = rng.integers(0, 255, (12, 16, 3), dtype=np.uint8)
            frames.append(atomic_save_png(img, folder / "renders" / "turntable" / f"frame_{k:03d}.png"))
        write_animation(frames, folder / "renders" / "turntable" / "turntable.webp")
        atomic_save_png(np.full((10, 40, 3), 200, np.uint8), folder / "renders" / "compare.png")
        files = ["renders/turntable/frame_000.png", "renders/turntable/frame_001.png",
                 "renders/turntable/turntable.webp", "renders/compare.png"]
    folder.mkdir(parents=True, exist_ok=True)
    manifest = {"variant_id": vid, "variant_params": {"folds.wavelength": lam, "seed": 1},
                "metrics": {"requested_wavelength": lam, "wavelength": lam * 1.05,
                            "area_gain": gain, "residual": 1e-4, "self_intersections": 0},
                "timings": {"solve": 3.5, "render": 2.0, "total": 6.0},
                "files": files + ["manifest.json"], "mitsuba_variant": "llvm_ad_rgb",
                "render": {"compare": {"difference": {"lod_normal_map": {"rms": 0.0123}}}}}
    (folder / "manifest.json").write_text(json.dumps(manifest))
    return {"variant_id": vid}


class _Collect(HTMLParser):
    def __init__(self):
        super().__init__()
        self.srcs, self.hrefs, self.rows, self.headers = [], [], 0, 0

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.srcs.append(a["src"])
        if tag == "a":
            self.hrefs.append(a["href"])
        self.rows += tag == "tr"
        self.headers += tag == "th"


def test_page_lists_every_variant_with_relative_paths(tmp_path):
    root = tmp_path / "out" / "tarp"
    variants = [_variant(root, "a1b2c3", 0.05, 1.21), _variant(root, "d4e5f6", 0.08, 1.44),
                _variant(root, "0000ff", 0.1, 1.1, with_renders=False)]
    page = write_review_page(root, variants)
    assert page == root / "index.html"
    text = page.read_text()
    p = _Collect()
    p.feed(text)
    assert p.rows == 1 + 3
    assert len(p.srcs) == 6  # thumbnail, turntable and sheet for the two rendered variants
    for src in p.srcs + p.hrefs:
        assert not src.startswith(("/", "file:", "http")), src
        assert (root / src).is_file(), src
    assert "a1b2c3/renders/turntable/turntable.webp" in p.srcs
    for figure in ("0.05", "0.0525", "1.21", "0.0123", "folds.wavelength = 0.05", "llvm_ad_rgb"):
        assert figure in text
    # Sortable: numeric cells carry their exact value; missing ones sort last.
    assert 'data-sort="1.44"' in text and 'class="missing"' in text
    assert "<script>" in text and "http" not in re.sub(r"<!DOCTYPE[^>]*>", "", text)


def test_default_scans_the_folder_and_moving_the_folder_keeps_links(tmp_path):
    root = tmp_path / "r"
    _variant(root, "v1", 0.05, 1.2)
    _variant(root, "v2", 0.07, 1.3)
    write_review_page(root)
    moved = tmp_path / "elsewhere"
    shutil.copytree(root, moved)
    p = _Collect()
    p.feed((moved / "index.html").read_text())
    assert p.rows == 3 and all((moved / s).is_file() for s in p.srcs)


def test_bad_inputs_are_refused(tmp_path):
    with pytest.raises(RenderError, match="recipe folder not found"):
        write_review_page(tmp_path / "missing", [])
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "manifest.json").write_text("{not json")
    with pytest.raises(RenderError, match=r"cannot read .*manifest\.json"):
        write_review_page(tmp_path, [{"variant_id": "x"}])
    with pytest.raises(RenderError, match="neither variant_id nor folder"):
        write_review_page(tmp_path, [{"metrics": {}}])


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def _chromium(args, user_dir, timeout=90):
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
           "--no-first-run", "--disable-background-networking", "--disable-component-update",
           "--disable-sync", "--disable-extensions", "--allow-file-access-from-files",
           f"--user-data-dir={user_dir}", "--virtual-time-budget=5000", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (Debian: apt-get install -y chromium)")
def test_page_loads_in_headless_chromium_with_no_missing_image(tmp_path):
    root = tmp_path / "out" / "tarp"
    variants = [_variant(root, "a1b2c3", 0.05, 1.21), _variant(root, "d4e5f6", 0.08, 1.44)]
    page = write_review_page(root, variants)
    url = page.resolve().as_uri()
    dom = _chromium(["--dump-dom", url], tmp_path / "profile1")
    assert dom.returncode == 0, dom.stderr[-2000:]
    images = re.search(r'data-images="(\d+)"', dom.stdout)
    broken = re.search(r'data-broken-images="(\d+)"', dom.stdout)
    assert images and broken, "the page's load handler did not run:\n" + dom.stdout[:2000]
    assert int(images.group(1)) == 6
    assert int(broken.group(1)) == 0, re.search(r'data-broken-list="([^"]*)"', dom.stdout).group(1)
    shot = tmp_path / "review.png"
    run = _chromium([f"--screenshot={shot}", "--window-size=1400,900", url], tmp_path / "profile2")
    assert run.returncode == 0, run.stderr[-2000:]
    from PIL import Image

    with Image.open(shot) as im:
        assert im.size == (1400, 900)
        arr = np.asarray(im.convert("RGB"))
    assert arr.std() > 10  # not a blank page


@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (Debian: apt-get install -y chromium)")
def test_chromium_sees_a_missing_image(tmp_path):
    """The check above can fail: remove a file the page shows and it is reported."""
    root = tmp_path / "r"
    root.mkdir()
    write_review_page(root, [_variant(root, "v1", 0.05, 1.2)])
    (root / "v1" / "renders" / "compare.png").unlink()
    dom = _chromium(["--dump-dom", (root / "index.html").resolve().as_uri()], tmp_path / "p")
    assert re.search(r'data-broken-images="1"', dom.stdout), dom.stdout[:1500]


def test_relative_recipe_folder_finds_every_image(tmp_path, monkeypatch):
    # `foldgen run -o out` hands the page a relative folder; that once left every cell empty.
    root = tmp_path / "out" / "r"
    _variant(root, "v1", 0.05, 1.2)
    monkeypatch.chdir(tmp_path)
    write_review_page(Path("out") / "r")
    p = _Collect()
    p.feed((root / "index.html").read_text())
    assert p.srcs and all((root / s).is_file() for s in p.srcs)
