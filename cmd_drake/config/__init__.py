"""Scenario configuration: the configs that add their part to a diagram."""
