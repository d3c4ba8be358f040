"""Inference latency of the umi_diffusion policy network: one prediction = encoder + 16 DDIM steps.

Four sizes, random weights, batch 1, one CPU thread (``torch.set_num_threads(1)``):

* ``compact``: the shipped checkpoint's size (spatial-softmax CNN on two 96 px frames, the
  shipped image size; U-Net 32/64/128; the shipped checkpoint sees one frame, so this is an
  upper bound of its cost);
* ``small``: the smaller CPU size (the same CNN; U-Net 16/32/64);
* ``tiny``: the test fixture (width-24 ViT, 32 px patches on 224 px; U-Net 8/16/32);
* ``umi``: UMI's size (ViT-B/16 CLIP on two 224 px frames; U-Net 256/512/1024, step embedding 128);

then the network of ``--checkpoint`` (default: the shipped one) with its own weights and
observation horizons. Each is timed with every runtime of the U-Net (compiled.py): eager
PyTorch (the baseline), TorchScript, and ONNX Runtime (CPU only; what the policy plugin runs by
default there, ``denoiser_runtime = "auto"``: the whole DDIM loop in one graph); for the shipped
network also ONNX Runtime with one graph per U-Net step and the loop in Python
(``onnxruntime-steps``, its way before the whole-loop graph). The graphs are made before the
clock starts.
Prints the median and 99th percentile of each, each runtime's speed-up over eager, the ratios
``umi / compact`` and ``umi / small`` measured in the same run, and whether the shipped
checkpoint meets the 50 ms target with the default runtime; then the shipped network drawing
``--consensus-samples`` K chunks per prediction (the policy's ``consensus_samples``, the medoid
picked), with its ratio to one sample. ``--device cuda`` times the same
networks on a GPU (threads do not apply there; no ONNX Runtime).

    python benchmarks/umi_policy_inference.py [--runs-compact 200] [--runs-small 200] [--runs-tiny 200]
        [--runs-umi 12] [--device cpu] [--checkpoint CKPT]
"""

from __future__ import annotations

import argparse
import time
import types

import numpy as np
import torch

from policies.umi_diffusion.augment import ImageTransform
from policies.umi_diffusion.compiled import CompiledDenoiser
from policies.umi_diffusion.consensus import medoid_index
from policies.umi_diffusion.fixtures import fixture_spec
from policies.umi_diffusion.loader import load_model
from policies.umi_diffusion.model import UmiDiffusionModel, parameter_count

WARMUP_RUNS = 2


#: the checkpoint `make demo` runs (timed with its own observation horizons)
SHIPPED = "policies/umi_diffusion/assets/cup_compact.ckpt"
#: the CPU-size policy's latency target [s] (encoder + 16 DDIM steps)
TARGET_S = 0.050
#: suffix of a runtime timed with one graph per U-Net step and the loop in Python (ONNX Runtime's
#: way before its whole-loop graph; shipped checkpoint only)
STEPWISE = "-steps"
#: image size [px] each network is timed at
IMAGE_SIZES = {"compact": 96, "small": 96, "tiny": 224, "umi": 224}


def time_predictions(size: str, runs: int, device: str, runtime: str) -> tuple[np.ndarray, int]:
    """Per-prediction wall times [s] and the parameter count of the ``size`` network."""
    spec = fixture_spec(size, image_size=IMAGE_SIZES[size])
    torch.manual_seed(0)
    model = UmiDiffusionModel(spec, ImageTransform(spec.augment, "deterministic")).to(device).eval()
    return time_model(model, runs, device, runtime)


