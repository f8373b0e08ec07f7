"""Stability envelope (issue 12, item 4): every case of ``warpphys.envelope`` on every solver,
swept until it fails, printed as a Markdown table (last stable value, first failing value and the
numbers that failed it) with the criteria; ``--json FILE`` keeps every row.

    python bench/envelope.py [--quick] [--case NAME ...] [--solver LABEL ...] [--json rows.jsonl]

The same as ``python -m warpphys.envelope``; ``warpphys bench`` renders the same rows. CPU only,
one world per swept value (or one world per value in one model, for the per-world sweeps): the
envelope measures where the physics breaks, not speed.
"""

from __future__ import annotations

import sys

from warpphys.envelope import main

if __name__ == "__main__":
    sys.exit(main())
