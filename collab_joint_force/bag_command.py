"""``bag``: the package's ``ros2 bag`` (console script ``ros2 run collab_joint_force bag``).

``info``, ``recover`` and ``reprocess`` are :mod:`collab_joint_force.replay.tool`'s; ``score`` (the
metrics of a recorded run) is :mod:`collab_joint_force.scenarios.score`'s. The two are joined
here, above both, so that the bag layer never imports the scenarios that read it.
"""

from __future__ import annotations

import sys
from typing import List, Optional

from collab_joint_force.replay import tool


def _score(args: List[str]) -> int:
    from collab_joint_force.scenarios.score import main as score_main
    return score_main(args, prog='bag score')


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point; returns the exit code."""
    return tool.main(argv, {'score': ('metrics of a recorded run (see scenarios.score)',
                                      _score)})


if __name__ == '__main__':
    sys.exit(main())