def time_model(model: UmiDiffusionModel, runs: int, device: str, runtime: str,
               samples: int = 1) -> tuple[np.ndarray, int]:  # fmt: skip
    """Per-prediction wall times [s] of ``model`` on random observations with the U-Net run by
    ``runtime`` (its graph is made before the clock starts), ``samples`` chunks per prediction
    (``consensus_samples``; the medoid's choice included), and its parameter count."""
    model.compile_denoiser(runtime.removesuffix(STEPWISE), batch_size=samples)
    if model.denoiser_runtime != runtime.removesuffix(STEPWISE):
        raise RuntimeError(f"{runtime} could not compile the U-Net (see the warning above)")
    if runtime.endswith(STEPWISE):  # one graph per U-Net step, the loop in Python (the base class's sample)
        model._compiled.sample = types.MethodType(CompiledDenoiser.sample, model._compiled)
    spec = model.spec
    gen = torch.Generator().manual_seed(0)
    obs = {k.name: torch.rand(1, k.horizon, *k.shape, device=device) for k in spec.obs}
    times = []
    for i in range(WARMUP_RUNS + runs):
        if device.startswith("cuda"):
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        chunks = model.predict_action(obs, gen, samples_per_observation=samples)
        if samples > 1:
            medoid_index(model.normalizer.field("action").normalize(chunks))
        if device.startswith("cuda"):
            torch.cuda.synchronize()
        if i >= WARMUP_RUNS:
            times.append(time.perf_counter() - t0)
    return np.array(times), parameter_count(model)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs-compact", type=int, default=200)
    parser.add_argument("--runs-small", type=int, default=200)
    parser.add_argument("--runs-tiny", type=int, default=200)
    parser.add_argument("--runs-umi", type=int, default=12)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--checkpoint", default=SHIPPED, help="also time this checkpoint's own network ('' to skip)")
    parser.add_argument("--consensus-samples", type=int, nargs="*", default=[8],
                        help="also time the checkpoint's network drawing this many samples per prediction and "
                             "picking their medoid (the policy's consensus_samples), default runtime")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    results = {}
    sizes = (("compact", args.runs_compact), ("small", args.runs_small), ("tiny", args.runs_tiny), ("umi", args.runs_umi))
    networks = [*sizes, ("shipped", args.runs_compact)] if args.checkpoint else list(sizes)
    runtimes = ["eager", "torchscript"] + (["onnxruntime"] if args.device == "cpu" else [])
    default = runtimes[-1]  # what denoiser_runtime = "auto" picks on this device
    for name, runs in networks:
        for runtime in runtimes + (["onnxruntime" + STEPWISE] if name == "shipped" and args.device == "cpu" else []):
            if name == "shipped":
                t, n_params = time_model(load_model(args.checkpoint, args.device)[0], runs, args.device, runtime)
            else:
                t, n_params = time_predictions(name, runs, args.device, runtime)
            results[name, runtime] = t
            print(f"{name:7s} {runtime:11s} {n_params / 1e6:8.2f} M params  {runs:4d} runs  "
                  f"median {1e3 * np.median(t):9.2f} ms  p99 {1e3 * np.percentile(t, 99):9.2f} ms"
                  + (f"  ({args.checkpoint})" if name == "shipped" else ""), flush=True)  # fmt: skip
        for runtime in runtimes[1:]:
            speedup = np.median(results[name, "eager"]) / np.median(results[name, runtime])
            print(f"{name:7s} {runtime} / eager: {speedup:.2f}x faster (median)")
        if (name, "onnxruntime" + STEPWISE) in results:
            gain = np.median(results[name, "onnxruntime" + STEPWISE]) / np.median(results[name, "onnxruntime"])
            print(f"{name:7s} onnxruntime, the whole loop in one graph / one graph per step: {gain:.2f}x faster (median)")
    if args.checkpoint:
        for k in args.consensus_samples:
            t, _ = time_model(load_model(args.checkpoint, args.device)[0], args.runs_compact, args.device, default, k)
            ratio = np.median(t) / np.median(results["shipped", default])
            print(f"shipped {default} consensus_samples={k}: median {1e3 * np.median(t):.2f} ms  "
                  f"p99 {1e3 * np.percentile(t, 99):.2f} ms  ({ratio:.2f}x one sample, median)")
    for runtime in runtimes:
        for base in ("compact", "small"):
            ratio = np.median(results["umi", runtime]) / np.median(results[base, runtime])
            print(f"ratio umi/{base} (median, {runtime}): {ratio:.1f}x  "
                  f"[device {args.device}, {torch.get_num_threads()} thread(s)]")
    if args.checkpoint:
        median = np.median(results["shipped", default])
        verdict = "met" if median <= TARGET_S else "NOT met"
        print(f"target {1e3 * TARGET_S:.0f} ms for the shipped checkpoint ({default}, median {1e3 * median:.1f} ms): {verdict}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
