"""DDIM sampling compiled for inference: ONNX Runtime on a CPU, TorchScript elsewhere.

At batch 1 on a CPU, a DDIM step of the CPU-size U-Net costs mostly PyTorch's per-operation
overhead (a few hundred small operations per step on tensors of a few thousand numbers), not
arithmetic. A :class:`CompiledDenoiser` records those operations once per input shape and runs
the recorded graph instead; :meth:`CompiledDenoiser.sample` runs the sampling loop of
:mod:`.sampling` (the FiLM terms of every step in one batch, then the steps) with it:

* :class:`OnnxRuntimeDenoiser` (``"onnxruntime"``, the default on a CPU): the **whole loop is
  one ONNX graph** run by ONNX Runtime's CPU provider, whose per-operation cost is a few
  microseconds. The U-Net step and the FiLM terms are exported to ONNX in memory
  (``torch.onnx.export`` of a trace; nothing is written to disk), and :func:`sampling_graph`
  puts them together: the FiLM terms, then an ONNX ``Loop`` whose body is the U-Net step and
  the sampler's update (:meth:`~.ddim.DDIMSampler.step_coefficients`), its weights shared by
  every iteration. Nothing goes back to Python between the steps.
* :class:`TorchScriptDenoiser` (``"torchscript"``, the default on a GPU): each U-Net step a
  ``torch.jit.trace``, the weights inlined (``torch.jit.freeze``) and the convolutions re-laid
  by ``torch.jit.optimize_for_inference``; the loop stays in Python.

Both give the eager samples to float round-off (``benchmarks/umi_policy_inference.py`` times
all three). The rules they share:

* **Frozen weights.** A compiled graph holds the weights of the moment it was made;
  :class:`~.model.UmiDiffusionModel` drops it when it is put in training mode, moved (``to``,
  ``cuda``, ``half``) or given new weights (``load_state_dict``).
* **Shapes.** One graph per input shape (and, for a whole loop, per sampler), made on first use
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
from policies.umi_diffusion.ddim import DDIMSampler, StepCoefficients
from policies.umi_diffusion.sampling import Denoise, ddim_sample, film_terms
from policies.umi_diffusion.unet import ConditionalUnet1D

logger = logging.getLogger(__name__)

#: ``(sample shape, FiLM terms' or condition's shape, device, dtype)``: what one compiled graph is valid for
ShapeKey = tuple[tuple[int, ...], tuple[int, ...], torch.device, torch.dtype]
#: ``sample(start (B, T, A), cond (B, G)) -> (B, T, A)``: a whole DDIM loop
Sample = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
#: the ONNX operator set the export targets (ONNX Runtime 1.16 and newer run it)
ONNX_OPSET = 17


class _Denoise(nn.Module):
    """``unet.denoise_with_film`` as a module's ``forward``: what the tracers record."""

    def __init__(self, unet: ConditionalUnet1D) -> None:
        super().__init__()
        self.unet = unet

    def forward(self, sample: torch.Tensor, film: torch.Tensor) -> torch.Tensor:
        return self.unet.denoise_with_film(sample, film)


class _FilmTerms(nn.Module):
    """:func:`~.sampling.film_terms` of fixed timesteps as a module's ``forward(cond)``."""

    def __init__(self, unet: ConditionalUnet1D, timesteps: list[int]) -> None:
        super().__init__()
        self.unet = unet
        self.timesteps = timesteps

    def forward(self, cond: torch.Tensor) -> torch.Tensor:
        return film_terms(self.unet, self.timesteps, cond)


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
            self._graphs[key] = self._step_graph(sample, film)
        graph = self._graphs[key]
        if graph is None:
            return self.unet.denoise_with_film(sample, film)
        return graph(sample, film)

    def sample(self, start: torch.Tensor, cond: torch.Tensor, sampler: DDIMSampler) -> torch.Tensor:
        """:func:`~.sampling.ddim_sample` from ``start`` ``(B, T, A)`` under ``cond`` ``(B, G)``,
        each U-Net step through this denoiser's graphs."""
        return ddim_sample(self.unet, sampler, start, cond, denoise=self)

    def warm_up(self, batch_size: int, horizon: int, sampler: DDIMSampler) -> None:
        """Make the graphs :meth:`sample` runs for this batch size and action horizon ahead of the
        first prediction."""
        p = next(self.unet.parameters())
        start = torch.zeros(batch_size, horizon, self.unet.cfg.input_dim, device=p.device, dtype=p.dtype)
        with torch.no_grad():
            self.sample(start, torch.zeros(batch_size, self.unet.cfg.global_cond_dim, device=p.device, dtype=p.dtype),
                        sampler)  # fmt: skip

    @property
    def compiled_shapes(self) -> list[ShapeKey]:
        """The shapes :meth:`sample` runs compiled (a graph that could not be made runs eager and
        is not listed)."""
        return [k for k, v in self._graphs.items() if v is not None]

    def _compile_or_none(self, what: tuple[int, ...], make: Callable[[], Callable]) -> Callable | None:
        """``make()`` with the U-Net in eval mode and the exporters quiet; None, with one warning
        naming ``what`` (the sample's shape), when it fails."""
        was_training = self.unet.training
        self.unet.eval()
        try:
            with warnings.catch_warnings(), torch.no_grad():
                warnings.simplefilter("ignore", DeprecationWarning)
                warnings.simplefilter("ignore", FutureWarning)
                warnings.simplefilter("ignore", torch.jit.TracerWarning)
                return make()
        except Exception as exc:  # an op the exporter lacks, no TorchScript, a dtype the runtime refuses
            logger.warning("%s could not compile the U-Net for %s inputs (%s: %s); it runs eager (same samples, slower)",
                           self.runtime, what, type(exc).__name__, exc)  # fmt: skip
            return None
        finally:
            self.unet.train(was_training)

    def _step_graph(self, sample: torch.Tensor, film: torch.Tensor) -> Denoise | None:
        return self._compile_or_none(tuple(sample.shape), lambda: self._compile(_Denoise(self.unet).eval(), sample, film))

    def _compile(self, module: nn.Module, sample: torch.Tensor, film: torch.Tensor) -> Denoise:
        raise NotImplementedError


