"""Experiments of the paper: configurations, training, evaluation and reproduction."""
