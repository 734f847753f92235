"""cmd_drake.control."""