class TorchScriptDenoiser(CompiledDenoiser):
    """A TorchScript trace per shape, frozen and optimised for inference (any device)."""

    runtime = "torchscript"

    def _compile(self, module, sample, film):
        traced = torch.jit.trace(module, (sample, film), check_trace=False)
        return torch.jit.optimize_for_inference(torch.jit.freeze(traced))


class OnnxRuntimeDenoiser(CompiledDenoiser):
    """ONNX Runtime's CPU provider, on as many threads as torch uses (``torch.get_num_threads()``
    when a graph is made); float32 CPU tensors only. :meth:`sample` runs a whole DDIM loop as one
    graph (:func:`sampling_graph`), one per shape and sampler; a call runs one U-Net step."""

    runtime = "onnxruntime"

    def __init__(self, unet: ConditionalUnet1D) -> None:
        super().__init__(unet)
        self._loops: dict[tuple, Sample | None] = {}  # None: this shape and sampler run eager

    def sample(self, start: torch.Tensor, cond: torch.Tensor, sampler: DDIMSampler) -> torch.Tensor:
        key = (tuple(start.shape), tuple(cond.shape), start.device, start.dtype,
               tuple(sampler.timesteps.tolist()), sampler.cfg)  # fmt: skip
        if key not in self._loops:
            self._loops[key] = self._compile_or_none(tuple(start.shape), lambda: self._compile_loop(start, cond, sampler))
        loop = self._loops[key]
        if loop is None:
            return ddim_sample(self.unet, sampler, start, cond)
        return loop(start, cond)

    @property
    def compiled_shapes(self) -> list[ShapeKey]:
        """The shapes of the whole-loop graphs :meth:`sample` runs, then of any single-step graphs."""
        return [k[:4] for k, v in self._loops.items() if v is not None] + super().compiled_shapes

    def _compile(self, module, sample, film):
        return _run_session(_session(_export(module, (sample, film), ["sample", "film"], ["denoised"])),
                            ["sample", "film"])  # fmt: skip

    def _compile_loop(self, start: torch.Tensor, cond: torch.Tensor, sampler: DDIMSampler) -> Sample:
        _check_float32_cpu(start)
        steps = sampler.timesteps.tolist()
        film = film_terms(self.unet, steps, cond)
        step = _export(_Denoise(self.unet).eval(), (start, film[0]), ["sample", "film"], ["denoised"])
        terms = _export(_FilmTerms(self.unet, steps).eval(), (cond,), ["cond"], ["film"])
        graph = sampling_graph(step, terms, [sampler.step_coefficients(t) for t in steps], sampler.clip_range)
        return _run_session(_session(graph), ["sample", "cond"])


def _check_float32_cpu(x: torch.Tensor) -> None:
    if x.device.type != "cpu" or x.dtype != torch.float32:
        raise ValueError(f"ONNX Runtime runs float32 on the CPU here, not {x.dtype} on {x.device}")


def _export(module: nn.Module, args: tuple[torch.Tensor, ...], inputs: list[str], outputs: list[str]):
    """``module`` traced on ``args`` and exported to an in-memory ONNX model."""
    import onnx

    for a in args:
        _check_float32_cpu(a)
    buffer = io.BytesIO()
    torch.onnx.export(module, args, buffer, dynamo=False, opset_version=ONNX_OPSET, input_names=inputs,
                      output_names=outputs)  # fmt: skip
    return onnx.load_from_string(buffer.getvalue())


