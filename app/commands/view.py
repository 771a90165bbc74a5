"""``anticipate view RUN_DIR [--out F.html] [--picture F.png [--at T]]``.

Writes one self-contained HTML page of a run (default ``RUN_DIR/view.html``; no network, it opens
from disk): a time slider with play at 1x or 10x; the top-down scene at that instant from
``RUN_DIR/run.mcap`` (walls, furniture, slots, the robot's footprint and path, persons with their
predicted keypoints, the anticipatory cost map as a heat map, the camera frusta); the tree with
every node's status and feedback at that instant (as ``anticipate replay --at`` prints it,
collapsible); the blackboard; and the event log (a click on an event moves the slider to it).
Without ``run.mcap`` the page still shows the tree, the blackboard and the events, and the
scenario's scene at the start when it can.

``--picture F.png`` also writes a screenshot of the page at ``--at T`` s (default: the start) with
headless Chromium (Debian's ``chromium`` package); its provenance (:mod:`anticipate.app.provenance`)
holds the run's under ``view_of``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["add_parser", "run"]


def add_parser(sub, name: str) -> None:
    p = sub.add_parser(name, help="a run as one HTML page: scene, cost map, tree, blackboard and events over time",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", metavar="RUN_DIR", help="a run directory (its ticks.jsonl, and run.mcap when there)")
    p.add_argument("--out", default=None, metavar="F.html", help="the page to write (default: RUN_DIR/view.html)")
    p.add_argument("--picture", default=None, metavar="F.png", help="also a screenshot of the page (headless Chromium)")
    p.add_argument("--at", type=float, default=None, metavar="T", help="the picture's time, s of the run's clock")
    p.set_defaults(func=run)


def run(args) -> int:
    # Local imports: the CLI imports every command module to build its parser.
    from anticipate.app.provenance import provenance, stamp_picture
    from anticipate.app.viewer.browser import screenshot
    from anticipate.app.viewer.data import build_timeline
    from anticipate.app.viewer.page import write_page

    timeline = build_timeline(args.run)
    out = Path(args.out) if args.out is not None else Path(args.run) / "view.html"
    size = write_page(timeline, out)
    note = f" ({timeline['note']})" if timeline["note"] else ""
    sys.stdout.write(f"wrote {out} ({size / 1e6:.1f} MB){note}\n")
    if args.picture is not None:
        screenshot(out, args.picture, args.at)
        run_provenance = timeline["provenance"] or {}
        stamp_picture(args.picture, provenance("anticipate.picture",
                                               scenario_name=(run_provenance.get("scenario") or {}).get("name"),
                                               seed=run_provenance.get("seed"),
                                               extra={"view_of": run_provenance or None, "at": args.at}))
        sys.stdout.write(f"wrote {args.picture}\n")
    return 0
