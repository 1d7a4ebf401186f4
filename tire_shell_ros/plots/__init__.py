"""Plots of recorded bags (``tire-shell plot``)."""
