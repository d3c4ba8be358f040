"""``ConditionalUnet1D``: Diffusion Policy's 1-D temporal U-Net with FiLM conditioning.

State-dict names match Diffusion Policy's module of the same name (under ``model.*`` in a
UMI checkpoint)::

    diffusion_step_encoder.{1,3}.{weight,bias}        sinusoid(E) -> Linear(E,4E) -> Mish -> Linear(4E,E)
    down_modules.i.{0,1}.<res block>                   two residual blocks per level
    down_modules.i.2.conv.{weight,bias}                Conv1d(C, C, 3, stride 2, pad 1), not on the last level
    mid_modules.{0,1}.<res block>
    up_modules.i.{0,1}.<res block>, up_modules.i.2.conv  ConvTranspose1d(C, C, 4, stride 2, pad 1)
    final_conv.0.block.{0,1}, final_conv.1             Conv1dBlock(C0, C0), Conv1d(C0, action_dim, 1)

    <res block> = blocks.{0,1}.block.{0,1}  (Conv1d(k, pad k//2) -> GroupNorm(g) -> Mish) x 2
                  cond_encoder.1            Mish -> Linear(cond_dim, 2C): per-channel scale, bias
                  residual_conv             Conv1d(in, out, 1) when in != out

    global_cond_encoder.{0,2}.{weight,bias}            Linear(G, H) -> Mish -> Linear(H, H); only with
                                                       ``global_cond_mlp_dim = H > 0`` (this project's
                                                       option, not in Diffusion Policy)

The condition is ``[step embedding (E), global condition]``; each residual block applies
``scale * h + bias`` (FiLM) after its first conv block. Each block's scale and bias are thus an
affine function of the Mish of the condition: a product of two observations (say, which side
of the hand a handle is on and the wrist's yaw) is not among them. ``global_cond_mlp_dim``
first passes the global condition ``(G,)`` through a two-layer MLP of that width, which can
form such products; the condition is then ``[step embedding (E), MLP output (H)]``.

Shapes: sample ``(B, T, action_dim)`` -> noise prediction ``(B, T, action_dim)``; ``T`` must be
divisible by ``2**(levels-1)`` (16 for UMI's three levels is).

Two details kept from the original: the up path has ``levels - 1`` stages, each ending with
an upsample (so the skip of the first level is never used), and the final ``Conv1dBlock``
uses 8 groups whatever ``n_groups`` says.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
from torch import nn

#: groups of the final Conv1dBlock (Diffusion Policy leaves it at its default)
FINAL_BLOCK_GROUPS = 8
#: base of the sinusoidal step embedding's frequency ladder
SINUSOID_MAX_PERIOD = 10000.0


@dataclass(frozen=True)
class UnetConfig:
    """Architecture of a ConditionalUnet1D (UMI: E=128, dims 256/512/1024, kernel 5, 8 groups, FiLM)."""

    input_dim: int
    global_cond_dim: int
    diffusion_step_embed_dim: int = 128
    down_dims: tuple[int, ...] = (256, 512, 1024)
    kernel_size: int = 5
    n_groups: int = 8
    cond_predict_scale: bool = True
    #: width H of an MLP on the global condition before the FiLM projections (0: none, as Diffusion Policy)
    global_cond_mlp_dim: int = 0

    def __post_init__(self) -> None:
        if self.global_cond_mlp_dim < 0:
            raise ValueError(f"global_cond_mlp_dim must be >= 0 (0: no MLP), got {self.global_cond_mlp_dim}")

    @property
    def film_cond_dim(self) -> int:
        """Width of the condition each FiLM projection reads: step embedding + (MLP output or global condition)."""
        return self.diffusion_step_embed_dim + (self.global_cond_mlp_dim or self.global_cond_dim)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["down_dims"] = list(self.down_dims)
        return d


def sinusoidal_embedding(t: torch.Tensor, dim: int) -> torch.Tensor:
    """``(B,)`` timesteps -> ``(B, dim)``: ``[sin(t w_i), cos(t w_i)]``, ``w_i = 10000^(-i/(dim/2-1))``."""
    half = dim // 2
    freqs = torch.exp(torch.arange(half, device=t.device) * (-math.log(SINUSOID_MAX_PERIOD) / (half - 1)))
    arg = t.to(torch.float32)[:, None] * freqs[None, :]
    return torch.cat([arg.sin(), arg.cos()], dim=-1)


class SinusoidalPosEmb(nn.Module):
    def __init__(self, dim: int) -> None:
        super().__init__()
        self.dim = dim

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        return sinusoidal_embedding(t, self.dim)


class Conv1dBlock(nn.Module):
    """Conv1d (same padding) -> GroupNorm -> Mish, as ``block.{0,1}``."""

    def __init__(self, c_in: int, c_out: int, kernel_size: int, n_groups: int = 8) -> None:
        super().__init__()
        self.block = nn.Sequential(
            nn.Conv1d(c_in, c_out, kernel_size, padding=kernel_size // 2),
            nn.GroupNorm(n_groups, c_out),
            nn.Mish(),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.block(x)


class _CondProjection(nn.Sequential):
    """Mish -> Linear; indices 0 and 1 like the original (its third module only reshapes)."""

    def __init__(self, cond_dim: int, out: int) -> None:
        super().__init__(nn.Mish(), nn.Linear(cond_dim, out))


class ConditionalResidualBlock1D(nn.Module):
    """Two conv blocks with FiLM (``scale * h + bias``, or ``h + bias``) in between, plus a skip."""

    def __init__(self, c_in: int, c_out: int, cond_dim: int, kernel_size: int, n_groups: int, film_scale: bool):
        super().__init__()
        self.blocks = nn.ModuleList(
            [Conv1dBlock(c_in, c_out, kernel_size, n_groups), Conv1dBlock(c_out, c_out, kernel_size, n_groups)]
        )
        self.out_channels = c_out
        self.film_scale = film_scale
        self.cond_encoder = _CondProjection(cond_dim, 2 * c_out if film_scale else c_out)
        self.residual_conv = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    @property
    def film_width(self) -> int:
        """Width of this block's FiLM terms (``2C`` with a scale, ``C`` without)."""
        return self.cond_encoder[1].out_features

    def forward(self, x: torch.Tensor, embed: torch.Tensor) -> torch.Tensor:
        """The block on ``x`` ``(B, C_in, T)`` with its FiLM terms ``embed = cond_encoder(cond)``
        ``(B, film_width)``, computed beforehand (:meth:`ConditionalUnet1D.film`)."""
        h = self.blocks[0](x)
        if self.film_scale:
            scale, bias = embed.reshape(embed.shape[0], 2, self.out_channels, 1).unbind(1)
            h = scale * h + bias
        else:
            h = h + embed[:, :, None]
        return self.blocks[1](h) + self.residual_conv(x)


