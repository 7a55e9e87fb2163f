"""Viewing: static matplotlib figures (:mod:`graspplan.viz.plots`) and meshcat (later)."""
