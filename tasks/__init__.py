"""Gymnasium environments over task objects, scoring and the baseline agents."""
