"""Trajectory predictors (paper §2.1): forecast H future positions from L past ones."""
