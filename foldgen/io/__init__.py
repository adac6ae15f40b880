"""File formats: one reader and one writer of each (issue #14)."""
