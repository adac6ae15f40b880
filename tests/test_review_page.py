"""The review page: content, flags against the tolerance table, relative paths, and the page
loaded in headless Chromium (console errors, missing images, width at 1400 px, filters, A/B)."""
from __future__ import annotations

import base64
import json
import os
import queue
import re
import shutil
import subprocess
import threading
import time
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from foldgen.errors import RenderError
from foldgen.render.preview import atomic_save_png
from foldgen.render.review import write_review_page
from foldgen.render.review_checks import TOLERANCES, checks, differences, stage_timings
from foldgen.render.turntable import write_animation

PANELS = ("base", "folded", "lod_normal_map", "lod_displaced")
FAR = ("far_folded", "far_lod_bare", "far_lod_normal_map", "far_lod_displaced")


def _png(path, seed, size=(24, 24)):
    rng = np.random.default_rng(seed)
    return atomic_save_png(rng.integers(0, 255, (*size, 3), dtype=np.uint8), path)


def _variant(root: Path, vid: str, lam: float, gain: float, with_renders=True, *,
             measured=None, self_intersections=0, converged=True, noise=0.022, seed=1):
    """A variant folder shaped like `foldgen run`'s (manifest keys as pipeline/run.py writes)."""
    folder = root / vid
    files = []
    render = None
    if with_renders:
        frames = [_png(folder / "renders" / "turntable" / f"frame_{k:03d}.png", k + len(vid))
                  for k in range(2)]
        write_animation(frames, folder / "renders" / "turntable" / "turntable.webp")
        atomic_save_png(np.full((10, 40, 3), 200, np.uint8), folder / "renders" / "compare.png")
        for k, name in enumerate(PANELS):
            _png(folder / "renders" / "compare_panels" / f"{name}.png", 10 + k)
        for k, name in enumerate(FAR):
            _png(folder / "renders" / "compare_panels" / f"{name}.png", 20 + k, (8, 8))
        for name in ("expansion", "folded"):
            _png(folder / "previews" / f"{name}.png", len(name))
        files = (["renders/turntable/frame_000.png", "renders/turntable/frame_001.png",
                  "renders/turntable/turntable.webp", "renders/compare.png"]
                 + [f"renders/compare_panels/{n}.png" for n in PANELS + FAR]
                 + ["previews/expansion.png", "previews/folded.png"])
        diff = {"distance": 3.0, "spp": 256,
                "lod_normal_map": {"rms": 0.0123}, "lod_bare": {"rms": 0.032},
                "lod_displaced": {"rms": 0.019}}
        if noise is not None:
            diff["noise_floor"] = {"rms": noise}
        render = {"previews": ["previews/expansion.png", "previews/folded.png"],
                  "turntable": {"animation": "renders/turntable/turntable.webp"},
                  "compare": {"path": "renders/compare.png",
                              "panels": [f"renders/compare_panels/{n}.png" for n in PANELS],
                              "difference": diff}}
    folder.mkdir(parents=True, exist_ok=True)
    measured = lam * 1.05 if measured is None else measured
    manifest = {
        "variant_id": vid, "variant_params": {"folds.wavelength": lam, "seed": seed},
        "resolved_recipe": {"solver": {"tolerance": 0.001}},
        "stages_run": ["solve", "render"], "stages_reused": ["bake"],
        "surface": {"vertices": 6561, "faces": 12800},
        "solver": {"method": "fire", "converged": converged, "iterations": 1569,
                   "residual": 9.9e-4 if converged else 0.0076, "stages": 2,
                   "history": [{"stage": 1, "level": 0, "phase": "fold", "iterations": 401,
                                "residual": 0.0094, "converged": True},
                               {"stage": 2, "level": 0, "phase": "fold", "iterations": 974,
                                "residual": 9.3e-4 if converged else 0.0076,
                                "converged": converged},
                               {"stage": 2, "level": 0, "phase": "settle", "iterations": 114,
                                "residual": 9.9e-4, "converged": True}]},
        "bake": {"missed_texels": 199, "covered_texels": 302718, "miss_fraction": 199 / 302718,
                 "lod_faces": 1999},
        "metrics": {"requested_wavelength": lam, "wavelength": measured,
                    "wavelength_error": measured / lam - 1, "wavelength_method": "profile",
                    "ridge_direction_deg": 94.4, "expected_ridge_direction_deg": 90.0,
                    "ridge_direction_error_deg": 4.4, "expected_area_gain": gain,
                    "area_gain": gain * 1.001, "residual": 1e-4,
                    "self_intersections": self_intersections},
        "timings": {"surface": 0.16, "solve": 3.5, "solve_total": 4.0, "bake_cast": 0.1,
                    "bake_total": 2.0, "turntable": 1.5, "compare": 0.4, "render_total": 2.0,
                    "total": 8.0},
        "files": files + ["manifest.json"], "mitsuba_variant": "llvm_ad_rgb", "render": render}
    (folder / "manifest.json").write_text(json.dumps(manifest))
    return {"variant_id": vid}


