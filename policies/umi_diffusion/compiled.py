"""The U-Net denoiser compiled for inference: ONNX Runtime on a CPU, TorchScript elsewhere.

At batch 1 on a CPU, a DDIM step of the CPU-size U-Net costs mostly PyTorch's per-operation
overhead (a few hundred small operations per step on tensors of a few thousand numbers), not
arithmetic. A :class:`CompiledDenoiser` records the operations of
:meth:`~.unet.ConditionalUnet1D.denoise_with_film` once per input shape and runs that graph
instead (the FiLM terms of all the DDIM steps are computed beforehand, in one batch, by
:meth:`~.unet.ConditionalUnet1D.film`):

* :class:`OnnxRuntimeDenoiser` (``"onnxruntime"``, the default on a CPU): the U-Net exported to
  ONNX in memory (``torch.onnx.export`` of a trace; nothing is written to disk) and run by ONNX
  Runtime's CPU provider, whose per-operation cost is a few microseconds. A DDIM step of the
  shipped checkpoint's U-Net takes about a quarter of eager PyTorch's time.
* :class:`TorchScriptDenoiser` (``"torchscript"``, the default on a GPU): ``torch.jit.trace``,
  the weights inlined (``torch.jit.freeze``) and the convolutions re-laid by
  ``torch.jit.optimize_for_inference``; about half of eager PyTorch's time on a CPU.

Both give the eager U-Net's output to float round-off (``benchmarks/umi_policy_inference.py``
times all three). The rules they share:

* **Frozen weights.** A compiled graph holds the weights of the moment it was made;
  :class:`~.model.UmiDiffusionModel` drops it when it is put in training mode, moved (``to``,
  ``cuda``, ``half``) or given new weights (``load_state_dict``).
* **Shapes.** One graph per ``(sample shape, FiLM terms' shape, device, dtype)``, made on first use
  (:meth:`CompiledDenoiser.warm_up` makes the batch-1 one ahead, so the first prediction on a
  robot is not the slow one).
* **Failure.** A graph that cannot be made (an operation the exporter lacks, a torch without
  TorchScript, a dtype or device the runtime does not take) leaves that shape on the eager
  U-Net, with one warning: the samples are the same, only slower. The exporters' deprecation
  and tracer warnings are silenced.
"""

from __future__ import annotations

import io
import logging
import warnings
from collections.abc import Callable

import numpy as np
import torch
from torch import nn

from policies.umi_diffusion.config import Runtime
from policies.umi_diffusion.unet import ConditionalUnet1D

logger = logging.getLogger(__name__)

#: ``(sample shape, FiLM terms' shape, device, dtype)``: what one compiled graph is valid for
ShapeKey = tuple[tuple[int, ...], tuple[int, ...], torch.device, torch.dtype]
#: ``denoise(sample (B, T, A), film (B, F)) -> (B, T, A)``
Denoise = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
#: the ONNX operator set the export targets (ONNX Runtime 1.16 and newer run it)
ONNX_OPSET = 17


class _Denoise(nn.Module):
    """``unet.denoise_with_film`` as a module's ``forward``: what the tracers record."""

    def __init__(self, unet: ConditionalUnet1D) -> None:
        super().__init__()
        self.unet = unet

    def forward(self, sample: torch.Tensor, film: torch.Tensor) -> torch.Tensor:
        return self.unet.denoise_with_film(sample, film)


