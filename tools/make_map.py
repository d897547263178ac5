"""Write a seeded map family's mission file (ras_mav/maps.py), loadable by `ras-mav plan`.

    python tools/make_map.py FAMILY [--seed N] [--size L] [--count K] [--gap G]
                             [--name MISSION] --out m.toml

Families: random-boxes, forest, corridors, maze, large, mission. A bad argument or a map
that does not fit prints one line and exits 2; nothing is written then.
"""

from __future__ import annotations

import argparse
import sys

from ras_mav import maps


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("family", choices=sorted(maps.FAMILIES))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--size", type=float, default=0.0, help="field side (0: family default)")
    ap.add_argument("--count", type=int, default=-1, help="boxes (-1: family default)")
    ap.add_argument("--gap", type=float, default=maps.GAP)
    ap.add_argument("--name", default="paper", help="family 'mission': the mission's stem")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    if args.seed < 0 or args.size < 0 or args.gap < 0:
        print("make_map: --seed, --size and --gap must be >= 0", file=sys.stderr)
        return 2
    try:
        problem = maps.make_map(args.family, args.seed, args.size, args.count, args.gap,
                                args.name)
    except (ValueError, OSError) as exc:
        print(f"make_map: {exc}", file=sys.stderr)
        return 2
    label = f"{args.family}-s{args.seed}"
    desc = (f"maps.make_map({args.family!r}, seed={args.seed}, size={args.size:g}, "
            f"count={args.count}, gap={args.gap:g}): {len(problem.unsafe)} boxes")
    try:
        maps.write_mission(problem, args.out, label, desc, seed=args.seed)
    except OSError as exc:
        print(f"make_map: {args.out}: cannot write: {exc}", file=sys.stderr)
        return 2
    print(f"{args.out}: {desc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
