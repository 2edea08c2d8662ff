"""``python -m tests.replay.update``: rewrite the replay references from this code.

Run it after a deliberate change to the controller or the radio, and commit the changed
``*.ref.json`` with the change (its diff shows which messages moved). To add a case from
a demo run: ``python -m tests.replay.update --add NAME --from RUN/run.mcap --case CASE.json``.
"""
from __future__ import annotations

import argparse
import shutil
import sys

from fieldnav.records.mcapfile import copy
from tests.replay.process_replay import HERE, Case, cases, compare, run_case, write_reference

CASE_KEYS = ["poses", "cmd", "radio_tx"]     # what a case keeps of a recording: no video


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.replay.update", description=__doc__.splitlines()[0])
    parser.add_argument("--add", metavar="NAME", help="a new case")
    parser.add_argument("--from", dest="source", metavar="RUN.mcap", help="the recording of the new case")
    parser.add_argument("--case", metavar="CASE.json", help="the new case's navigator, robots, goals, links")
    args = parser.parse_args(argv)
    if args.add:
        if not (args.source and args.case):
            print("update: --add needs --from RUN.mcap and --case CASE.json", file=sys.stderr)
            return 2
        copy(args.source, HERE / f"{args.add}.mcap", CASE_KEYS)
        shutil.copyfile(args.case, HERE / f"{args.add}.case.json")
    for name in cases():
        moved = compare(name) if (HERE / f"{name}.ref.json").exists() else ["new"]
        path = write_reference(run_case(Case.load(name)))
        print(f"{path.name}: " + ("unchanged" if not moved else f"rewritten ({moved[0]})"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
