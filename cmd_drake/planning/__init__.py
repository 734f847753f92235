"""cmd_drake.planning."""
