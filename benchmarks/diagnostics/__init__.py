"""Delivery diagnostics: step-by-step traces, replays of one delivery, and the ground-truth check of map links."""
