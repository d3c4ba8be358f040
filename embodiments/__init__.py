"""Built-in embodiment plugins, one folder each."""
