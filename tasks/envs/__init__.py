"""Gymnasium adapters over the tasks (one thin module per env)."""
