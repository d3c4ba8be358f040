"""Shared test settings: headless rendering, a moderate hypothesis profile."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from hypothesis import settings  # noqa: E402

settings.register_profile("mobilize", max_examples=60, deadline=None)
settings.load_profile("mobilize")