class _Collect(HTMLParser):
    def __init__(self):
        super().__init__()
        self.srcs, self.hrefs, self.rows, self.cards = [], [], 0, 0

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.srcs.append(a["src"])
        if tag == "a":
            self.hrefs.append(a["href"])
        if tag == "option" and "/" in (a.get("value") or ""):   # the A/B lists
            self.srcs.append(a["value"])
        self.rows += tag == "tr" and "data-vid" in a
        self.cards += tag == "article"


def _parse(text):
    p = _Collect()
    p.feed(text)
    return p


def test_page_lists_every_variant_with_relative_paths(tmp_path):
    root = tmp_path / "out" / "tarp"
    variants = [_variant(root, "a1b2c3", 0.05, 1.21), _variant(root, "d4e5f6", 0.08, 1.44),
                _variant(root, "0000ff", 0.1, 1.1, with_renders=False)]
    page = write_review_page(root, variants)
    assert page == root / "index.html"
    text = page.read_text()
    p = _parse(text)
    assert p.rows == 3 and p.cards == 3
    for src in p.srcs + [h for h in p.hrefs if not h.startswith("#")]:
        assert not src.startswith(("/", "file:", "http")), src
        assert (root / src).is_file(), src
    assert "a1b2c3/renders/turntable/turntable.webp" in p.srcs
    assert "a1b2c3/previews/expansion.png" in p.srcs                 # the expansion field
    assert "d4e5f6/renders/compare_panels/lod_normal_map.png" in p.srcs
    for figure in ("0.05", "0.0525", "+5.0 %", "folds.wavelength = 0.05", "llvm_ad_rgb",
                   "0.012", "0.032", "0.022"):
        assert figure in text, figure
    # Sortable overview: numeric cells carry their exact value; missing ones sort last.
    assert 'data-sort="8.0"' in text and 'data-sort=""' in text
    assert "<script>" in text and "<svg" in text
    assert "http" not in re.sub(r'<!DOCTYPE[^>]*>|xmlns="[^"]*"', "", text)


def test_out_of_tolerance_variant_is_flagged_with_its_tolerance(tmp_path):
    # the scrunchie's figures: λ 31.7 % long, 76 intersecting pairs, not converged
    root = tmp_path / "r"
    _variant(root, "good", 0.1, 1.5)
    _variant(root, "bad", 0.06, 1.4, measured=0.06 * 1.317, self_intersections=76,
             converged=False)
    text = write_review_page(root).read_text()
    card = re.search(r'<article[^>]*id="v-bad".*?</article>', text, re.S).group(0)
    assert 'data-status="flagged"' in card and "3 flags" in card
    assert re.search(r'class="chip">λ error \+31\.7 % <span class="tolc">\(tol \|err\| ≤ 10 %\)',
                     card)
    assert "self-intersections 76" in card and "converged no" in card
    good = re.search(r'<article[^>]*id="v-good".*?</article>', text, re.S).group(0)
    assert 'data-status="pass"' in good and 'class="chip"' not in good
    # the overview's cells: red with the tolerance in their title
    row = re.search(r'<tr data-vid="bad".*?</tr>', text, re.S).group(0)
    assert re.search(r'class="num flag" data-sort="0\.31[67]\d*" title="tolerance \|err\| ≤ 10 %"',
                     row)


