"""Figures: :mod:`~auvctl.figures.plots` draws them (data in, Figure out);
:mod:`~auvctl.figures.render` renders an episode's set in the background (the figure server)."""

from auvctl.figures.plots import FIGURES, save_all, save_figure

__all__ = ["FIGURES", "save_all", "save_figure"]
