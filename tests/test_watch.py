"""``foldgen watch``: re-runs on saves of the recipe and of its input files, warm-started; bad
edits are reported and watching goes on; Ctrl-C ends it cleanly; the review page reloads
itself in headless Chromium when the stamp says a new page is written."""
from __future__ import annotations

import json
import os
import queue
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from foldgen.pipeline.watch import STAMP, Watcher, inject_page_script, write_stamp
from tiny_recipe import NO_BAKE_NO_RENDER, SHEET

TEXTURED = SHEET.replace("factor = 1.2", 'factor = 1.2\nmagnitude = { type = "image", '
                         'file = "m.png" }')


def _write(path: Path, text: str) -> None:
    """Write ``text`` and move the mtime on by a second, so that a save within the file
    system's timestamp resolution still reads as a change."""
    before = path.stat().st_mtime_ns if path.exists() else 0
    path.write_text(text)
    later = max(before, path.stat().st_mtime_ns) + 1_000_000_000
    os.utime(path, ns=(later, later))


def _texture(path: Path, value: int) -> None:
    Image.fromarray(np.full((8, 8), value, np.uint8)).save(path)
    later = time.time_ns() + 2_000_000_000
    os.utime(path, ns=(later, later))


class _Events:
    def __init__(self):
        self.q: queue.Queue = queue.Queue()
        self.seen: list = []

    def __call__(self, event):
        self.q.put(event)

    def wait(self, state, timeout=60):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                event = self.q.get(timeout=max(0.01, end - time.monotonic()))
            except queue.Empty:
                break
            self.seen.append(event)
            if event["state"] == state:
                return event
        raise AssertionError(f"no {state!r} event in {timeout} s; saw "
                             f"{[e['state'] for e in self.seen]}")


def _manifests(root: Path) -> dict:
    return {p.parent.name: json.loads(p.read_text()) for p in root.glob("*/manifest.json")}


def test_watch_reruns_on_saves_warm_started_and_survives_a_bad_edit(tmp_path):
    recipe = tmp_path / "r.toml"
    _texture(tmp_path / "m.png", 200)
    head = 'name = "w"\nseed = 1\n'
    _write(recipe, head + TEXTURED + NO_BAKE_NO_RENDER)
    events, stop = _Events(), threading.Event()
    watcher = Watcher(recipe, tmp_path / "out", poll_seconds=0.1, stop=stop, on_event=events,
                      progress=False)
    thread = threading.Thread(target=watcher.run, daemon=True)
    thread.start()
    root = tmp_path / "out" / "w"
    try:
        events.wait("done")
        first = _manifests(root)
        assert len(first) == 1 and next(iter(first.values()))["warm_start"] is None
        cold_key = next(iter(first.values()))["stage_keys"]["solve"]

        _write(recipe, head + TEXTURED.replace("factor = 1.2", "factor = 1.25")
               + NO_BAKE_NO_RENDER)
        events.wait("done")
        second = {k: m for k, m in _manifests(root).items() if k not in first}
        assert len(second) == 1
        (manifest,) = second.values()
        assert manifest["warm_start"]["from"] == cold_key
        assert manifest["warm_start"]["transfer"] == "same mesh"

        _write(recipe, head + TEXTURED.replace("factor = 1.2", 'factor = "x"')
               + NO_BAKE_NO_RENDER)
        error = events.wait("error")
        assert "expansion[0].factor" in error["message"]
        assert "expected a number" in error["message"]
        assert thread.is_alive()

        # an input file the recipe reads is watched as well
        _write(recipe, head + TEXTURED + NO_BAKE_NO_RENDER)
        events.wait("done")
        _texture(tmp_path / "m.png", 120)
        events.wait("done")
        assert len(_manifests(root)) == 3
        assert (root / "index.html").is_file()
        assert "foldgen-watch" in (root / "index.html").read_text()
    finally:
        stop.set()
        thread.join(30)
    assert not thread.is_alive()
    assert events.wait("stopped")["state"] == "stopped"
    assert '"state": "stopped"' in (root / STAMP).read_text()


def test_ctrl_c_ends_the_watch_cleanly(tmp_path):
    recipe = tmp_path / "r.toml"
    recipe.write_text('name = "c"\nseed = 1\n' + SHEET + NO_BAKE_NO_RENDER)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "foldgen.cli", "-q", "watch", str(recipe),
                             "-o", str(tmp_path / "out"), "--poll", "0.1"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    stamp = tmp_path / "out" / "c" / STAMP
    try:
        end = time.monotonic() + 60
        while time.monotonic() < end and '"state": "done"' not in (
                stamp.read_text() if stamp.is_file() else ""):
            assert proc.poll() is None, proc.stdout.read()
            time.sleep(0.1)
        assert '"state": "done"' in stamp.read_text()
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, out
    assert "Traceback" not in out
    assert '"state": "stopped"' in stamp.read_text()
    leftovers = [p for p in (tmp_path / "out").rglob("*") if ".tmp-" in p.name]
    assert leftovers == []


# ---- the page in headless Chromium --------------------------------------------------------
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (Debian: apt-get install "
                    "-y chromium; `make test` installs it when run as root with apt)")
def test_review_page_shows_the_preview_and_reloads_on_a_new_page(tmp_path):
    """The page is opened from file:// (no fetch there): it polls the stamp by <script src>,
    shows the preview, reloads when the stamp names a newer page, and stops when told."""
    from foldgen.render.preview import atomic_save_png
    from foldgen.render.review import write_review_page

    root = tmp_path / "w"
    (root / "v1").mkdir(parents=True)
    (root / "v1" / "manifest.json").write_text(json.dumps(
        {"variant_id": "v1", "variant_params": {}, "metrics": {}}))
    atomic_save_png(np.full((8, 8, 3), 128, np.uint8), root / ".watch" / "v1.png")
    page = write_review_page(root)
    inject_page_script(page, 1)
    write_stamp(root, {"state": "preview", "message": "solved", "generation": 1, "serial": 1,
                       "preview": ".watch/v1.png"})
    proc = subprocess.Popen(
        [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
         "--disable-background-networking", "--enable-logging=stderr", "--v=0",
         f"--user-data-dir={tmp_path / 'profile'}", page.as_uri()],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    lines: queue.Queue = queue.Queue()
    console: list = []

    def read():
        for line in proc.stderr:
            if "CONSOLE" in line:
                lines.put(line)

    threading.Thread(target=read, daemon=True).start()

    def expect(text, timeout=30):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                line = lines.get(timeout=0.2)
            except queue.Empty:
                continue
            console.append(line)
            if text in line:
                return
        raise AssertionError(f"no console line with {text!r} in {timeout} s: {console}")

    try:
        expect("foldgen-watch: page generation 1")
        expect("foldgen-watch: state preview")
        page = write_review_page(root)          # the watcher's next page, then its stamp
        inject_page_script(page, 2)
        write_stamp(root, {"state": "done", "message": "done", "generation": 2, "serial": 2})
        expect("foldgen-watch: reload for generation 2")
        expect("foldgen-watch: page generation 2")
        expect("foldgen-watch: state done")
        write_stamp(root, {"state": "stopped", "message": "stopped", "generation": 2,
                           "serial": 3})
        expect("foldgen-watch: state stopped")
    finally:
        proc.kill()
        proc.wait()
    unexpected = [c for c in console if "foldgen-watch:" not in c]
    assert unexpected == [], unexpected
