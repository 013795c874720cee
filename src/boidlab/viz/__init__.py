"""Figures for reports (matplotlib, no display needed)."""
