"""Maintenance tools (``python -m graspplan.tools.make_models``)."""
