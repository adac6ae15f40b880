"""Install-time warm-up: compile what the demo needs into the on-disk caches (issue #15).

A fresh install has empty kernel caches, so the first ``foldgen demo`` spends most of its time
compiling: about 35 s of numba kernels (every ``@njit(cache=True)`` of the solver, remesher and
bake) and 25 s of Dr.Jit/LLVM render kernels on a 2-core machine (docs/benchmarks.md, "First
run"). :func:`warm_up` runs the demo recipe at toy sizes (:data:`WARMUP_SET`) once, into a
temporary folder it removes, so those compilations happen during ``make`` instead.

Why a toy run compiles the demo's kernels:

* numba specialises a kernel on its argument *types* (dtype, dimensions, layout), never on
  array sizes, and writes each specialisation to the ``__pycache__`` folder beside the module
  (in an editable install that is the source tree, which persists; ``$NUMBA_CACHE_DIR``
  overrides it). The toy tarp takes the demo's code paths (same growth, so self-contact is
  switched on the same way; same constraints; bake and render on), hence the same types.
* Dr.Jit's kernels (in ``~/.drjit``) are keyed by their traced code, which holds the scene's
  structure, the sampler Mitsuba is given and some sizes as constants: the turntable kernel of
  a 384² film is not the one of a 64² film (measured: a warm-up with 64² renders left the demo
  20 kernels to build, 2.3 s for its turntable kernel alone; with the demo's resolution, 18
  and 2.9 s). So the warm-up keeps the recipe's ``render.resolution`` and ``render.spp`` (the
  sampler is chosen from the count, ``foldgen.render.preview._sampler_for``), and renders one
  turntable frame instead of eight. ``bake.resolution`` is kept too, as measured (no bake
  kernel was missing after the 64² warm-up either; the full-size bake costs the install a
  couple of seconds). What still differs are a dozen small kernels sized by the mesh (20-40
  ms each) and the folded preview's, which depends on the asset's position.

The warm-up never raises for the install's sake: :func:`main` prints what went wrong and
returns 0 (``--strict`` returns 1), so a machine where, say, Mitsuba cannot load still
installs; its first demo then compiles as before.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

#: The demo recipe on a toy surface: a 41 x 41 grid instead of 81 x 81 (λ and Λ scaled with
#: the edges), one turntable frame, a 200-face LOD. Keys that choose a code path (growth,
#: constraints, self-contact, denoising, the comparison sheet) or a size Dr.Jit compiles into
#: its kernels (render resolution and spp; bake resolution, kept as measured) are left as the
#: recipe has them.
WARMUP_SET = ("surface.edge_length=0.025", "folds.wavelength=0.2", "folds.regularity=0.1",
              "render.turntable_frames=1", "bake.lod_faces=200")

DEMO_RECIPE = "tarp.toml"


def demo_recipe() -> Path:
    """The demo's recipe file, ``recipes/tarp.toml`` of the source tree."""
    return Path(__file__).resolve().parents[2] / "recipes" / DEMO_RECIPE


def numba_cache_dir() -> str:
    """Where numba writes this install's kernels: ``$NUMBA_CACHE_DIR``, else the folder numba's
    cache locator picked for one of the solver's kernels (``__pycache__`` beside the module
    when the source tree is writable, a per-user cache folder when it is not)."""
    from foldgen.solver import kernels

    # numba's resolved cache folder; a private attribute, so read defensively
    cache = getattr(kernels.fire_update, "_cache", None)
    return os.environ.get("NUMBA_CACHE_DIR") or str(getattr(cache, "_cache_path", "unknown"))


def warm_up(recipe: Path | None = None, overrides: Sequence[str] = WARMUP_SET) -> dict[str, Any]:
    """Run every variant stage of ``recipe`` (default: the demo) with ``overrides`` once.

    Parameters
    ----------
    recipe : Path, optional
        Recipe file; default :func:`demo_recipe`.
    overrides : sequence of str
        ``key=value`` overrides (``--set``), default :data:`WARMUP_SET`.

    Returns
    -------
    dict
        ``seconds`` (wall, float), ``stages`` (the manifest's seconds per stage, dict),
        ``numba_cache`` (str, see :func:`numba_cache_dir`).

    Raises
    ------
    foldgen.errors.FoldgenError
        Whatever the run raises (a bad override, a failed stage); :func:`main` reports it.
    """
    import json

    from foldgen.pipeline.run import run_variant
    from foldgen.recipe import expand_variants, load_recipe

    start = time.perf_counter()
    path = demo_recipe() if recipe is None else Path(recipe)
    loaded = load_recipe(path, list(overrides))
    variant = expand_variants(loaded)[0]
    with tempfile.TemporaryDirectory(prefix="foldgen-warmup-") as tmp:
        result = run_variant(variant, Path(tmp), force=True, progress=False)
        manifest = json.loads((result.folder / "manifest.json").read_text())
    return {"seconds": time.perf_counter() - start, "stages": manifest.get("timings", {}),
            "numba_cache": numba_cache_dir()}


def run(strict: bool = False) -> int:
    """:func:`warm_up` with one line of report; the exit status of ``foldgen warmup``.

    Returns 0 on success, and on failure unless ``strict`` (then 1): a failed warm-up only
    means the first demo compiles, so it must not fail an install.
    """
    out, err = sys.stdout, sys.stderr
    print("foldgen warm-up: compiling the demo's kernels (numba, Dr.Jit) at toy sizes ...",
          file=out, flush=True)
    try:
        info = warm_up()
    except Exception as exc:  # noqa: BLE001 - any failure is reported, never fatal to make
        print(f"foldgen warm-up failed ({type(exc).__name__}: {exc}); the first "
              "`foldgen demo` will compile its kernels instead", file=err)
        return 1 if strict else 0
    print(f"foldgen warm-up: done in {info['seconds']:.1f} s (numba cache: "
          f"{info['numba_cache']})", file=out)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m foldgen.pipeline.warmup [--strict]``."""
    ap = argparse.ArgumentParser(prog="python -m foldgen.pipeline.warmup",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--strict", action="store_true", help="exit 1 if the warm-up fails")
    args = ap.parse_args(argv)
    import logging

    logging.basicConfig(level=logging.ERROR, format="%(message)s", stream=sys.stderr)
    return run(strict=args.strict)


if __name__ == "__main__":
    sys.exit(main())
