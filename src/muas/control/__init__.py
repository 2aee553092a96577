"""Avoidance controllers (paper §2.3)."""
