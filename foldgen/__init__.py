"""foldgen: recipe-driven folds, wrinkles, gathers and blisters from expansion textures.

The method is Combaz & Neyret 2002 ("Painting folds using expansion textures"): the artist
paints where a surface gains material; a solver finds the surface's new equilibrium.
"""
from foldgen._llvm import ensure_drjit_llvm

__version__ = "0.1.0"

# drjit reads DRJIT_LIBLLVM_PATH once, at its first import; set it before anything imports it.
ensure_drjit_llvm()

__all__ = ["__version__"]
