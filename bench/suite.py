"""The benchmark suite from the repo: the same as ``warpphys bench`` (warpphys/bench_suite.py).

    python bench/suite.py --quick --out bench_out        # under 5 minutes on 2 cores
    python bench/suite.py --full --out bench_full --resume
    python bench/suite.py --budget 0.005 --scene chain5
"""

from __future__ import annotations

import sys

from warpphys.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
