"""``anticipate scenario``: generate scenario files, check a file's camera coverage.

``anticipate scenario generate --seed N --out F.yaml [options]`` writes a room nobody tuned
(:mod:`anticipate.app.scenario_generator`; the options and what they leave to the seed:
``docs/scenarios.md``, "Generated scenarios") and prints what it placed. ``anticipate scenario
check F.yaml`` loads any scenario, prints the coverage of its cameras over the areas and the floor
between them, and the furniture and slots the robot cannot reach from its start. Neither needs
the simulator.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from anticipate.errors import UserError

__all__ = ["add_parser", "run"]

_COUNTS = "an integer or 'any' (default: any)"


def add_parser(subparsers, name: str = "scenario") -> argparse.ArgumentParser:
    p = subparsers.add_parser(name, help="generate scenario files; check a scenario's cameras and reach",
                              description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="action", metavar="ACTION")
    sub.required = True
    g = sub.add_parser("generate", help="write a generated scenario file",
                       description="Writes a scenario file generated from a seed (docs/scenarios.md, "
                                   "'Generated scenarios'); the same seed and options write the same bytes.")
    g.add_argument("--seed", required=True, help="the seed, 0..2^32-1")
    g.add_argument("--out", required=True, help="the scenario file to write (.yaml)")
    g.add_argument("--tables", default=None, help=f"tables in all, 1-6: {_COUNTS}")
    g.add_argument("--extra-tables", default=None, help=f"tables without a slot, 0-2: {_COUNTS}")
    g.add_argument("--chairs", default=None, help=f"chairs (each with a slot), 0-4: {_COUNTS}")
    g.add_argument("--walkers", default=None, help=f"scripted walkers, 0-4: {_COUNTS}")
    g.add_argument("--shape", default="any", help="room shape: rect, L or any (default: any)")
    g.add_argument("--size", nargs=2, metavar=("MIN", "MAX"), default=None,
                   help="range of each side of the room's bounding rectangle, m (default: 10 30)")
    g.add_argument("--arrangement", default="any",
                   help="slot arrangement: rows, U, L, facing, arbitrary or any (default: any)")
    g.add_argument("--unreachable", nargs="?", const="any", default=None, metavar="KIND",
                   help="make slots the robot cannot reach: walled_slot, narrow_gap or any (no KIND: any)")
    g.add_argument("--slot-choice", default="any",
                   help="the co-carrier's slot_choice: nearest, random, fill_order or any (default: any)")
    g.add_argument("--subject", default="any",
                   help="the co-carrier's preset: default, subject_1, subject_2 or any (default: any)")
    g.add_argument("--robot", default="tiago", help="robot model (default: tiago)")
    g.add_argument("--picture", default=None, help="also write a top-down picture of the room (.png)")
    g.set_defaults(func=run)
    c = sub.add_parser("check", help="print a scenario's camera coverage and what the robot cannot reach",
                       description="Prints how many cameras see each point of the areas and of the floor "
                                   "between them, and the furniture and slots the robot cannot reach.")
    c.add_argument("scenario", help="built-in name (lab, lab25, corner, carry) or a scenario YAML file")
    c.add_argument("--range", type=str, default=None,
                   help="count a camera only within this distance, m (default: its far plane)")
    c.set_defaults(func=run)
    return p


def run(args) -> int:
    if args.action == "generate":
        return _generate(args)
    return _check(args)


def _options(args):
    from anticipate.app.scenario_generator.options import DEFAULT_SIZE, GeneratorError, GeneratorOptions, parse_count

    size = DEFAULT_SIZE
    if args.size is not None:
        try:
            size = (float(args.size[0]), float(args.size[1]))
        except ValueError:
            raise GeneratorError(f"--size: expected two numbers MIN MAX, got {' '.join(args.size)}") from None
    options = GeneratorOptions(
        tables=parse_count(args.tables, "--tables"), extra_tables=parse_count(args.extra_tables, "--extra-tables"),
        chairs=parse_count(args.chairs, "--chairs"), walkers=parse_count(args.walkers, "--walkers"),
        shape=args.shape, size=size, arrangement=args.arrangement, unreachable=args.unreachable,
        slot_choice=args.slot_choice, subject=args.subject, robot=args.robot)
    options.check()
    return options


def _generate(args) -> int:
    from anticipate.app.scenario_generator import generate
    from anticipate.app.scenario_generator.options import parse_seed

    seed = parse_seed(args.seed)
    options = _options(args)
    out = Path(args.out)
    picture = Path(args.picture) if args.picture else None
    if picture is not None and picture.suffix.lower() != ".png":
        raise UserError(f"--picture: expected a .png file, got {args.picture}")
    result = generate(seed, options)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(result.text)
    except OSError as exc:
        raise UserError(f"--out: cannot write {out}: {exc.strerror}") from None
    print(f"wrote {out}: {result.summary}")
    print(f"cameras: {result.coverage.describe()}")
    unreachable = result.scenario.generator.unreachable if result.scenario.generator else None
    if unreachable is not None:
        print(f"unreachable on purpose ({unreachable.kind}): {', '.join(unreachable.slots)}")
    if picture is not None:
        _picture(picture, result.scenario)
        print(f"wrote {picture}")
    return 0


def _picture(path: Path, scenario) -> None:
    from anticipate.app.provenance import provenance, stamp_picture
    from anticipate.sim.topdown import save_topdown  # matplotlib only, no simulator

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        save_topdown(path, scenario, title=scenario.name)
    except OSError as exc:
        raise UserError(f"--picture: cannot write {path}: {exc.strerror}") from None
    stamp_picture(path, provenance("anticipate.picture", scenario=scenario, scenario_name=scenario.name,
                                   seed=scenario.seed))


def _check(args) -> int:
    from anticipate.app.scenario_generator.coverage import scenario_coverage
    from anticipate.app.scenario_generator.reach import unreachable
    from anticipate.scenario import load_scenario
    from anticipate.validation import check_number

    max_range = None
    if args.range is not None:
        try:
            max_range = float(args.range)
        except ValueError:
            raise UserError(f"--range: expected a number, got {args.range!r}") from None
        check_number(max_range, 0.1, 100.0, where="--range", unit="m")
    scenario = load_scenario(args.scenario)
    report = scenario_coverage(scenario, max_range)
    print(f"{scenario.name}: {report.describe()}")
    missing = unreachable(scenario)
    print(f"{scenario.name}: the robot reaches " + (f"everything but {', '.join(missing)}" if missing
                                                    else "every piece of furniture and every slot"))
    return 0