def _session(model):
    import onnxruntime

    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = torch.get_num_threads()
    options.inter_op_num_threads = 1
    options.graph_optimization_level = onnxruntime.GraphOptimizationLevel.ORT_ENABLE_ALL
    options.log_severity_level = 3  # errors only
    return onnxruntime.InferenceSession(model.SerializeToString(), options, providers=["CPUExecutionProvider"])


def _run_session(session, inputs: list[str]) -> Callable[..., torch.Tensor]:
    def run(*args: torch.Tensor) -> torch.Tensor:
        return torch.from_numpy(session.run(None, {name: _array(a) for name, a in zip(inputs, args)})[0])

    return run


def sampling_graph(step, film, coefficients: list[StepCoefficients], clip_range: float | None):
    """One ONNX model ``(sample (B, T, A), cond (B, G)) -> denoised (B, T, A)``: a whole DDIM loop.

    ``step`` is the exported U-Net step ``(sample, film (B, F)) -> denoised``, ``film`` the
    exported FiLM terms of every step ``cond -> film (S, B, F)``, ``coefficients`` the sampler's
    update of each of the ``S`` steps, in order, and ``clip_range`` its clip of the clean sample
    (None: none). The FiLM terms run once; an ONNX ``Loop`` of ``S`` iterations runs the U-Net
    step on the FiLM terms and coefficients of iteration ``i`` (``Gather``), then the update. The
    U-Net's weights are the outer graph's initializers, which the loop body reads: one copy."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    step = onnx.compose.add_prefix(step, "step/")
    film = onnx.compose.add_prefix(film, "film/")
    sample_info = step.graph.input[0]  # step/sample: (B, T, A) float
    table = np.asarray(coefficients, dtype=np.float32)  # (S, 6)
    fields = StepCoefficients._fields
    tables = [numpy_helper.from_array(table[:, k].copy(), f"ddim/{name}") for k, name in enumerate(fields)]
    n = helper.make_node
    body_nodes = [
        n("Gather", ["film/film", "iter"], ["step/film"], axis=0),
        *step.graph.node,
        *(n("Gather", [f"ddim/{name}", "iter"], [f"c/{name}"], axis=0) for name in fields),
        n("Mul", ["c/x0_from_sample", "step/sample"], ["u/x0_a"]),
        n("Mul", ["c/x0_from_output", "step/denoised"], ["u/x0_b"]),
        n("Add", ["u/x0_a", "u/x0_b"], ["u/x0"]),
        n("Mul", ["c/eps_from_sample", "step/sample"], ["u/eps_a"]),
        n("Mul", ["c/eps_from_output", "step/denoised"], ["u/eps_b"]),
        n("Add", ["u/eps_a", "u/eps_b"], ["u/eps"]),
        (n("Clip", ["u/x0", "ddim/clip_low", "ddim/clip_high"], ["u/x0_clipped"]) if clip_range is not None
         else n("Identity", ["u/x0"], ["u/x0_clipped"])),
        n("Mul", ["c/next_from_x0", "u/x0_clipped"], ["u/next_a"]),
        n("Mul", ["c/next_from_eps", "u/eps"], ["u/next_b"]),
        n("Add", ["u/next_a", "u/next_b"], ["u/next"]),
        n("Identity", ["keep_going"], ["keep_going_out"]),
    ]  # fmt: skip
    next_info = helper.make_tensor_value_info("u/next", TensorProto.FLOAT, None)
    body = helper.make_graph(
        body_nodes, "ddim_step",
        [helper.make_tensor_value_info("iter", TensorProto.INT64, []),
         helper.make_tensor_value_info("keep_going", TensorProto.BOOL, []), sample_info],
        [helper.make_tensor_value_info("keep_going_out", TensorProto.BOOL, []), next_info],
    )  # fmt: skip
    clip = [] if clip_range is None else [numpy_helper.from_array(np.float32(-clip_range), "ddim/clip_low"),
                                          numpy_helper.from_array(np.float32(clip_range), "ddim/clip_high")]  # fmt: skip
    trip_count = numpy_helper.from_array(np.int64(len(coefficients)), "ddim/steps")
    main = helper.make_graph(
        [n("Identity", ["cond"], ["film/cond"]), *film.graph.node,
         n("Loop", ["ddim/steps", "", "sample"], ["denoised"], body=body)],
        "ddim_sampling",
        [helper.make_tensor_value_info("sample", TensorProto.FLOAT, _dims(sample_info)),
         helper.make_tensor_value_info("cond", TensorProto.FLOAT, _dims(film.graph.input[0]))],
        [helper.make_tensor_value_info("denoised", TensorProto.FLOAT, None)],
        initializer=[*step.graph.initializer, *film.graph.initializer, *tables, *clip, trip_count],
    )  # fmt: skip
    return helper.make_model(main, opset_imports=step.opset_import, ir_version=step.ir_version)


def _dims(info) -> list[int]:
    """The fixed dimensions of an ONNX value's tensor type."""
    return [d.dim_value for d in info.type.tensor_type.shape.dim]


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
