"""Trained policies shipped with auvctl (``diismc/``: the DIISMC gain tuner, see its README)."""