def test_checks_follow_the_tolerance_table():
    base = {"metrics": {"requested_wavelength": 0.1, "wavelength": 0.109, "area_gain": 1.5,
                        "expected_area_gain": 1.5, "self_intersections": 0,
                        "ridge_direction_error_deg": 9.9},
            "solver": {"converged": True}, "bake": {"missed_texels": 4, "covered_texels": 1000}}
    by = {c["key"]: c for c in checks(base)}
    assert set(by) == set(TOLERANCES)
    assert [by[k]["state"] for k in TOLERANCES] == ["ok", "ok", "ok", "ok", "ok", "ok"]
    base["metrics"].update(wavelength=0.111, ridge_direction_error_deg=10.5, area_gain=1.59,
                           self_intersections=1)
    base["solver"]["converged"] = False
    base["bake"]["missed_texels"] = 6
    by = {c["key"]: c for c in checks(base)}
    assert all(c["state"] == "flag" for c in by.values()), by
    assert by["area"]["text"] == "+6.0 %" and by["missed_texels"]["text"] == "0.60 %"
    # absent figures are "not measured", never a pass
    by = {c["key"]: c for c in checks({"metrics": {"metrics_error": "no fold band"}})}
    assert {c["state"] for c in by.values()} == {"na"}
    assert by["wavelength"]["detail"] == "no fold band"


def test_crossings_an_artist_mesh_had_at_rest_are_not_flagged():
    # the teapot crosses itself 171 times at rest: the check reads the pairs the solve made
    m = {"metrics": {"self_intersections": 171, "self_intersections_base": 171,
                     "self_intersections_created": 0}, "surface": {"faces": 9000}}
    si = {c["key"]: c for c in checks(m)}["self_intersections"]
    assert si["state"] == "ok" and si["text"] == "0" and "171 at rest" in si["detail"]
    m["metrics"].update(self_intersections=190, self_intersections_created=19)
    si = {c["key"]: c for c in checks(m)}["self_intersections"]
    assert si["state"] == "flag" and si["text"] == "19" and "190 in all" in si["detail"]
    # where the manifest has them, the pairs on crossing curves of the solve's own are read:
    # the input's curve slid onto 15 new pairs, 4 are on a curve the solve made
    m["metrics"].update(self_intersections_new_curves=4)
    si = {c["key"]: c for c in checks(m)}["self_intersections"]
    assert si["state"] == "flag" and si["text"] == "4" and "19 not crossing at rest" in si["detail"]
    m["metrics"].update(self_intersections_new_curves=0)
    assert {c["key"]: c for c in checks(m)}["self_intersections"]["state"] == "ok"
    # a manifest from before the split: the total, as before
    si = {c["key"]: c for c in checks({"metrics": {"self_intersections": 3}})}["self_intersections"]
    assert si["state"] == "flag" and si["text"] == "3"


def test_a_check_not_measured_is_neither_pass_nor_flag(tmp_path):
    root = tmp_path / "r"
    _variant(root, "v1", 0.05, 1.2)
    m = json.loads((root / "v1" / "manifest.json").read_text())
    m["metrics"]["ridge_direction_error_deg"] = m["metrics"]["expected_ridge_direction_deg"] = None
    (root / "v1" / "manifest.json").write_text(json.dumps(m))
    text = write_review_page(root).read_text()
    assert 'data-status="partial"' in text and "no flag · 1 not measured" in text
    assert "no expected direction (radial or isotropic growth)" in text


def test_differences_beside_bare_lod_and_noise_floor():
    d = differences({"render": {"compare": {"difference": {
        "lod_normal_map": {"rms": 0.027}, "lod_bare": {"rms": 0.032},
        "noise_floor": {"rms": 0.022}}}}})
    assert d["lod_displaced"] is None and "recovers 50 %" in d["verdict"]
    d = differences({"metrics": {"render_difference_lod_normal_map": 0.02,
                                 "render_difference_noise_floor": 0.022}})
    assert "within noise" in d["verdict"]
    d = differences({"metrics": {"render_difference_lod_normal_map": 0.02,
                                 "render_difference_lod_bare": 0.03}})
    assert d["noise_floor"] is None and "noise floor not measured" in d["verdict"]


