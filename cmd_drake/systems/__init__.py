"""cmd_drake.systems."""
