"""``foldgen watch RECIPE``: re-run a recipe on every save of it or of any file it reads.

The loop (:class:`Watcher`): load the recipe; solve each variant, warm-started from the nearest
cached equilibrium (:mod:`foldgen.pipeline.warm`), and render a quick preview of it (320 px,
4 spp) into ``<out>/<recipe>/.watch/``; then the full stages (bake, render, which re-use that
solve); then the review page. A save during a run is picked up when the current stage ends
(the next variant or the full stages are not started). A recipe that does not load, or a run
that fails, prints its error and the watcher waits for the next save.

**Which files.** The recipe and its ``extends`` chain (``Recipe.sources``) and every input
file (``Recipe.files``: textures, meshes), compared by mtime and size every ``poll_seconds``
(0.5 s) and taken once they have stayed unchanged for one more poll (editors write in several
steps). Polling, not inotify (``watchfiles``): a recipe reads a handful of files, polling them
costs nothing measurable, needs no dependency and works on network file systems, where
inotify misses other machines' writes.

**The page refreshes by itself.** ``index.html`` is static and opened from ``file://``, where
Chromium refuses ``fetch`` and XMLHttpRequest; a ``<script src>`` still loads. While watching,
the page gets a small script (:data:`PAGE_SCRIPT`, injected before ``</body>`` after every
page write) that adds ``<script src="watch-stamp.js?n">`` once a second. The stamp
(:func:`write_stamp`, rewritten atomically on every state change) calls
``foldgenWatch({...})`` with the state: "solving", "preview" (the preview image is then shown
in a corner box of the page), "done" (a new page generation: the page reloads, keeping its
scroll position as a reload does), "error" (the message is shown) and "stopped" (polling
ends). A later ``foldgen run`` rewrites the page without the script.
"""
from __future__ import annotations

import json
import logging
import os
import threading
import time
from pathlib import Path

from foldgen.errors import FoldgenError, run_context

log = logging.getLogger("foldgen")

STAMP = "watch-stamp.js"
PREVIEW_DIR = ".watch"
PREVIEW_RESOLUTION = (320, 320)
PREVIEW_SPP = 4
POLL_SECONDS = 0.5
MARK = "<!-- foldgen watch -->"

PAGE_SCRIPT = MARK + """
<div id="foldgen-watch" style="position:fixed;right:12px;bottom:12px;z-index:1000;
 max-width:340px;background:#fff;border:1px solid #999;border-radius:6px;padding:6px 8px;
 font:12px system-ui,sans-serif;box-shadow:0 2px 10px rgba(0,0,0,.25)">
<div id="foldgen-watch-state">watching</div>
<img id="foldgen-watch-preview" alt="preview" style="display:none;width:320px;margin-top:4px">
</div>
<script>
(function () {
  var born = __GENERATION__, polls = 0, timer = null, seen = null;
  var state = document.getElementById("foldgen-watch-state");
  var img = document.getElementById("foldgen-watch-preview");
  console.info("foldgen-watch: page generation " + born);
  window.foldgenWatch = function (s) {
    if (!s) return;
    if (s.generation > born) {
      console.info("foldgen-watch: reload for generation " + s.generation);
      clearInterval(timer);
      location.reload();
      return;
    }
    if (s.serial !== seen) {
      seen = s.serial;
      console.info("foldgen-watch: state " + s.state);
    }
    state.textContent = s.message || s.state;
    state.style.color = s.state === "error" ? "#b00" : "#222";
    if (s.state === "preview" && s.preview) {
      img.src = s.preview + "?" + s.serial;
      img.style.display = "block";
    } else if (s.state !== "preview") {
      img.style.display = "none";
    }
    if (s.state === "stopped") {
      clearInterval(timer);
    }
  };
  function poll() {
    var el = document.createElement("script");
    el.src = "__STAMP__?" + (polls++);
    el.onload = el.onerror = function () { el.remove(); };
    document.head.appendChild(el);
  }
  timer = setInterval(poll, 1000);
  poll();
})();
</script>
"""


def write_stamp(recipe_root: Path, state: dict) -> Path:
    """Write ``watch-stamp.js`` (a call of the page's ``foldgenWatch`` with ``state``) through
    a temporary file renamed into place, so the page never reads half of it."""
    path = Path(recipe_root) / STAMP
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{STAMP}.tmp-{os.getpid()}-{threading.get_ident()}")
    body = json.dumps(state, sort_keys=True).replace("</", "<\\/")
    tmp.write_text(f"window.foldgenWatch && window.foldgenWatch({body});\n")
    os.replace(tmp, path)
    return path


