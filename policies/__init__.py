"""Built-in trajectory-policy plugins, one folder each."""
