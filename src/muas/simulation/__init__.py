"""Closed-loop encounters and campaigns (paper §2.4, §3.2)."""
