"""Per-field affine normalisation, laid out like Diffusion Policy's ``LinearNormalizer``.

State-dict names (under ``normalizer.*`` in a UMI checkpoint)::

    params_dict.<field>.scale                 (D,) or (1,)
    params_dict.<field>.offset                (D,) or (1,)
    params_dict.<field>.input_stats.<stat>    min / max / mean / std of the training data

``normalize(x) = x * scale + offset`` and ``unnormalize(y) = (y - offset) / scale``,
broadcast over the last dimension (images use a ``(1,)`` identity: scale 1, offset 0).
"""

from __future__ import annotations

import torch
from torch import nn

from core.errors import CheckpointError

STATS = ("max", "mean", "min", "std")


class FieldNormalizer(nn.Module):
    """One field's ``scale``/``offset`` and the statistics they were fitted on."""

    def __init__(self, dim: int, stats: tuple[str, ...] = STATS) -> None:
        super().__init__()
        self.scale = nn.Parameter(torch.ones(dim), requires_grad=False)
        self.offset = nn.Parameter(torch.zeros(dim), requires_grad=False)
        self.input_stats = nn.ParameterDict({s: nn.Parameter(torch.zeros(dim), requires_grad=False) for s in stats})

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.scale + self.offset

    def unnormalize(self, y: torch.Tensor) -> torch.Tensor:
        return (y - self.offset) / self.scale


class LinearNormalizer(nn.Module):
    """``params_dict``: field name -> :class:`FieldNormalizer`."""

    def __init__(self, dims: dict[str, int], stats: dict[str, tuple[str, ...]] | None = None) -> None:
        super().__init__()
        stats = stats or {}
        self.params_dict = nn.ModuleDict({k: FieldNormalizer(d, stats.get(k, STATS)) for k, d in dims.items()})

    @classmethod
    def layout_from_state_dict(
        cls, state_dict: dict[str, torch.Tensor], prefix: str = "normalizer."
    ) -> tuple[dict[str, int], dict[str, tuple[str, ...]]]:
        """``(field -> width, field -> stat names)`` found under ``prefix + "params_dict."``."""
        base = prefix + "params_dict."
        dims: dict[str, int] = {}
        stats: dict[str, list[str]] = {}
        for key, value in state_dict.items():
            if not key.startswith(base):
                continue
            field, _, rest = key[len(base) :].partition(".")
            if rest == "scale":
                dims[field] = int(value.numel())
            elif rest.startswith("input_stats."):
                stats.setdefault(field, []).append(rest.removeprefix("input_stats."))
        return dims, {k: tuple(sorted(v)) for k, v in stats.items()}

    def field(self, name: str) -> FieldNormalizer:
        if name not in self.params_dict:
            raise CheckpointError(
                f"the normalizer has no entry for {name!r}; it has {sorted(self.params_dict)}"
            )
        return self.params_dict[name]

    def normalize(self, data: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {k: self.field(k).normalize(v) for k, v in data.items()}
