"""The ``umi_diffusion`` policy: UMI diffusion-policy checkpoints, loaded safely."""

from pathlib import Path

from core.capabilities import Capability
from core.hookspecs import hookimpl
from policies.umi_diffusion.config import UmiDiffusionOptions


@hookimpl
def register_policies(register):
    register(
        name="umi_diffusion",
        factory="policies.umi_diffusion.policy:UmiDiffusionPolicy",
        options=UmiDiffusionOptions,
        summary="a UMI diffusion-policy checkpoint (.ckpt or converted): wrist camera + TCP pose -> TCP trajectory",
        requires=frozenset({Capability.WRIST_CAMERA, Capability.GRIPPER}),
        example_options={
            "checkpoint": str(Path(__file__).resolve().parent / "assets" / "tiny_random.ckpt"),
            "augmentation": "deterministic",
        },
    )
