"""Hysteresis models of MR devices; parameters declared once as data."""
