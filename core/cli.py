"""The ``mobilize`` command line.

    mobilize plugins list [--kind KIND]
    mobilize plugins check NAME [--kind KIND] [-k SUBSTRING]
    mobilize run CONFIG [--episodes N] [--output DIR] [--video PATH]

Plugins may add commands: a module exposing ``add_subcommands(subparsers)`` listed in
:data:`EXTRA_COMMANDS` is imported only when its command is used. Errors of the
:class:`~core.errors.MobilizeError` family are printed without a traceback; the exit code is 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from pathlib import Path

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from core.console import make_console
from core.errors import ConfigError, MobilizeError
from core.runtime.jobs import add_jobs_argument

console = make_console()

#: command group -> (module with ``add_subcommands(subparsers)``, help); imported only when used
EXTRA_GROUPS: dict[str, tuple[str, str]] = {
    "policy": ("policies.umi_diffusion.commands", "inspect and convert UMI diffusion-policy checkpoints"),
}
#: module whose ``add_subcommands(subparsers)`` adds these top-level commands -> {command: help}
EXTRA_PROVIDERS: dict[str, dict[str, str]] = {
    "embodiments.go2_arx5.rl_wbc.commands": {
        "train-wbc": "train the learned whole-body controller (rsl-rl PPO on MuJoCo)",
        "export-wbc": "export an rsl-rl checkpoint to the numpy .npz policy",
        "eval-wbc": "evaluate an exported whole-body policy in the batched training env",
    },
}
#: command -> (module with ``add_arguments(parser)`` and ``run(args)``, help); imported only when used
EXTRA_COMMANDS: dict[str, tuple[str, str]] = {
    "eval-controller": ("embodiments.go2_arx5.evaluation", "tracking metrics of a whole-body controller (paper Table 1)"),
    "record-trajectories": ("embodiments.go2_arx5.record_trajectories", "record TCP target trajectories of episodes (.npz)"),
    "zero-shot": ("core.runtime.zero_shot", "run one config on several embodiments, changing only the embodiment"),
    "collect": ("policies.umi_diffusion.collect", "record UMI-layout demonstrations from simulated episodes"),
    "collect-views": ("policies.umi_diffusion.views", "render wrist-camera views of many new scenes for encoder pre-training"),
    "train-policy": ("policies.umi_diffusion.train_command", "train a diffusion policy on a UMI dataset"),
}


def _registry():
    from core.registry import default_registry

    return default_registry()


# --- plugins --------------------------------------------------------------------------------


def cmd_plugins_list(args: argparse.Namespace) -> int:
    registry = _registry()
    table = Table(title="mobilize plugins")
    for col in ("kind", "name", "summary", "capabilities / requires", "origin"):
        table.add_column(col)
    kinds = [args.kind] if args.kind else registry.kinds()
    for kind in kinds:
        for entry in registry.entries(kind):
            caps = ", ".join(sorted(c.value for c in entry.capabilities))
            reqs = ", ".join(sorted(c.value for c in entry.requires))
            both = caps + (f" | needs {reqs}" if reqs else "")
            table.add_row(kind, entry.name, entry.summary, both, entry.origin)
    console.print(table)
    return 0


def cmd_plugins_check(args: argparse.Namespace) -> int:
    from core.testing.runner import ContractFailure, run_checks

    registry = _registry()
    entries = [registry.get(args.kind, args.name)] if args.kind else registry.find(args.name)
    if not entries:
        names = sorted({e.name for e in registry.entries()})
        raise MobilizeError(f"no plugin named {args.name!r}; installed plugins: {', '.join(names)}")
    status = 0
    for entry in entries:
        console.print(f"[bold]{entry.kind} / {entry.name}[/bold] ({entry.origin})")
        try:
            outcomes = run_checks(entry, registry, select=args.k)
        except ContractFailure as exc:
            console.print(f"[red]{exc}[/red]")
            status = 1
            continue
        for name, outcome in outcomes.items():
            colour = "green" if outcome == "passed" else "yellow"
            console.print(f"  [{colour}]{outcome:>8}[/{colour}]  {name}")
    if status == 0:
        console.print("[green]all contract checks passed[/green]")
    return status


# --- run ------------------------------------------------------------------------------------


def cmd_run(args: argparse.Namespace) -> int:
    from core.config import load_config, resolve
    from core.runtime.run import episode_line, outcome, run_episodes

    if args.video and args.jobs > 1:
        raise ConfigError("--video records episode 0 in this process: leave out --jobs (or give --jobs 1)")
    config = load_config(args.config)
    if args.seed is not None:
        config = config.with_run(seed=args.seed)
    resolved = resolve(config, _registry(), source=str(args.config))
    n = args.episodes or config.run.episodes
    out = Path(args.output) if args.output else config.run.output_dir
    console.print(
        f"[bold]{args.config}[/bold]: task [cyan]{resolved.task.entry.name}[/cyan] on "
        f"[cyan]{resolved.embodiment.entry.name}[/cyan] ({resolved.controller.entry.name}"
        f"{', the TCP response of ' + resolved.tcp_response_of if resolved.tcp_response_of else ''}), policy "
        f"[cyan]{resolved.policy.entry.name}[/cyan], odometry [cyan]{resolved.odometry.entry.name}[/cyan], "
        f"{n} episode(s) -> {out}"
    )
    with Progress(TextColumn("episodes"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  TextColumn("{task.description}"), console=console) as progress:
        bar = progress.add_task("", total=n)

        def on_episode(k, result):
            progress.update(bar, advance=1, description=f"last: seed {result.seed} {outcome(result)}")
            if not console.is_terminal:  # the bar draws only on a terminal: a line per episode in a log
                console.print(episode_line(resolved.embodiment.entry.name, k, n, result))

        summary = run_episodes(resolved, n, on_episode, out, Path(args.video) if args.video else None, jobs=args.jobs)
    console.print(summary_table(summary, resolved.embodiment.entry.name, resolved.task.entry.name))
    if args.video:
        console.print(f"video of episode 0: {args.video}")
    return 0


def summary_table(summary, embodiment: str, task: str) -> Table:
    table = Table(title=f"{task} on {embodiment}")
    for col in ("episodes", "success %", "reached %", "survival %", "pos err cm", "orn err deg", "wall s/episode",
                "policy faults"):  # fmt: skip
        table.add_column(col, justify="right")
    import numpy as np

    table.add_row(
        str(len(summary.results)),
        f"{100 * summary.success_rate:.1f}",
        f"{100 * summary.reached_rate:.1f}",
        f"{100 * summary.survival_rate:.1f}",
        f"{100 * summary.position_error:.2f}",
        f"{np.degrees(summary.orientation_error):.2f}",
        f"{np.mean([r.wall_time_s for r in summary.results]):.2f}",
        str(summary.policy_fault_episodes),
    )
    return table


# --- parser ---------------------------------------------------------------------------------


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mobilize", description="Make manipulation policies mobile.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    plugins = sub.add_parser("plugins", help="list installed plugins or run a plugin's contract suite")
    psub = plugins.add_subparsers(dest="plugins_command", required=True, metavar="ACTION")
    plist = psub.add_parser("list", help="list every loaded plugin by kind")
    plist.add_argument("--kind", choices=["embodiments", "controllers", "odometry", "policies", "tasks"])
    plist.set_defaults(func=cmd_plugins_list)
    pcheck = psub.add_parser("check", help="run the contract suite of one plugin")
    pcheck.add_argument("name", help="plugin name, as shown by `mobilize plugins list`")
    pcheck.add_argument("--kind", choices=["embodiments", "controllers", "odometry", "policies", "tasks"])
    pcheck.add_argument("-k", metavar="SUBSTRING", help="only checks whose name contains SUBSTRING")
    pcheck.set_defaults(func=cmd_plugins_check)

    run = sub.add_parser("run", help="run the episodes of a TOML run config")
    run.add_argument("config", type=Path, help="run config (.toml), see configs/")
    run.add_argument("--episodes", type=int, help="override the number of episodes")
    run.add_argument("--seed", type=int, help="seed of the first episode (default: the config's [run] seed)")
    run.add_argument("--output", help="override the output folder")
    run.add_argument("--video", help="also record episode 0 to this MP4 file (with --jobs 1)")
    add_jobs_argument(run)
    run.set_defaults(func=cmd_run)

    # plugin-provided command groups: their modules are imported only when the group is used
    wanted = argv[0] if argv else None
    for name, (module, help_text) in EXTRA_GROUPS.items():
        group = sub.add_parser(name, help=help_text)
        if wanted == name:
            importlib.import_module(module).add_subcommands(group.add_subparsers(dest=f"{name}_command", required=True))
    for module, commands in EXTRA_PROVIDERS.items():
        if wanted in commands:
            importlib.import_module(module).add_subcommands(sub)
        else:
            for name, help_text in commands.items():
                sub.add_parser(name, help=help_text)
    for name, (module, help_text) in EXTRA_COMMANDS.items():
        command = sub.add_parser(name, help=help_text, description=help_text)
        if wanted == name:
            plugin = importlib.import_module(module)
            plugin.add_arguments(command)
            command.set_defaults(func=plugin.run)
    return parser


def line_buffer(stream) -> None:
    """Flush ``stream`` at every line (a text stream that can be reconfigured; others are left
    as they are): progress lines of long commands then reach a log file or a pipe as they are
    printed, not when a block fills or the command ends."""
    reconfigure = getattr(stream, "reconfigure", None)
    if reconfigure is not None and not getattr(stream, "line_buffering", True):
        reconfigure(line_buffering=True)


def main(argv: list[str] | None = None) -> int:
    line_buffer(sys.stdout)
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except MobilizeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted; episode logs written so far are closed and readable", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader of a pipe stopped (`mobilize policy info X | head`): stdout is pointed at
        # /dev/null so the interpreter's final flush does not raise again, and the exit status is
        # 1, as rich's console gives for what it prints
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    sys.exit(main())
