"""Figures (matplotlib, an optional extra imported lazily): ``cycle`` and ``map``."""
