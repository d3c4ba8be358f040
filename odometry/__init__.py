"""Built-in odometry source plugins, one folder each: ``sim``, ``arkit``, ``mocap``."""