def test_noise_floor_not_measured_is_said_and_total_time_is_a_number(tmp_path):
    root = tmp_path / "r"
    _variant(root, "v1", 0.05, 1.2, noise=None)
    text = write_review_page(root).read_text()
    assert "noise floor not measured" in text and ">not measured<" in text
    assert '<span class="total">8.0 s</span>' in text
    t = stage_timings({"timings": {"solve_total": 3.0, "bake_total": 1.0, "turntable": 2.0}})
    assert t["total"] == 6.0 and t["total_summed"]          # no "total": the stages' sum
    assert [s for s, *_ in t["stages"]] == ["solve", "bake", "render"]


def test_spectrum_is_drawn_when_recorded_and_said_absent_otherwise(tmp_path):
    root = tmp_path / "r"
    _variant(root, "v1", 0.1, 1.5)
    text = write_review_page(root).read_text()
    assert "spectrum not recorded in the manifest" in text
    m = json.loads((root / "v1" / "manifest.json").read_text())
    lam = np.linspace(0.03, 0.3, 40)
    m["metrics"]["spectrum"] = {"wavelength": lam.tolist(),
                                "power": np.exp(-((lam - 0.1) / 0.02) ** 2).tolist()}
    (root / "v1" / "manifest.json").write_text(json.dumps(m))
    text = write_review_page(root).read_text()
    assert "power spectrum of the heights" in text and "spectrum not recorded" not in text


def test_filters_list_each_parameter_and_failed_variants_from_batch(tmp_path):
    root = tmp_path / "r"
    _variant(root, "v1", 0.05, 1.2, seed=1)
    _variant(root, "v2", 0.08, 1.2, seed=2)
    (root / "logs").mkdir()
    (root / "logs" / "v3.log").write_text("boom")
    (root / "batch.json").write_text(json.dumps({"recipe": "r", "variants": [
        {"variant_id": "v1", "status": "done"},
        {"variant_id": "v3", "status": "failed", "params": {"folds.wavelength": 0.2, "seed": 1},
         "error": "SolverError: diverged", "log": str(root / "logs" / "v3.log")}]}))
    text = write_review_page(root).read_text()
    assert '<select class="f-param" data-param="folds.wavelength">' in text
    assert '<option value="0.05">0.05</option><option value="0.08">0.08</option>' in text
    assert '<option value="failed">failed</option>' in text
    assert "Failed variants (1)" in text              # what tests/test_batch.py reads
    item = re.search(r'<li id="v-v3".*?</li>', text, re.S).group(0)
    assert "SolverError: diverged" in item and 'href="logs/v3.log"' in item


def test_default_scans_the_folder_and_moving_the_folder_keeps_links(tmp_path):
    root = tmp_path / "r"
    _variant(root, "v1", 0.05, 1.2)
    _variant(root, "v2", 0.07, 1.3)
    write_review_page(root)
    moved = tmp_path / "elsewhere"
    shutil.copytree(root, moved)
    p = _parse((moved / "index.html").read_text())
    assert p.rows == 2 and all((moved / s).is_file() for s in p.srcs)


def test_bad_inputs_are_refused(tmp_path):
    with pytest.raises(RenderError, match="recipe folder not found"):
        write_review_page(tmp_path / "missing", [])
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "manifest.json").write_text("{not json")
    with pytest.raises(RenderError, match=r"cannot read .*manifest\.json"):
        write_review_page(tmp_path, [{"variant_id": "x"}])
    with pytest.raises(RenderError, match="neither variant_id nor folder"):
        write_review_page(tmp_path, [{"metrics": {}}])


