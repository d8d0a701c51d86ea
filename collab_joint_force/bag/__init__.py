"""MCAP bags in rosbag2 Jazzy's layout, without rosbag2 (storage only: the offline replay is
``replay/``).

The format and the rosbag2 behaviour it follows: ``docs/bags.md``. Nothing here needs a running
ROS graph; the nodes are ``nodes/recorder.py`` and ``nodes/player.py``.

May import: ``core/``, ``params``, ``conversions``, ``cdr``, ``qos`` (the layers below); not
``schemas/``, ``replay/``, ``nodes/`` or anything above.

* :mod:`.msgdefs`: schema text and type hash of a ROS type
* :mod:`.metadata`: QoS and metadata.yaml
* :mod:`.mcap_io`: one MCAP file: the writer, its storage presets and flush policy
* :mod:`.mcap_read`: the tolerant MCAP reader
* :mod:`.storage`: bag directories: writing with splitting, opening
* :mod:`.consistency`: metadata.yaml against the files
* :mod:`.recover`: rebuilding a bag after a crash
"""

from .mcap_io import FLUSH_PERIOD, McapError, McapFileWriter  # noqa: F401
from .metadata import BagMetadata, MetadataError, TopicInfo  # noqa: F401
from .recover import recover  # noqa: F401
from .storage import Bag, BagError, BagMessage, BagWriter  # noqa: F401
