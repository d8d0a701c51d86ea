"""MCAP bags in rosbag2 Jazzy's layout, without rosbag2.

See ``../shared/docs/rosbag2-mcap-conventions.md``. Modules: :mod:`.msgdefs` (schema text and
type hashes, §2), :mod:`.metadata` (QoS and metadata.yaml, §3 and §5), :mod:`.mcap_io` (one
MCAP file: writer with the bounded-loss flush policy, §1 and pitfall 1), :mod:`.mcap_read`
(tolerant reader, pitfall 2), :mod:`.storage` (bag directories: splitting, reading),
:mod:`.recover` (after a crash), :mod:`.cdr` (exact CDR of a few types), :mod:`.reprocess`
(the offline observer path) and :mod:`.tool` (``bag info|recover|reprocess``). Nothing here
needs a running ROS graph; the nodes are ``nodes/recorder.py`` and ``nodes/player.py``.
"""

from .mcap_io import FLUSH_PERIOD, McapError, McapFileWriter  # noqa: F401
from .metadata import BagMetadata, MetadataError, TopicInfo  # noqa: F401
from .recover import recover  # noqa: F401
from .storage import Bag, BagError, BagMessage, BagWriter  # noqa: F401