def test_relative_recipe_folder_finds_every_image(tmp_path, monkeypatch):
    # `foldgen run -o out` hands the page a relative folder; that once left every cell empty.
    root = tmp_path / "out" / "r"
    _variant(root, "v1", 0.05, 1.2)
    monkeypatch.chdir(tmp_path)
    write_review_page(Path("out") / "r")
    p = _parse((root / "index.html").read_text())
    assert p.srcs and all((root / s).is_file() for s in p.srcs)


# ---- headless Chromium -------------------------------------------------------------------

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None, reason="chromium not installed (Debian: apt-get install -y chromium; "
                             "`make test` installs it when run as root with apt)")
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-extensions", "--hide-scrollbars", "--mute-audio")


class Browser:
    """Headless Chromium driven through the DevTools protocol over ``--remote-debugging-pipe``
    (JSON messages separated by NUL on fds 3 and 4): no websocket client, no dependency."""

    def __init__(self, user_dir: Path, width=1400, height=900):
        to_chrome, self._w = os.pipe()
        self._r, from_chrome = os.pipe()
        # bash, not sh: dash takes single-digit file descriptors only
        cmd = [shutil.which("bash") or "/bin/bash", "-c",
               f'exec "$0" "$@" 3<&{to_chrome} 4>&{from_chrome}', CHROMIUM,
               *FLAGS, f"--user-data-dir={user_dir}", "--remote-debugging-pipe",
               f"--window-size={width},{height}", "about:blank"]
        self.proc = subprocess.Popen(cmd, pass_fds=(to_chrome, from_chrome),
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(to_chrome)
        os.close(from_chrome)
        self._id, self._replies, self.events = 0, {}, queue.Queue()
        self._lock = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()
        target = self.call("Target.createTarget", url="about:blank")["targetId"]
        self.session = self.call("Target.attachToTarget", targetId=target,
                                 flatten=True)["sessionId"]
        for domain in ("Page", "Runtime", "Log"):
            self.call(f"{domain}.enable", session=True)
        self.call("Emulation.setDeviceMetricsOverride", session=True, width=width,
                  height=height, deviceScaleFactor=1, mobile=False)

    def _read(self):
        buf = b""
        with os.fdopen(self._r, "rb", buffering=0) as fh:
            while chunk := fh.read(65536):
                buf += chunk
                *messages, buf = buf.split(b"\0")
                for raw in messages:
                    msg = json.loads(raw)
                    if "id" in msg:
                        with self._lock:
                            self._replies[msg["id"]] = msg
                            self._lock.notify_all()
                    else:
                        self.events.put(msg)

    def call(self, method, session=False, timeout=60, **params):
        with self._lock:
            self._id += 1
            mid = self._id
        msg = {"id": mid, "method": method, "params": params}
        if session:
            msg["sessionId"] = self.session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        with self._lock:
            if not self._lock.wait_for(lambda: mid in self._replies, timeout):
                raise TimeoutError(f"no reply to {method} in {timeout} s")
            reply = self._replies.pop(mid)
        if "error" in reply:
            raise RuntimeError(f"{method}: {reply['error']}")
        return reply.get("result", {})

    def eval(self, expression):
        r = self.call("Runtime.evaluate", session=True, expression=expression,
                      returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in r:
            raise RuntimeError(f"{expression}: {r['exceptionDetails']}")
        return r["result"].get("value")

    def open(self, url, timeout=60):
        """Navigate and wait for the page's load handler (``data-ready``)."""
        self.call("Page.navigate", session=True, url=url)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.eval("document.body && document.body.getAttribute('data-ready')") == "1":
                return
            time.sleep(0.1)
        raise TimeoutError(f"{url} did not finish loading in {timeout} s")

    def errors(self) -> list:
        """Console errors, uncaught exceptions and failed loads seen so far."""
        out = []
        while True:
            try:
                ev = self.events.get_nowait()
            except queue.Empty:
                return out
            p = ev.get("params", {})
            if ev.get("method") == "Runtime.exceptionThrown":
                d = p["exceptionDetails"]
                out.append(f'{d.get("text", "")} {(d.get("exception") or {}).get("description", "")}')
            elif ev.get("method") == "Runtime.consoleAPICalled" and p.get("type") in ("error",
                                                                                       "assert"):
                out.append(" ".join(str(a.get("value", a.get("description")))
                                    for a in p.get("args", [])))
            elif ev.get("method") == "Log.entryAdded" and p["entry"].get("level") == "error":
                out.append(f'{p["entry"].get("text")} {p["entry"].get("url", "")}')

    def screenshot(self, path: Path, full_page=False):
        params = {"format": "png"}
        if full_page:
            w = self.eval("document.documentElement.scrollWidth")
            h = self.eval("document.documentElement.scrollHeight")
            params.update(captureBeyondViewport=True,
                          clip={"x": 0, "y": 0, "width": w, "height": h, "scale": 1})
        data = self.call("Page.captureScreenshot", session=True, **params)["data"]
        Path(path).write_bytes(base64.b64decode(data))
        return path

    def close(self):
        try:
            self.call("Browser.close", timeout=10)
        except (RuntimeError, TimeoutError, OSError):
            pass    # teardown only: a browser that will not close politely is killed below
        try:
            self.proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        os.close(self._w)


@pytest.fixture
def browser(tmp_path):
    b = Browser(tmp_path / "profile")
    yield b
    b.close()


def _sweep(root: Path):
    """Two good variants, one out of tolerance (the scrunchie's figures), one failed."""
    _variant(root, "a1b2c3", 0.05, 1.21, seed=1)
    _variant(root, "d4e5f6", 0.08, 1.44, seed=2)
    _variant(root, "bad000", 0.06, 1.4, measured=0.06 * 1.317, self_intersections=76,
             converged=False, seed=1)
    (root / "batch.json").write_text(json.dumps({"recipe": "tarp", "variants": [
        {"variant_id": "fail01", "status": "failed", "params": {"folds.wavelength": 0.2,
                                                                "seed": 2},
         "error": "SolverError: diverged"}]}))
    return write_review_page(root)


@needs_chromium
def test_page_in_headless_chromium(tmp_path, browser):
    """No console error, no missing image, 1400 px wide, flags shown, filters and A/B work."""
    page = _sweep(tmp_path / "out" / "tarp")
    browser.open(page.resolve().as_uri())
    assert browser.errors() == []
    body = browser.eval("(() => { const b = document.body; return {images: +b.dataset.images, "
                        "broken: +b.dataset.brokenImages, list: b.dataset.brokenList, "
                        "console: +b.dataset.consoleErrors}; })()")
    assert body["broken"] == 0, body["list"]
    assert body["console"] == 0
    # per variant: turntable, 2 previews, 4 panels, 4 far panels, its overview thumbnail; A/B: 4
    assert body["images"] == 3 * 12 + 4
    # Fits 1400 px: nothing wider than the window, every card inside it.
    assert browser.eval("document.documentElement.scrollWidth") <= 1400
    assert browser.eval("Math.max(...[...document.querySelectorAll('article, table')].map("
                        "e => e.getBoundingClientRect().right))") <= 1400
    # The out-of-tolerance variant: its flags, each with its tolerance, visible on screen.
    chips = browser.eval("[...document.querySelectorAll('#v-bad000 .chip')].map("
                         "c => c.offsetWidth > 0 ? c.textContent : '')")
    assert chips == ["λ error +31.7 % (tol |err| ≤ 10 %)", "self-intersections 76 (tol = 0)",
                     "converged no (tol residual ≤ tol)"]
    assert browser.eval("document.querySelectorAll('#v-a1b2c3 .chip').length") == 0
    assert browser.eval("document.querySelector('#failed h2').textContent") == "Failed variants (1)"
    assert browser.eval("document.querySelector('#v-fail01 .badge').textContent") == "failed"
    # Filters: status, then a parameter.
    shown = ("[...document.querySelectorAll('article.card, #failed li')].filter("
             "c => c.offsetParent).map(c => c.dataset.vid).sort().join(' ')")
    browser.eval("(() => { const s = document.getElementById('f-status'); s.value = 'flagged'; "
                 "s.dispatchEvent(new Event('change')); })()")
    assert browser.eval(shown) == "bad000"
    browser.eval("(() => { const s = document.getElementById('f-status'); s.value = ''; "
                 "s.dispatchEvent(new Event('change')); const p = document.querySelector("
                 "'select[data-param=\"seed\"]'); p.value = '2'; "
                 "p.dispatchEvent(new Event('change')); })()")
    assert browser.eval(shown) == "d4e5f6 fail01"
    assert browser.eval("document.getElementById('f-count').textContent") == "showing 2 of 4 variants"
    # A/B: a card's button opens the viewer on its high-res and LOD panels; the slider moves
    # the wipe.
    assert browser.eval("document.getElementById('ab').open") is False
    browser.eval("document.querySelector('#v-d4e5f6 .abbtn').click()")
    assert browser.eval("document.getElementById('ab').open") is True
    assert browser.eval("document.getElementById('ab').getBoundingClientRect().right") <= 1400
    srcs = browser.eval("[...document.querySelectorAll('#ab-view img')].map(i => i.getAttribute('src'))")
    assert srcs == ["d4e5f6/renders/compare_panels/lod_normal_map.png",
                    "d4e5f6/renders/compare_panels/folded.png"]
    browser.eval("(() => { const w = document.getElementById('ab-wipe'); w.value = '20'; "
                 "w.dispatchEvent(new Event('input')); })()")
    assert browser.eval("document.getElementById('ab-top').style.clipPath") == "inset(0px 80% 0px 0px)"
    browser.eval("document.getElementById('ab-close').click()")
    assert browser.eval("document.getElementById('ab').open") is False
    # Sorting by total time keeps rows and cards in step.
    browser.eval("[...document.querySelectorAll('table.overview th')].find("
                 "h => h.textContent === 'λ error').click()")
    rows = browser.eval("[...document.querySelectorAll('table.overview tbody tr')].map(r => r.dataset.vid)")
    cards = browser.eval("[...document.querySelectorAll('article.card')].map(c => c.dataset.vid)")
    assert rows[-2:] == ["bad000", "fail01"]                        # largest error, then missing
    assert cards == rows[:-1]                                       # fail01 has no card
    assert browser.errors() == []
    shot = browser.screenshot(tmp_path / "review.png")
    from PIL import Image

    with Image.open(shot) as im:
        assert im.size == (1400, 900)
        assert np.asarray(im.convert("RGB")).std() > 10  # not a blank page


@needs_chromium
def test_chromium_sees_a_missing_image_and_a_script_error(tmp_path, browser):
    """The checks above can fail: a removed file and a thrown error are both reported."""
    root = tmp_path / "r"
    root.mkdir()
    page = write_review_page(root, [_variant(root, "v1", 0.05, 1.2)])
    (root / "v1" / "renders" / "compare_panels" / "lod_displaced.png").unlink()
    text = page.read_text().replace("</body>", "<script>notDefined();</script></body>")
    page.write_text(text)
    browser.open(page.resolve().as_uri())
    assert browser.eval("document.body.dataset.brokenImages") == "1"
    assert browser.eval("document.body.dataset.consoleErrors") == "1"
    errors = " ".join(browser.errors())
    assert "notDefined" in errors and "ERR_FILE_NOT_FOUND" in errors, errors


def test_a_card_shows_the_growth_turntable_and_where_a_warm_start_came_from(tmp_path):
    from foldgen.render.review_cards import card

    folder = tmp_path / "v1"
    (folder / "renders" / "growth").mkdir(parents=True)
    (folder / "renders" / "growth" / "growth.webp").write_bytes(b"RIFF")
    v = {"folder": str(folder), "variant_id": "v1", "metrics": {}, "solver": {},
         "warm_start": {"from": "abc123", "transfer": "same mesh"}}
    html_card, _, _, _ = card(v, tmp_path)
    assert 'src="v1/renders/growth/growth.webp"' in html_card
    assert "growth (solver stages)" in html_card
    assert "warm start from solve <code>abc123</code>" in html_card
    cold, _, _, _ = card(dict(v, warm_start=None), tmp_path)
    assert "warm start" not in cold
