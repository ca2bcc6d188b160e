"""Write the built-in example study to examples/example-study/ (synthetic data, no real people).

Usage:  python examples/make_example_study.py [OUT_FOLDER] [--seed N]

The folder has the layout the original ROS 1 game writes (games_info/<run>/data/*.csv) and a
study.toml: eight No-TL and eight TL participants plus an expert reference team, each playing a
10-game baseline and 5 x [10 training games, 10 test games]. The games are drawn from a
statistical model of learning curves (win probability and game length by group and practice; see
hrcstats/datasets.py), with step rows that obey the game's rules; the same seed always gives the
same bytes.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hrcstats.datasets import make_example_study
from hrcstats.errors import HrcStatsError


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", type=Path,
                        default=Path(__file__).resolve().parent / "example-study")
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args()
    try:
        folder = make_example_study(args.out, seed=args.seed)
    except HrcStatsError as e:
        sys.exit(f"error: {e}")
    print(f"wrote {folder}")


if __name__ == "__main__":
    main()
