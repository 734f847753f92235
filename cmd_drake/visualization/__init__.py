"""cmd_drake.visualization."""