def inject_page_script(page: Path, generation: int) -> None:
    """Add :data:`PAGE_SCRIPT` (for page ``generation``) before the page's ``</body>``."""
    page = Path(page)
    text = page.read_text()
    if MARK in text:
        text = text[:text.index(MARK)] + "</body></html>"
    script = PAGE_SCRIPT.replace("__GENERATION__", str(int(generation))).replace(
        "__STAMP__", STAMP)
    where = text.rfind("</body>")
    if where < 0:
        raise FoldgenError(f"{page}: no </body>; expected the review page foldgen writes")
    tmp = page.with_name(f".{page.name}.tmp-{os.getpid()}")
    tmp.write_text(text[:where] + script + text[where:])
    os.replace(tmp, page)


def snapshot(paths) -> dict:
    """``{path: (mtime_ns, size) or None}`` of each path (None: missing)."""
    out: dict[str, tuple[int, int] | None] = {}
    for path in paths:
        try:
            st = os.stat(path)
            out[str(path)] = (st.st_mtime_ns, st.st_size)
        except OSError:
            out[str(path)] = None
    return out


class Watcher:
    """Re-run ``recipe_path`` into ``out_root`` on every save (module docstring).

    Parameters
    ----------
    recipe_path : Path
    out_root : Path
    overrides : sequence of str
        ``--set`` overrides, applied on every load.
    warm_start : bool
        Start re-solves from the nearest cached equilibrium (default; ``--cold`` turns it off).
    preview : bool
        Render the quick preview before the full stages (where ``render.enabled``).
    poll_seconds : float
    stop : threading.Event, optional
        Set it to end :meth:`run` (tests; the command ends on Ctrl-C).
    on_event : callable(dict), optional
        Called with every state written to the stamp.
    progress : bool
        Solver and render progress bars.
    """

    def __init__(self, recipe_path, out_root, overrides=(), *, warm_start=True, preview=True,
                 poll_seconds=POLL_SECONDS, stop=None, on_event=None, progress=True):
        self.recipe_path = Path(recipe_path)
        self.out_root = Path(out_root)
        self.overrides = list(overrides)
        self.warm_start = warm_start
        self.preview = preview
        self.poll_seconds = float(poll_seconds)
        self.stop = stop or threading.Event()
        self.on_event = on_event
        self.progress = progress
        self.watched: list[Path] = [self.recipe_path]
        self.generation = 0
        self.serial = 0
        self.recipe_root: Path | None = None

    # ---------------------------------------------------------------- the loop
    def run(self) -> int:
        """Run, then re-run on every change, until ``stop`` is set or Ctrl-C; returns 0."""
        try:
            while not self.stop.is_set():
                before = snapshot(self.watched)
                self.cycle(before)
                if not self.wait_for_change(self._seen(before)):
                    break
        except KeyboardInterrupt:
            log.info("watch: interrupted")
        finally:
            self.emit("stopped", "not watching (foldgen watch ended)")
        return 0

    def _seen(self, before: dict) -> dict:
        """What the next change is measured against: the files watched during the run as they
        were when it started (a save during the run counts), files the run added to the set
        (new inputs of the recipe) as they are now."""
        now = snapshot(self.watched)
        return {path: before.get(path, state) for path, state in now.items()}

    def wait_for_change(self, seen: dict) -> bool:
        """Poll until a watched file differs from ``seen`` and then holds still for one poll;
        False when ``stop`` was set first."""
        while not self.stop.wait(self.poll_seconds):
            now = snapshot(self.watched)
            if now == seen:
                continue
            if self.stop.wait(self.poll_seconds):
                return False
            if snapshot(self.watched) == now:
                changed = sorted(p for p in now if now[p] != seen.get(p))
                log.info("watch: %s changed; re-running", ", ".join(changed))
                return True
        return False

    def changed_since(self, before: dict) -> bool:
        return snapshot(before) != before

    # ---------------------------------------------------------------- one run
    def cycle(self, before: dict) -> bool:
        """Load and run once; True when the run finished (False: an error, or a save that
        made it stop early)."""
        from foldgen.recipe import expand_variants, load_recipe

        start = time.perf_counter()
        try:
            recipe = load_recipe(self.recipe_path, self.overrides)
            with run_context(recipe.display, None, recipe.files, recipe.base_dir):
                variants = expand_variants(recipe)
        except FoldgenError as exc:
            self._error(exc)
            return False
        self.watched = _unique([self.recipe_path, *recipe.sources, *recipe.files.values()])
        self.recipe_root = self.out_root / recipe.name
        try:
            if self.preview and recipe.model.render.enabled:
                for variant in variants:
                    self._solve_and_preview(recipe, variant)
                    if self.changed_since(before):
                        return False
            self.emit("running", f"{recipe.name}: bake and render "
                                 f"({len(variants)} variant{'s' * (len(variants) != 1)})")
            results = []
            for variant in variants:
                with run_context(recipe.display, variant.id, variant.recipe.files,
                                 recipe.base_dir, where=self.recipe_root):
                    results.append(self._run_variant(variant))
                if self.changed_since(before):
                    return False
            self._write_page()
        except FoldgenError as exc:
            self._error(exc)
            return False
        except Exception as exc:           # a bug must not end an artist's session either
            log.exception("watch: the run failed")
            self._error(exc)
            return False
        for res in results:
            log.info("%s", res.summary_line())
        self.generation += 1
        self.emit("done", f"{recipe.name}: done in {time.perf_counter() - start:.1f} s; "
                          "watching for changes")
        return True

    def _run_variant(self, variant):
        from foldgen.pipeline.run import run_variant

        return run_variant(variant, self.out_root, progress=self.progress,
                           warm_start=self.warm_start)

    def _solve_and_preview(self, recipe, variant):
        from foldgen.pipeline.contracts import SolveOutput
        from foldgen.pipeline.run import ensure_solve
        from foldgen.render.preview import render_preview
        from foldgen.render.variants import choose_variant

        self.emit("solving", f"{recipe.name}/{variant.id}: solving")
        with run_context(recipe.display, variant.id, variant.recipe.files, recipe.base_dir,
                         where=self.recipe_root):
            folder, record, _ = ensure_solve(variant, self.out_root, progress=self.progress,
                                             warm_start=self.warm_start)
            solved = SolveOutput.load(folder)
            rel = f"{PREVIEW_DIR}/{variant.id}.png"
            (self.recipe_root / PREVIEW_DIR).mkdir(parents=True, exist_ok=True)
            render_preview(solved.folded, solved.surface.faces, self.recipe_root / rel,
                           resolution=PREVIEW_RESOLUTION, spp=PREVIEW_SPP,
                           variant=choose_variant(tuple(variant.recipe.model.render.variants)),
                           denoise=variant.recipe.model.render.denoise)
        warm = record.get("warm_start")
        how = f"warm start from {warm['from']}" if warm else "cold start"
        solver = record.get("solver") or {}
        self.emit("preview", f"{recipe.name}/{variant.id}: solved ({how}, "
                             f"{solver.get('iterations', '?')} iterations, "
                             f"{record.get('seconds', 0):.1f} s); bake and render next",
                  preview=rel)

    def _write_page(self):
        from foldgen.pipeline.run import write_review

        page = write_review(self.recipe_root)
        if page is not None:
            inject_page_script(page, self.generation + 1)

    # ---------------------------------------------------------------- reporting
    def _error(self, exc: Exception) -> None:
        log.error("foldgen: error: %s", exc)
        log.info("watch: waiting for the next save of %s",
                 ", ".join(str(p) for p in self.watched))
        self.emit("error", f"error: {exc}")

    def emit(self, state: str, message: str, **extra) -> None:
        """Write the stamp (where the recipe folder is known) and tell ``on_event``."""
        self.serial += 1
        event = {"state": state, "message": message, "generation": self.generation,
                 "serial": self.serial, **extra}
        if self.recipe_root is not None:
            try:
                write_stamp(self.recipe_root, event)
            except OSError as exc:
                log.warning("watch: %s not written: %s", self.recipe_root / STAMP, exc)
        if state in ("solving", "running", "preview"):
            log.info("watch: %s", message)
        if self.on_event is not None:
            self.on_event(event)


def _unique(paths) -> list[Path]:
    out, seen = [], set()
    for p in paths:
        key = os.path.abspath(p)
        if key not in seen:
            seen.add(key)
            out.append(Path(p))
    return out


def watch(recipe_path, out_root, overrides=(), **options) -> int:
    """``foldgen watch``: :class:`Watcher` ``(...).run()``; SIGTERM ends it like Ctrl-C (the
    stamp says "stopped", an unfinished stage leaves nothing behind)."""
    import signal

    def terminate(signum, frame):
        raise KeyboardInterrupt

    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, terminate) if main else None
    try:
        return Watcher(recipe_path, out_root, overrides, **options).run()
    finally:
        if main:
            signal.signal(signal.SIGTERM, previous)
