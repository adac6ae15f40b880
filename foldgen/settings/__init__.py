"""Typed settings of every stage, declared once (issue #14).

This package imports nothing else of foldgen, so every stage and the recipe schema can import it.
"""
