"""The offline replay: a bag's inputs through the nodes' message paths, without a ROS graph.

* :mod:`.batch`: runs of messages as columns
* :mod:`.reprocess`: the offline path over a bag
* :mod:`.stage_base`: what the stages share: the stage interface, the emitted messages
* :mod:`.observer_stage`: its observer stage
* :mod:`.controller_stage`: its controller stage
* :mod:`.tool`: ``bag info|recover|reprocess`` (``bag score``: ``bag_command.py``)

May import: ``schemas/`` and every layer below it (``bag/`` for the storage, the core's
observer and law); not ``nodes/`` or anything above.
"""
