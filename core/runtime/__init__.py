"""The runtime: the episode loop, its metrics and its logs."""
