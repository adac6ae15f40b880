"""Settings shared by the whole test suite.

``FOLDGEN_STRICT=1``: every remeshing pass checks the mesh invariants after every batched
operation (:func:`foldgen.remesh.remesh.strict_from_env`), whatever a test or recipe asks, so a
remesher bug fails the test that met it instead of passing as a worse mesh. Set at import, before
any test module imports foldgen, and inherited by the CLI subprocesses the tests start; a value
already in the environment wins (``FOLDGEN_STRICT=0 pytest`` to time the suite without it).
"""
import os

os.environ.setdefault("FOLDGEN_STRICT", "1")
