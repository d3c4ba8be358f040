"""Training of the learned whole-body controller (``rl_wbc``) on MuJoCo with rsl-rl.

Modules: :mod:`.config` (the TOML training config), :mod:`.scene` and :mod:`.physics` (the
batched simulation), :mod:`.env` (the rsl-rl ``VecEnv``), :mod:`.rewards`, :mod:`.curriculum`,
:mod:`.randomization`, :mod:`.samplers` and :mod:`.trajectory_bank` (targets),
:mod:`.metrics` and :mod:`.evaluate`, :mod:`.train` (the loop) and :mod:`.export`.
"""
