"""Mitsuba and drjit glue shared by the bake and the render stages (issue #14).

* :mod:`foldgen.mitsuba.llvm`: point drjit at a libLLVM >= 16 before its first import
  (``foldgen/__init__`` runs it).
* :mod:`foldgen.mitsuba.variants`: choose the fastest Mitsuba variant that loads, from
  :data:`foldgen.settings.render.MITSUBA_VARIANTS`.
* :mod:`foldgen.mitsuba.mesh`: foldgen arrays to an ``mi.Mesh``.
* :mod:`foldgen.mitsuba.cast`: vectorised ray casting against a mesh (the bake's).

The bake (:mod:`foldgen.bake`) and the render stage (:mod:`foldgen.render`) both import this
package; it imports neither. Importing it does not import Mitsuba: each module defers that to its
functions, so ``import foldgen`` stays cheap and never runs before ``DRJIT_LIBLLVM_PATH`` is set.
"""
