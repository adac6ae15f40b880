"""The ``foldgen`` command: run, watch, batch, validate, demo, warmup, keys.

Every user error (a foldgen.errors.FoldgenError) is printed as one message and ends the process
with exit status 2; nothing is written in that case because every stage writes into a temporary
folder that is renamed into place only on success.
"""
from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

import foldgen
from foldgen.errors import FoldgenError, run_context

log = logging.getLogger("foldgen")

DEMO_RECIPE = "tarp.toml"


def _recipes_dir() -> Path:
    """The recipes shipped with the source tree (the demo's home)."""
    return Path(__file__).resolve().parent.parent / "recipes"


def _add_run_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("-o", "--out", default="out", help="output root (default: out)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a recipe key, e.g. --set folds.wavelength=0.03 (repeatable)")
    p.add_argument("--force", action="store_true", help="re-run variants whose output exists")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="foldgen",
        description="Folds, wrinkles, gathers and blisters from expansion textures.")
    parser.add_argument("--version", action="version", version=f"foldgen {foldgen.__version__}")
    parser.add_argument("-q", "--quiet", action="store_true", help="only errors")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug output")
    sub = parser.add_subparsers(dest="command", required=True)

    p_run = sub.add_parser("run", help="run a recipe (every variant)")
    p_run.add_argument("recipe", type=Path)
    _add_run_options(p_run)

    p_watch = sub.add_parser("watch", help="re-run a recipe on every save of it or of a file "
                             "it reads (quick preview first, review page refreshes itself)")
    p_watch.add_argument("recipe", type=Path)
    p_watch.add_argument("-o", "--out", default="out", help="output root (default: out)")
    p_watch.add_argument("--set", dest="overrides", action="append", default=[],
                         metavar="KEY=VALUE", help="override a recipe key (repeatable)")
    p_watch.add_argument("--cold", action="store_true",
                         help="solve every change from the base surface (default: warm start "
                              "from the nearest cached equilibrium, docs/lookdev.md)")
    p_watch.add_argument("--no-preview", action="store_true",
                         help="skip the quick preview before the full stages")
    p_watch.add_argument("--poll", type=float, default=0.5, metavar="SECONDS",
                         help="how often the files are checked (default 0.5)")

    p_demo = sub.add_parser("demo", help=f"run recipes/{DEMO_RECIPE}")
    _add_run_options(p_demo)

    p_warm = sub.add_parser("warmup", help="compile the demo's kernels into the on-disk caches "
                            "(run by `make` after the install; a failure is reported, not fatal)")
    p_warm.add_argument("--strict", action="store_true", help="exit 1 if the warm-up fails")

    p_batch = sub.add_parser("batch", help="run every variant of several recipes in parallel")
    p_batch.add_argument("recipes", type=Path, nargs="+")
    _add_run_options(p_batch)
    p_batch.add_argument("-j", "--jobs", type=int, default=1, help="parallel processes (local)")
    p_batch.add_argument("--executor", choices=("local", "dask"), default="local")
    p_batch.add_argument("--scheduler", help="Dask scheduler address (with --executor dask); "
                         "workers must see the output folder at the same path")

    p_val = sub.add_parser("validate", help="check recipes without running them")
    p_val.add_argument("recipes", type=Path, nargs="+")
    p_val.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")

    p_keys = sub.add_parser("keys", help="list every recipe key with type, default and meaning")
    p_keys.add_argument("--markdown", action="store_true", help="markdown tables (docs page)")

    p_verify = sub.add_parser("verify", help="re-hash every stage and variant folder; exit 2 "
                              "if anything was changed or is missing")
    p_verify.add_argument("recipes", nargs="*", help="recipe names or files (default: all)")
    p_verify.add_argument("-o", "--out", default="out", help="output root (default: out)")

    p_clean = sub.add_parser("clean", help="remove temporaries of dead runs")
    p_clean.add_argument("-o", "--out", default="out", help="output root (default: out)")
    p_clean.add_argument("--stages", action="store_true",
                         help="also remove cached stages that no finished variant uses")
    return parser


def _configure_logging(quiet: bool, verbose: bool) -> None:
    level = logging.ERROR if quiet else logging.DEBUG if verbose else logging.INFO
    logging.basicConfig(level=level, format="%(message)s", stream=sys.stderr)


def _cmd_validate(args) -> int:
    from foldgen.recipe import expand_variants, load_recipe

    failures = []
    for path in args.recipes:
        try:
            recipe = load_recipe(path, args.overrides)
            n = len(expand_variants(recipe))
            print(f"{path}: ok ({n} variant{'s' if n != 1 else ''})")
        except FoldgenError as exc:
            failures.append(str(exc))
    if failures:
        print("\n".join(failures), file=sys.stderr)
        return 2
    return 0


def _check_out(out: Path) -> None:
    """``-o`` must be a folder, or a path where one can be made (no file on the way)."""
    path = out
    while not (path.exists() or path.is_symlink()):
        if path.parent == path:
            return
        path = path.parent
    if not path.is_dir():
        where = "is a file" if path == out else f"cannot be made: {path} is a file"
        raise FoldgenError(f"-o {out}: {where}; expected a folder (it is made if missing)")


