"""``mobilize zero-shot CONFIG``: one run config on several embodiments, unchanged otherwise.

The config is resolved once per embodiment with only its ``[embodiment]`` line replaced (the
controller falls back to each embodiment's default unless the config names one that fits).
Each embodiment runs the same seeded episodes; the result is one table row per embodiment:
success rate with its 95 % (Wilson) interval, the share of episodes whose success was reached
at some time (``[run] success_hold_s``; what an operator stopping each episode there would
score, ``end_on_success``), tracking error, survival, and the episodes in
which the policy faulted (a policy that raises only makes the robot hold, so this is where a
broken plugin shows). Embodiments that lack a capability the task needs are reported as
refused, with the reason, instead of run.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from core.config import PluginChoice, RunConfig, load_config, resolve
from core.console import make_console
from core.errors import CompatibilityError
from core.registry import default_registry
from core.runtime.jobs import add_jobs_argument
from core.runtime.run import episode_line, run_episodes

DEFAULT_EMBODIMENTS = ("umi_gripper", "ur5e", "go2_arx5")


def on_embodiment(config: RunConfig, name: str) -> RunConfig:
    """``config`` with only its embodiment line changed to ``name`` (and the controller left to
    that embodiment's default): what a zero-shot run changes."""
    return config.model_copy(update={"embodiment": PluginChoice(name=name), "controller": None})


def zero_shot(config_path: Path, embodiments: tuple[str, ...], episodes: int | None, output: Path | None,
              console: Console | None = None, seed: int | None = None, jobs: int = 1) -> list[dict[str, object]]:
    """One table row per embodiment (see the module docstring); ``seed``: the first episode's
    seed instead of the config's; ``jobs``: worker processes per embodiment (:func:`run_episodes`)."""
    console = console or make_console()
    registry = default_registry()
    base = load_config(config_path)
    if seed is not None:
        base = base.with_run(seed=seed)
    rows: list[dict[str, object]] = []
    for name in embodiments:
        config = on_embodiment(base, name)
        try:
            resolved = resolve(config, registry, source=f"{config_path} [embodiment={name}]")
        except CompatibilityError as exc:
            console.print(f"[yellow]{name}: refused[/yellow] ({exc})")
            rows.append({"embodiment": name, "status": "refused", "reason": str(exc)})
            continue
        n = episodes or config.run.episodes
        out = (output or config.run.output_dir) / name
        response = resolved.tcp_response_of
        tracking = resolved.controller.entry.name + (f", the TCP response of {response}" if response else "")
        console.print(f"{name} ({tracking}): {n} episodes -> {out}")

        def progress(k, result, name=name, n=n):
            console.print(episode_line(name, k, n, result))

        summary = run_episodes(resolved, n, progress, out, jobs=jobs)
        ci_low, ci_high = summary.success_interval
        rows.append({
            "embodiment": name, "status": "ran", "controller": resolved.controller.entry.name,
            "tcp_response_of": response or "", "episodes": n,
            "success_rate": summary.success_rate, "survival_rate": summary.survival_rate,
            "success_ci_low": ci_low, "success_ci_high": ci_high, "reached_rate": summary.reached_rate,
            "position_error_cm": 100 * summary.position_error,
            "orientation_error_deg": float(np.degrees(summary.orientation_error)),
            "failure_reasons": summary.failure_reasons(),
            "policy_fault_episodes": summary.policy_fault_episodes, "policy_faults": summary.policy_faults(),
        })
    return rows


def table(rows: list[dict[str, object]], title: str) -> Table:
    t = Table(title=title)
    columns = ("embodiment", "controller", "episodes", "success %", "95 % interval", "reached %", "survival %",
               "pos err cm", "orn err deg", "policy faults")  # fmt: skip
    for col in columns:
        t.add_column(col, justify="right")
    for r in rows:
        if r["status"] != "ran":
            t.add_row(str(r["embodiment"]), "-", "-", "refused", *["-"] * (len(columns) - 4))
            continue
        low, high = r.get("success_ci_low"), r.get("success_ci_high")
        interval = "-" if low is None or high is None else f"{100 * low:.0f}-{100 * high:.0f}"
        reached = "-" if r.get("reached_rate") is None else f"{100 * r['reached_rate']:.1f}"
        t.add_row(str(r["embodiment"]), str(r["controller"]), str(r["episodes"]), f"{100 * r['success_rate']:.1f}",
                  interval, reached, f"{100 * r['survival_rate']:.1f}", f"{r['position_error_cm']:.2f}",
                  f"{r['orientation_error_deg']:.2f}", str(r.get("policy_fault_episodes", 0)))  # fmt: skip
    return t


def reasons_text(reasons: dict[str, int], between: str, separator: str) -> str:
    """``{reason: count}`` as text: ``reason<between>count`` joined by ``separator``."""
    return separator.join(f"{k}{between}{v}" for k, v in reasons.items())


def failure_lines(rows: list[dict[str, object]]) -> list[str]:
    """Per embodiment that ran, how many of its failed episodes each reason applies to, and in
    how many episodes the policy faulted (raised, or returned a malformed trajectory), by reason."""
    lines = []
    for r in rows:
        reasons = r.get("failure_reasons") or {}
        if reasons:
            lines.append(f"{r['embodiment']} failures: {reasons_text(reasons, ' ', ', ')}")
        faults = r.get("policy_faults") or {}
        if faults:
            lines.append(f"{r['embodiment']} policy faults in {r['policy_fault_episodes']} of {r['episodes']} episodes: "
                         f"{reasons_text(faults, ' x', ', ')}")  # fmt: skip
    return lines


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config", type=Path, help="run config whose embodiment line is swapped")
    parser.add_argument("--embodiments", default=",".join(DEFAULT_EMBODIMENTS), help="comma-separated names")
    parser.add_argument("--episodes", type=int, help="episodes per embodiment (default: the config's)")
    parser.add_argument("--seed", type=int, help="seed of the first episode (default: the config's [run] seed)")
    parser.add_argument("--output", type=Path, help="output folder (default: the config's)")
    parser.add_argument("--csv", type=Path, help="also write the table as CSV")
    add_jobs_argument(parser)


def run(args: argparse.Namespace) -> int:
    console = make_console()
    names = tuple(n.strip() for n in args.embodiments.split(",") if n.strip())
    rows = zero_shot(args.config, names, args.episodes, args.output, console, seed=args.seed, jobs=args.jobs)
    console.print(table(rows, f"zero-shot: {args.config}"))
    for line in failure_lines(rows):
        console.print(line)
    if args.csv:
        args.csv.parent.mkdir(parents=True, exist_ok=True)
        keys = sorted({k for r in rows for k in r})
        with open(args.csv, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=keys)
            writer.writeheader()
            writer.writerows({**r, "failure_reasons": reasons_text(r.get("failure_reasons", {}), ": ", "; "),
                              "policy_faults": reasons_text(r.get("policy_faults", {}), ": ", "; ")} for r in rows)  # fmt: skip
        console.print(f"wrote {args.csv}")
    return 0
