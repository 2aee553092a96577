"""Collision risk from forecasts and their uncertainty (paper §2.2)."""
