"""Figures and timelines: what the runs and campaigns draw."""
