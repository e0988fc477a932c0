"""Timing of the closed-form UR5e IK from the command line.

Run ``python -m planning.bench_kinematics`` to print ``benchmark_ik()`` (defaults: 1000 poses,
seed 0) as JSON. ``benchmark_ik`` itself lives in ``planning.ur5e_kinematics``.
"""

from __future__ import annotations

import json

from planning.ur5e_kinematics import benchmark_ik

__all__ = ["benchmark_ik", "main"]


def main() -> None:
    """Print ``benchmark_ik()`` with its defaults as JSON."""
    print(json.dumps(benchmark_ik(), indent=2))


if __name__ == "__main__":
    main()
