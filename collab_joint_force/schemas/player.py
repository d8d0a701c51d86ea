"""The ``player`` node's parameters: schema and whole-configuration check.

No rclpy: the node (:mod:`collab_joint_force.nodes.player`) and ``tools/gen_config.py`` read
the table here.
"""

from __future__ import annotations

from typing import List

from collab_joint_force.params import Config, Param

SCHEMA = [
    Param('bag', '', 'bag directory (with metadata.yaml) or .mcap file to play',
          read_only=True),
    Param('rate', 1.0, 'playback speed factor', '', 1e-3, 1e3, read_only=True),
    Param('topics', ['*'], 'topics to play (fnmatch patterns, * = every topic)',
          read_only=True),
    Param('start_offset', 0.0, 'start this far into the bag', 's', 0.0, 1e9, read_only=True),
    Param('loop', False, 'play again from the start when done', read_only=True),
    Param('clock_rate', 0.0, 'publish /clock at this rate (0 = off)', 'Hz', 0.0, 1e4,
          read_only=True),
    Param('delay', 0.0, 'wait this long before playing', 's', 0.0, 1e6, read_only=True),
    Param('wait_for_subscribers', 5.0, 'wait up to this long for subscribers to the played '
          'topics to be discovered and matched before the first message (0 = do not wait)',
          's', 0.0, 60.0, read_only=True),
]


def validate(cfg: Config) -> List[str]:
    """Whole-configuration check (the bag itself is checked when the node opens it)."""
    return []
