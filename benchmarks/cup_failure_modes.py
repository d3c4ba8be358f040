"""What went wrong in a cup zero-shot run: its failed episodes sorted by their final state.

Reads the episode logs a run wrote (``OUTPUT/<embodiment>/episode_*.mcap``, from ``mobilize
zero-shot`` or ``mobilize run``), takes each one's ``result`` event and sorts the failures by
the objects' final state (:mod:`tasks.cup_rearrangement.outcome`): tipped, off the saucer's
centre, the handle the wrong way round (more than 90 deg off: the side of the hand read
wrong), the handle off by 15-90 deg, or on target but not let go. With a second run (the
baseline: the same seeds, another checkpoint or setting) it prints both side by side and the
ratio of successes, and per kind how many episodes each run has that the other does not.

    python benchmarks/cup_failure_modes.py runs/eval_NEW [runs/eval_BASELINE]

The tolerances are the task's defaults.

Logs written before the result event carried ``final_state`` are refused by name.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from core.runtime.mcap_log import read_events
from tasks.cup_rearrangement.outcome import FAILURE_KINDS, failure_kind, handle_error_deg

KINDS = ("success", *FAILURE_KINDS)


def episode_outcomes(run_dir: Path) -> dict[str, dict[str, tuple[str, float]]]:
    """``{embodiment: {episode file name: (kind, handle error [deg])}}`` of one run's logs."""
    out: dict[str, dict[str, tuple[str, float]]] = {}
    for body_dir in sorted(p for p in run_dir.iterdir() if p.is_dir()):
        logs = sorted(body_dir.glob("episode_*.mcap"))
        if not logs:
            continue
        rows = out[body_dir.name] = {}
        for log in logs:
            results = [e for e in read_events(log) if e.get("kind") == "result"]
            if not results:
                sys.exit(f"{log} has no result event: the episode did not finish")
            result = results[-1]
            if "final_state" not in result:
                sys.exit(f"{log} has no final_state in its result event: run the episodes again to record it")
            kind = "success" if result["success"] else failure_kind(result["final_state"])
            rows[log.name] = (kind, handle_error_deg(np.array(result["final_state"]["cup_pose"])))
    if not out:
        sys.exit(f"{run_dir} holds no episode logs (expected {run_dir}/<embodiment>/episode_*.mcap)")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, help="a run's output folder")
    parser.add_argument("baseline", type=Path, nargs="?", help="another run of the same seeds")
    args = parser.parse_args()
    new = episode_outcomes(args.run)
    base = episode_outcomes(args.baseline) if args.baseline else {}
    for body, rows in new.items():
        shared = sorted(set(rows) & set(base.get(body, {})))
        also = f", {len(shared)} of them also in {args.baseline}" if shared else ""
        print(f"{body}: {len(rows)} episodes in {args.run}{also}")
        print(f"  {'kind':<17} {'run':>5}" + (f" {'baseline':>9} {'only run':>9} {'only base':>9}" if shared else ""))
        for kind in KINDS:
            n = sum(k == kind for k, _ in rows.values())
            line = f"  {kind:<17} {n:>5}"
            if shared:
                b = base[body]
                nb = sum(b[e][0] == kind for e in shared)
                only_new = sum(rows[e][0] == kind and b[e][0] != kind for e in shared)
                only_base = sum(b[e][0] == kind and rows[e][0] != kind for e in shared)
                line += f" {nb:>9} {only_new:>9} {only_base:>9}"
            print(line)
        off = [abs(err) for k, err in rows.values() if k == "handle off"]
        if off:
            print(f"  handle off by: median {np.median(off):.1f} deg, max {max(off):.1f} deg")
        if shared:
            s_new = sum(rows[e][0] == "success" for e in shared)
            s_base = sum(base[body][e][0] == "success" for e in shared)
            ratio = f"{s_new / s_base:.2f}x" if s_base else "n/a (no baseline success)"
            print(f"  successes {s_new} against {s_base} on the same episodes: {ratio}")


if __name__ == "__main__":
    main()