class Downsample1d(nn.Module):
    def __init__(self, dim: int) -> None:
        super().__init__()
        self.conv = nn.Conv1d(dim, dim, 3, 2, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv(x)


class Upsample1d(nn.Module):
    def __init__(self, dim: int) -> None:
        super().__init__()
        self.conv = nn.ConvTranspose1d(dim, dim, 4, 2, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv(x)


class ConditionalUnet1D(nn.Module):
    """Noise predictor ``eps(x_t, t, global_cond)``; see the module docstring."""

    def __init__(self, cfg: UnetConfig) -> None:
        super().__init__()
        self.cfg = cfg
        e = cfg.diffusion_step_embed_dim
        dims = [cfg.input_dim, *cfg.down_dims]
        cond_dim = cfg.film_cond_dim
        levels = list(zip(dims[:-1], dims[1:]))

        def res(c_in: int, c_out: int) -> ConditionalResidualBlock1D:
            return ConditionalResidualBlock1D(
                c_in, c_out, cond_dim, cfg.kernel_size, cfg.n_groups, cfg.cond_predict_scale
            )

        self.diffusion_step_encoder = nn.Sequential(
            SinusoidalPosEmb(e), nn.Linear(e, 4 * e), nn.Mish(), nn.Linear(4 * e, e)
        )
        h = cfg.global_cond_mlp_dim
        self.global_cond_encoder = (
            nn.Sequential(nn.Linear(cfg.global_cond_dim, h), nn.Mish(), nn.Linear(h, h)) if h else None
        )
        self.down_modules = nn.ModuleList(
            nn.ModuleList([res(c_in, c_out), res(c_out, c_out),
                           Downsample1d(c_out) if i < len(levels) - 1 else nn.Identity()])
            for i, (c_in, c_out) in enumerate(levels)
        )  # fmt: skip
        mid = dims[-1]
        self.mid_modules = nn.ModuleList([res(mid, mid), res(mid, mid)])
        self.up_modules = nn.ModuleList(
            nn.ModuleList([res(2 * c_out, c_in), res(c_in, c_in), Upsample1d(c_in)])
            for c_in, c_out in reversed(levels[1:])
        )
        c0 = cfg.down_dims[0]
        self.final_conv = nn.Sequential(
            Conv1dBlock(c0, c0, cfg.kernel_size, FINAL_BLOCK_GROUPS), nn.Conv1d(c0, cfg.input_dim, 1)
        )
        #: each residual block's FiLM width, in :meth:`residual_blocks` order (fixed by the architecture)
        self.film_widths = tuple(block.film_width for block in self.residual_blocks())

    def forward(self, sample: torch.Tensor, timestep: torch.Tensor | int, global_cond: torch.Tensor) -> torch.Tensor:
        """``sample`` ``(B, T, A)``, ``timestep`` scalar or ``(B,)``, ``global_cond`` ``(B, G)`` -> ``(B, T, A)``."""
        t = torch.as_tensor(timestep, device=sample.device)
        t = t.reshape(-1).expand(sample.shape[0]) if t.numel() == 1 else t
        return self.denoise(sample, t, global_cond)

    def denoise(self, sample: torch.Tensor, timesteps: torch.Tensor, global_cond: torch.Tensor) -> torch.Tensor:
        """:meth:`forward` with one timestep per sample, ``timesteps`` ``(B,)``: no Python branch on
        tensor values, so a traced graph of it holds for every timestep (see compiled.py)."""
        return self.denoise_with_film(sample, self.film(timesteps, global_cond))

    def residual_blocks(self) -> list[ConditionalResidualBlock1D]:
        """Every residual block, in the order :meth:`denoise_with_film` runs them."""
        levels = [*self.down_modules, self.mid_modules, *self.up_modules]
        return [m for level in levels for m in level if isinstance(m, ConditionalResidualBlock1D)]

    @property
    def film_dim(self) -> int:
        """Width ``F`` of :meth:`film`'s terms."""
        return sum(self.film_widths)

    def film(self, timesteps: torch.Tensor, global_cond: torch.Tensor) -> torch.Tensor:
        """Every residual block's FiLM terms for ``timesteps`` ``(B,)`` and ``global_cond``
        ``(B, G)``, side by side: ``(B, sum of film_width)``. They depend on the timestep and the
        condition, not on the sample: a sampler computes all its steps' in one batch, and each
        step then runs only :meth:`denoise_with_film` (about 10 % fewer operations a step)."""
        # the sinusoid is float32 (as UMI's); the step encoder's layers run in the weights' dtype
        embedding = self.diffusion_step_encoder[0](timesteps).to(global_cond.dtype)
        if self.global_cond_encoder is not None:
            global_cond = self.global_cond_encoder(global_cond)
        cond = torch.cat([self.diffusion_step_encoder[1:](embedding), global_cond], dim=-1)
        return torch.cat([block.cond_encoder(cond) for block in self.residual_blocks()], dim=-1)

    def denoise_with_film(self, sample: torch.Tensor, film: torch.Tensor) -> torch.Tensor:
        """The noise prediction ``(B, T, A)`` for ``sample`` ``(B, T, A)`` given :meth:`film`'s
        terms ``(B, F)``."""
        embeds = iter(torch.split(film, self.film_widths, dim=-1))
        x = sample.transpose(1, 2)
        skips = []
        for res1, res2, down in self.down_modules:
            x = res1(x, next(embeds))
            x = res2(x, next(embeds))
            skips.append(x)
            x = down(x)
        for mid in self.mid_modules:
            x = mid(x, next(embeds))
        for res1, res2, up in self.up_modules:
            x = torch.cat([x, skips.pop()], dim=1)
            x = res1(x, next(embeds))
            x = up(res2(x, next(embeds)))
        return self.final_conv(x).transpose(1, 2)