class CompiledDenoiser:
    """``denoise(sample (B, T, A), film (B, F)) -> (B, T, A)``, ``unet.denoise_with_film`` through
    per-shape compiled graphs (see the module docstring). Subclasses say how one graph
    is made (:meth:`_compile`)."""

    #: the runtime's name, as the policy option spells it
    runtime: str = ""

    def __init__(self, unet: ConditionalUnet1D) -> None:
        self.unet = unet
        self._graphs: dict[ShapeKey, Denoise | None] = {}  # None: this shape runs eager

    def __call__(self, sample: torch.Tensor, film: torch.Tensor) -> torch.Tensor:
        key = (tuple(sample.shape), tuple(film.shape), sample.device, sample.dtype)
        if key not in self._graphs:
            self._graphs[key] = self._compile_or_none(sample, film)
        graph = self._graphs[key]
        if graph is None:
            return self.unet.denoise_with_film(sample, film)
        return graph(sample, film)

    def warm_up(self, batch_size: int, horizon: int) -> None:
        """Make the graph for this batch size and action horizon ahead of the first prediction."""
        p = next(self.unet.parameters())
        sample = torch.zeros(batch_size, horizon, self.unet.cfg.input_dim, device=p.device, dtype=p.dtype)
        self(sample, torch.zeros(batch_size, self.unet.film_dim, device=p.device, dtype=p.dtype))

    @property
    def compiled_shapes(self) -> list[ShapeKey]:
        """The shapes that run compiled (a graph that could not be made runs eager and is not listed)."""
        return [k for k, v in self._graphs.items() if v is not None]

    def _compile_or_none(self, sample: torch.Tensor, film: torch.Tensor) -> Denoise | None:
        was_training = self.unet.training
        self.unet.eval()
        try:
            with warnings.catch_warnings(), torch.no_grad():
                warnings.simplefilter("ignore", DeprecationWarning)
                warnings.simplefilter("ignore", FutureWarning)
                warnings.simplefilter("ignore", torch.jit.TracerWarning)
                return self._compile(_Denoise(self.unet).eval(), sample, film)
        except Exception as exc:  # an op the exporter lacks, no TorchScript, a dtype the runtime refuses
            logger.warning("%s could not compile the U-Net for %s inputs (%s: %s); it runs eager (same samples, slower)",
                           self.runtime, tuple(sample.shape), type(exc).__name__, exc)  # fmt: skip
            return None
        finally:
            self.unet.train(was_training)

    def _compile(self, module: nn.Module, sample: torch.Tensor, film: torch.Tensor) -> Denoise:
        raise NotImplementedError


class TorchScriptDenoiser(CompiledDenoiser):
    """A TorchScript trace per shape, frozen and optimised for inference (any device)."""

    runtime = "torchscript"

    def _compile(self, module, sample, film):
        traced = torch.jit.trace(module, (sample, film), check_trace=False)
        return torch.jit.optimize_for_inference(torch.jit.freeze(traced))


class OnnxRuntimeDenoiser(CompiledDenoiser):
    """An in-memory ONNX export per shape, run by ONNX Runtime's CPU provider on as many threads
    as torch uses (``torch.get_num_threads()`` when the graph is made). float32 CPU tensors only."""

    runtime = "onnxruntime"

    def _compile(self, module, sample, film):
        import onnxruntime

        if sample.device.type != "cpu" or sample.dtype != torch.float32:
            raise ValueError(f"ONNX Runtime runs float32 on the CPU here, not {sample.dtype} on {sample.device}")
        buffer = io.BytesIO()
        torch.onnx.export(module, (sample, film), buffer, dynamo=False, opset_version=ONNX_OPSET,
                          input_names=["sample", "film"], output_names=["denoised"])  # fmt: skip
        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = torch.get_num_threads()
        options.inter_op_num_threads = 1
        options.graph_optimization_level = onnxruntime.GraphOptimizationLevel.ORT_ENABLE_ALL
        options.log_severity_level = 3  # errors only
        session = onnxruntime.InferenceSession(buffer.getvalue(), options, providers=["CPUExecutionProvider"])

        def run(s: torch.Tensor, f: torch.Tensor) -> torch.Tensor:
            feeds = {"sample": _array(s), "film": _array(f)}
            return torch.from_numpy(session.run(None, feeds)[0])

        return run


def _array(x: torch.Tensor) -> np.ndarray:
    return np.ascontiguousarray(x.detach().numpy())


RUNTIMES: dict[str, type[CompiledDenoiser]] = {"onnxruntime": OnnxRuntimeDenoiser, "torchscript": TorchScriptDenoiser}


def compiled_denoiser(unet: ConditionalUnet1D, runtime: Runtime = "auto") -> CompiledDenoiser | None:
    """The compiled denoiser ``runtime`` names for ``unet`` (None: ``eager``). ``auto`` picks ONNX
    Runtime for float32 weights on a CPU and TorchScript otherwise."""
    if runtime == "eager":
        return None
    if runtime == "auto":
        p = next(unet.parameters())
        runtime = "onnxruntime" if p.device.type == "cpu" and p.dtype == torch.float32 else "torchscript"
    if runtime not in RUNTIMES:
        raise ValueError(f"unknown denoiser runtime {runtime!r}; expected one of auto, eager, {', '.join(RUNTIMES)}")
    return RUNTIMES[runtime](unet)