def _write_reviews(out: Path, names, *, unchanged: bool = False) -> None:
    """(Re)write the review pages of recipe folders ``names`` under ``out``.

    ``unchanged`` (every variant was cached): only pages that are missing are written, so a
    run that needs to write nothing does not fail on a full or read-only disk.
    """
    from foldgen.pipeline.run import write_review

    for name in names:
        if unchanged and (out / name / "index.html").is_file():
            continue
        with run_context(f"-o {out}", where=out / name):
            write_review(out / name)


def _cmd_run(recipe_path: Path, args) -> int:
    from foldgen.pipeline.run import run_variant
    from foldgen.recipe import expand_variants, load_recipe

    recipe = load_recipe(recipe_path, args.overrides)
    out = Path(args.out)
    _check_out(out)
    existed = out.exists()
    results = []
    try:
        with run_context(recipe.display, None, recipe.files, recipe.base_dir):
            variants = expand_variants(recipe)
        for variant in variants:
            # Errors name the recipe file, the variant and the key of a failing input file.
            with run_context(recipe.display, variant.id, variant.recipe.files, recipe.base_dir,
                             where=out / recipe.name):
                results.append(run_variant(variant, out, force=args.force,
                                           progress=not args.quiet))
        _write_reviews(out, [recipe.name], unchanged=all(r.status == "cached" for r in results))
    except BaseException:
        # A failed run leaves nothing behind, not even the output folder it created.
        if not existed and out.is_dir() and not any(out.iterdir()):
            out.rmdir()
        raise
    for res in results:
        log.info("%s", res.summary_line())
    return 0


def _cmd_watch(args) -> int:
    from foldgen.pipeline.watch import watch

    if not args.poll > 0:
        raise FoldgenError(f"--poll must be a positive number of seconds, got {args.poll}")
    out = Path(args.out)
    _check_out(out)
    log.info("watching %s (Ctrl-C to stop)", args.recipe)
    return watch(args.recipe, out, args.overrides, warm_start=not args.cold,
                 preview=not args.no_preview, poll_seconds=args.poll, progress=not args.quiet)


def _cmd_batch(args) -> int:
    from tqdm import tqdm

    from foldgen.batch import execute, plan_jobs, summary_table, update_batch_manifest
    from foldgen.recipe import load_recipe

    if args.jobs < 1:
        raise FoldgenError(f"-j/--jobs must be at least 1, got {args.jobs}")
    recipes = [(load_recipe(path, args.overrides), args.overrides) for path in args.recipes]
    out = Path(args.out)
    _check_out(out)
    jobs = plan_jobs(recipes, out, force=args.force)
    bar = tqdm(total=len(jobs), desc="variants", unit="variant", disable=args.quiet)

    def done(rec):
        bar.update(1)
        line = f"{rec['recipe']}/{rec['variant_id']}: {rec['status']} ({rec['seconds']:.1f} s)"
        if rec["status"] == "failed":
            line += f": {rec.get('error')}" + (f" (log: {rec['log']})" if rec.get("log") else "")
        bar.write(line, file=sys.stderr)

    records = execute(jobs, workers=args.jobs, executor=args.executor,
                      scheduler=args.scheduler, on_done=done)
    bar.close()
    with run_context(f"-o {out}", where=out):
        written = update_batch_manifest(out, records)
    # A recipe whose batch.json did not change (every variant cached) keeps its page.
    _write_reviews(out, sorted({r["recipe"] for r in records} - {p.parent.name for p in written}),
                   unchanged=True)
    _write_reviews(out, [p.parent.name for p in written])
    if not args.quiet:
        print(summary_table(records))
    return 2 if any(r["status"] == "failed" for r in records) else 0


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    _configure_logging(args.quiet, args.verbose)
    try:
        if args.command == "validate":
            return _cmd_validate(args)
        if args.command == "keys":
            from foldgen.recipe import keys_reference

            print(keys_reference(markdown=args.markdown))
            return 0
        if args.command in ("verify", "clean"):
            from foldgen.pipeline import maintenance

            return (maintenance.cmd_verify if args.command == "verify"
                    else maintenance.cmd_clean)(args)
        if args.command == "batch":
            return _cmd_batch(args)
        if args.command == "watch":
            return _cmd_watch(args)
        if args.command == "warmup":
            from foldgen.pipeline.warmup import run as warm_up

            return warm_up(strict=args.strict)
        if args.command == "demo":
            return _cmd_run(_recipes_dir() / DEMO_RECIPE, args)
        return _cmd_run(args.recipe, args)
    except FoldgenError as exc:
        print(f"foldgen: error: {exc}", file=sys.stderr)
        return exc.exit_status
    except KeyboardInterrupt:
        print("foldgen: interrupted; finished variants are kept, the unfinished one is not",
              file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
