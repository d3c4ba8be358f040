"""The plugin hooks. Their docstrings are the specification a plugin author writes against.

A plugin is a module (or object) with one or more of these hooks, marked ``@hookimpl``.
Each hook receives ``register``, a callback that validates and records one entry::

    register(
        name="ur5e",                                  # unique within the kind
        factory="embodiments.ur5e.embodiment:UR5e",   # "module:attr" (imported lazily) or a callable
        options=UR5eOptions,                          # pydantic model, extra="forbid"
        summary="UR5e arm with a UMI-geometry gripper",
        capabilities=frozenset({Capability.FIXED_BASE, ...}),  # what it provides
        requires=frozenset({...}),                    # what it needs from the embodiment
        example_options={...},                        # how the contract suite builds it
    )

Every factory is called as ``factory(options, context)`` with the validated options instance
and a :class:`core.registry.BuildContext` (the embodiment, the task name, the seed).
Built-in plugins are listed in ``plugins.toml``; third-party ones arrive through the
``mobilize.plugins`` entry-point group. Both go through the same path.
"""

from __future__ import annotations

import pluggy

PROJECT = "mobilize"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def register_embodiments(register):
    """Register embodiments. ``factory(options, context) -> core.interfaces.Embodiment``.

    ``capabilities`` lists what the embodiment provides (fixed or mobile base, gripper, wrist
    camera, legs); tasks and controllers are matched against it before a run starts.
    """


@hookspec
def register_controllers(register):
    """Register controllers. ``factory(options, context) -> core.interfaces.Controller``.

    ``context.embodiment`` is the embodiment to control. ``requires`` lists the embodiment
    capabilities the controller needs (``legged`` for a whole-body controller).
    """


@hookspec
def register_odometry(register):
    """Register odometry sources. ``factory(options, context) -> core.interfaces.OdometrySource``."""


@hookspec
def register_policies(register):
    """Register trajectory policies. ``factory(options, context) -> core.interfaces.TrajectoryPolicy``.

    ``context.task_name`` names the task the policy will be run on (scripted experts use it).
    """


@hookspec
def register_tasks(register):
    """Register tasks. ``factory(options, context) -> core.interfaces.Task``.

    ``requires`` lists the embodiment capabilities the task needs (``mobile_base`` for a push
    across the room); a run pairing the task with an embodiment that lacks one is refused.
    """


#: plugin kind -> hook name, in the order the runtime builds them
KINDS: dict[str, str] = {
    "embodiments": "register_embodiments",
    "controllers": "register_controllers",
    "odometry": "register_odometry",
    "policies": "register_policies",
    "tasks": "register_tasks",
}
