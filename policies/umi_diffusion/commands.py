"""Command-line verbs of the ``umi_diffusion`` plugin: ``policy convert IN OUT``, ``policy slim IN OUT``,
``policy info PATH``.

The ``mobilize`` CLI calls :func:`add_subcommands` with the sub-parsers of its ``policy``
command; each verb sets ``func`` (``args -> exit status``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from policies.umi_diffusion.convert import convert, info, slim


def _convert(args: argparse.Namespace) -> int:
    out = convert(args.input, args.output, weights=args.weights)
    print(json.dumps(info(out)["summary"], indent=1))
    print(f"wrote {out}")
    return 0


def _slim(args: argparse.Namespace) -> int:
    out = slim(args.input, args.output)
    print(f"wrote {out}: {out.stat().st_size / 1e6:.1f} MB, from {args.input.stat().st_size / 1e6:.1f} MB")
    return 0


def _info(args: argparse.Namespace) -> int:
    doc = info(args.path)
    print(json.dumps(doc if args.full else {k: doc[k] for k in ("path", "kind", "summary", "source") if k in doc},
                     indent=1))  # fmt: skip
    return 0


def add_subcommands(subparsers: argparse._SubParsersAction) -> None:
    """Add ``convert``, ``slim`` and ``info`` to ``subparsers`` (those of ``mobilize policy``)."""
    p = subparsers.add_parser(
        "convert",
        help="convert a UMI .ckpt into safetensors + spec.json (loads faster, no pickle)",
        description="Read a UMI diffusion-policy checkpoint safely and write OUT/weights.safetensors and OUT/spec.json.",
    )
    p.add_argument("input", type=Path, metavar="IN", help="UMI .ckpt file")
    p.add_argument("output", type=Path, metavar="OUT", help="output directory")
    p.add_argument("--weights", choices=("auto", "model", "ema_model"), default="auto",
                   help="state dict to export (auto: ema_model when cfg.training.use_ema)")  # fmt: skip
    p.set_defaults(func=_convert)
    p = subparsers.add_parser(
        "slim",
        help="keep only the weights a UMI .ckpt's policy runs, as float16 (what train-policy --slim writes)",
        description="Write OUT.ckpt: the weights IN.ckpt's policy runs (ema_model when cfg.training.use_ema, else "
                    "model) with parameters as float16, a quarter of the size; the config and pickles entries are "
                    "kept as they are.",
    )  # fmt: skip
    p.add_argument("input", type=Path, metavar="IN", help="UMI .ckpt file")
    p.add_argument("output", type=Path, metavar="OUT", help="output .ckpt file")
    p.set_defaults(func=_slim)
    p = subparsers.add_parser("info", help="describe a UMI .ckpt or a converted policy directory")
    p.add_argument("path", type=Path, metavar="PATH")
    p.add_argument("--full", action="store_true", help="print the whole spec")
    p.set_defaults(func=_info)
