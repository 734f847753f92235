"""cmd_drake.analysis."""
