"""hp_live: watching the twin live (Foxglove bridge, strut-health page, terminal tools)."""
