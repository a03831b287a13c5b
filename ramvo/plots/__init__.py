"""Figures (matplotlib, Agg backend); each module draws one family of plots."""
