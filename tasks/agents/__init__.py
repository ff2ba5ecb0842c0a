"""Baseline agents: they act only through the public env API."""
