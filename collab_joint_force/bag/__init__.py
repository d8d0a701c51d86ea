"""MCAP bags in rosbag2 Jazzy's layout, without rosbag2.

The format and the rosbag2 behaviour it follows: ``docs/bags.md``. Modules: :mod:`.msgdefs`
(schema text and type hashes), :mod:`.metadata` (QoS and metadata.yaml), :mod:`.mcap_io` (one
MCAP file: writer with the storage presets and the bounded-loss flush policy), :mod:`.mcap_read`
(tolerant reader), :mod:`.storage` (bag directories: splitting, reading),
:mod:`.recover` (after a crash), :mod:`.cdr` (exact CDR of a few types), :mod:`.reprocess`
(the offline observer path) and :mod:`.tool` (``bag info|recover|reprocess``). Nothing here
needs a running ROS graph; the nodes are ``nodes/recorder.py`` and ``nodes/player.py``.
"""

from .mcap_io import FLUSH_PERIOD, McapError, McapFileWriter  # noqa: F401
from .metadata import BagMetadata, MetadataError, TopicInfo  # noqa: F401
from .recover import recover  # noqa: F401
from .storage import Bag, BagError, BagMessage, BagWriter  # noqa: F401
