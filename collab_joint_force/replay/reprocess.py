"""The offline path: run the algorithm cores over a bag, as fast as the CPU allows.

``reprocess(bag, out_dir, params, stages)`` reads the bag's inputs in log-time order, feeds
them to a chain of *stages* and writes what they emit (plus a copy of the inputs) to a new bag,
with log_time = the input's log_time. Deterministic: no clock is read, no graph.

Stages (:data:`STAGES`): ``observer`` (:class:`ObserverStage`) and ``controller``
(:class:`~.controller_stage.ControllerStage`), each the message path of its live node without
the node: the node's schema, validation and core construction, the same conversions and
rules, the same output messages. Fed the same messages they give the live outputs to the last
bit. The observer stage replays the collision detector too: it reads the bag's
``expected_torque`` (the live controller's; a controller stage runs after it and cannot feed
it) and emits ``collision`` as the node publishes it. Stages run in the order given, each
seeing the messages of the bag *and* the outputs of the stages before it; a topic a stage
produces is not fed from the bag: ``--stages observer controller`` recomputes
``external_torque``, ``contact`` and ``collision`` and the controller uses those, each
recomputed estimate (with what its joint state also gave) taking the place of the live one
with the same stamp in the bag (:class:`_Retimer`), so that with the live gains the controller
sees what the live one saw, in the same order, and gives the live commands to the bit.

Parameters: ``NAME`` applies to every stage whose node has it (an error if none has), and
``STAGE.NAME`` (``observer.Ka``, ``impedance_controller.M``; ``controller.M`` also works) to
that stage only; a prefix naming a stage that is not run is ignored, so one set of
parameters serves several runs.

Stage interface (:class:`~.stage_base.Stage`): ``name``, ``inputs`` (topics), ``outputs``
(topic -> (type, offered QoS)), ``process(topic, log_time, data) -> [(topic, log_time, data),
...]`` for one message, and ``summary()``; optionally ``process_rows(rows) -> rows`` for a run
of messages at once (:class:`~.batch.Rows`, outputs carrying the ``origin`` of their input),
which must emit what ``process`` would. Speed: the bag is read a chunk at a time into columns
(:func:`~.batch.read_runs`), joint states are decoded and the estimates encoded with numpy
over runs of one layout (:mod:`.cdr`); the observer itself is
:class:`~collab_joint_force.core.observer.cycle.ObserverCycle` sample by sample, as live
(there is no batch recursion of it); ``batch=False`` takes the message-by-message path
(``Bag.messages``, ``process``), which the tests hold the fast one to.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
import bisect
import itertools
import os
import time
from typing import Any, Dict, Iterator, List, Optional, Sequence, Tuple

from collab_joint_force.cdr import decode_joint_state

from .batch import read_runs, Rows, write_rows
from .controller_stage import ControllerStage
from .observer_stage import ObserverStage
from .stage_base import Stage
from collab_joint_force.bag.storage import Bag, BagWriter

#: Stage name -> class(params, namespace), with ``schema()`` and ``node`` (its node's name).
STAGES: Dict[str, Any] = {'observer': ObserverStage, 'controller': ControllerStage}


def stage_params(params: Dict[str, Any], stages: Sequence[str]) -> List[Dict[str, Any]]:
    """Split ``NAME`` / ``STAGE.NAME`` parameters over ``stages`` (see the module doc)."""
    alias = {}
    for s, f in STAGES.items():
        alias[s] = alias[f.node] = s
    names = [{p.name for p in STAGES[s].schema()} for s in stages]
    out: List[Dict[str, Any]] = [{} for _ in stages]
    for key, value in params.items():
        prefix, dot, name = key.rpartition('.')
        if dot and prefix:
            if prefix not in alias:
                raise ValueError(f'parameter {key}: no stage {prefix!r} (stages: '
                                 f'{", ".join(sorted(alias))})')
            for i, s in enumerate(stages):
                if s == alias[prefix]:
                    out[i][name] = value
            continue
        hits = [i for i, known in enumerate(names) if key in known]
        if not hits:
            raise ValueError(f'unknown parameter {key} (stages run: {", ".join(stages)})')
        for i in hits:
            out[i][key] = value
    return out


@dataclass
class Report:
    """What a reprocess run did."""

    out_dir: str
    inputs: int = 0
    outputs: Dict[str, int] = field(default_factory=dict)
    bag_duration: float = 0.0        # [s] of log time covered by the inputs
    wall_time: float = 0.0           # [s]
    stages: Dict[str, Dict[str, int]] = field(default_factory=dict)

    @property
    def speed(self) -> float:
        """Multiple of real time (bag duration / wall time)."""
        return self.bag_duration / self.wall_time if self.wall_time > 0 else float('inf')


def _per_message(stage: Stage, rows: Rows) -> Rows:
    """``process`` over every row: the reference path, and stages without ``process_rows``."""
    out = Rows.empty()
    for topic, when, data, origin in zip(rows.topic, rows.log_time, rows.data, rows.origin):
        for t, lt, d in stage.process(topic, when, data):
            out.topic.append(t)
            out.log_time.append(lt)
            out.publish_time.append(lt)
            out.origin.append(origin)
            out.data.append(d)
    return out


def _single_runs(bag: Bag, topics: Sequence[str]) -> Iterator[Rows]:
    for m in bag.messages(topics):
        yield Rows([m.topic], [m.log_time], [m.publish_time], [0], [m.data])


class _Retimer:
    """Puts a stage's recomputed estimates where the live ones are in the bag.

    When a later stage consumes a topic an earlier one recomputes (``external_torque`` with
    ``--stages observer controller``) and the bag holds the live messages of that topic, each
    recomputed message (with what the stage emitted along with it, ``contact``) takes the
    place and log_time of the first live message after its input with the same stamp: the
    controller then sees estimates, desired forces and references in the order the live one
    did. When the live stream skips that stamp (the first live stamp after the input is
    larger) the message goes there; at the end of the bag, after everything. The live messages
    themselves are neither fed nor copied.
    """

    def __init__(self, topics: Sequence[str]) -> None:
        self.topics = set(topics)
        self.held: List[Tuple[int, Rows]] = []

    @staticmethod
    def stamp(data: bytes) -> Optional[int]:
        """A JointState's stamp [ns], None when it cannot be read."""
        try:
            st = decode_joint_state(data).header.stamp
        except ValueError:
            return None
        return st.sec * 1_000_000_000 + st.nanosec

    def split(self, rows: Rows) -> Tuple[Rows, List[Tuple[int, int, int]]]:
        """(rows without the live messages, [(origin, log_time, stamp) of each live one])."""
        keep, anchors = [], []
        for i, t in enumerate(rows.topic):
            if t in self.topics:
                stamp = self.stamp(rows.data[i])
                if stamp is not None:
                    anchors.append((rows.origin[i], rows.log_time[i], stamp))
            else:
                keep.append(i)
        return (rows if len(keep) == len(rows) else rows.take(keep)), anchors

    def place(self, out: Rows, anchors: List[Tuple[int, int, int]], end: bool) -> Rows:
        """``out`` (and what was held) moved to the live positions; the rest held back."""
        groups = list(self.held)
        self.held = []
        i, n = 0, len(out)
        while i < n:
            j = i
            while j < n and out.origin[j] == out.origin[i]:
                j += 1
            g = out.take(range(i, j))
            stamp = next((self.stamp(d) for t, d in zip(g.topic, g.data) if t in self.topics),
                         None)
            groups.append((stamp, g) if stamp is not None else (None, g))
            i = j
        claimed: set = set()
        placed = []
        starts = [a[0] for a in anchors]
        for stamp, g in groups:
            if stamp is None:
                placed.append(g)
                continue
            k = bisect.bisect_right(starts, g.origin[0]) if g.origin[0] >= 0 else 0
            while k < len(anchors) and (anchors[k][2] < stamp or
                                        (anchors[k][2] == stamp and k in claimed)):
                k += 1
            if k < len(anchors):
                origin, when, live = anchors[k]
                if live == stamp:
                    claimed.add(k)
                g.origin = [origin] * len(g)
                g.log_time = [when] * len(g)
                g.publish_time = list(g.log_time)
                placed.append(g)
            elif end:
                g.origin = [1 << 62] * len(g)
                placed.append(g)
            else:
                g.origin = [-1] * len(g)
                self.held.append((stamp, g))
        return Rows.concat(placed).by_origin()


def _sync(writer: BagWriter) -> None:
    """fsync the files written (metadata.yaml is synced by the writer)."""
    for f in writer.metadata.files:
        try:
            fd = os.open(str(writer.dir / f.path), os.O_RDONLY)
        except OSError:
            continue
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _topics(bag: Bag, chain: List[Stage]) -> Tuple[List[str], List[str]]:
    """``(wanted, live)``: the bag topics the chain reads from the bag, and those a stage
    recomputes for a later one while the bag holds the live JointState messages of them
    (put where the live ones were: :class:`_Retimer`)."""
    made_by = {t: i for i, st in enumerate(chain) for t in st.outputs}
    wanted = sorted({t for st in chain for t in st.inputs
                     if t in bag.topics and t not in made_by})
    live = sorted({t for i, st in enumerate(chain) for t in st.inputs
                   if made_by.get(t, i) < i and t in bag.topics
                   and bag.topics[t].type == 'sensor_msgs/msg/JointState'})
    return wanted, live


def _open(out_dir: str, bag: Bag, chain: List[Stage], wanted: List[str],
          copy_inputs: bool) -> Tuple[BagWriter, Dict[str, int]]:
    """The output bag and its topic ids: the copied inputs (bag order), then the outputs."""
    writer = BagWriter(out_dir, fsync=False)     # one fsync at the end, not one per chunk
    ids: Dict[str, int] = {}
    if copy_inputs:
        for t in wanted:
            info = bag.topics[t]
            ids[t] = writer.create_topic(t, info.type, info.serialization_format,
                                         info.offered_qos_profiles, info.type_description_hash)
    for st in chain:
        for topic, (type_name, offers) in st.outputs.items():
            ids.setdefault(topic, writer.create_topic(topic, type_name, 'cdr', offers))
    return writer, ids


@dataclass
class _Run:
    """One reprocess run's chain and its fixed choices."""

    chain: List[Stage]
    batch: bool
    copy_inputs: bool
    retimer: Optional[_Retimer]
    retimed: set
    counts: Counter = field(default_factory=Counter)
    inputs: int = 0

    def feed(self, rows: Rows, end: bool) -> Rows:
        """One run of bag rows through the chain -> everything to write, in order."""
        anchors: List[Tuple[int, int, int]] = []
        if self.retimer is not None:
            rows, anchors = self.retimer.split(rows)
        parts = [rows] if self.copy_inputs else []
        pending = rows
        for level, st in enumerate(self.chain):
            take = [i for i, t in enumerate(pending.topic) if t in st.inputs]
            out = Rows.empty()
            if take:
                sub = pending if len(take) == len(pending) else pending.take(take)
                run = getattr(st, 'process_rows', None) if self.batch else None
                out = run(sub) if run is not None else _per_message(st, sub)
            if level in self.retimed:
                out = self.retimer.place(out, anchors, end)
            if len(out):
                self.counts.update(out.topic)
                parts.append(out)
                if level + 1 < len(self.chain):
                    pending = Rows.concat([pending, out]).by_origin()
        self.inputs += len(rows)
        return Rows.concat(parts).by_origin() if len(parts) > 1 else (
            parts[0] if parts else Rows.empty())


def _write(writer: BagWriter, ids: Dict[str, int], done: Rows, batch: bool) -> None:
    if batch:
        write_rows(writer, ids, done)
        return
    for topic, when, data, pub in zip(done.topic, done.log_time, done.data, done.publish_time):
        writer.write(ids[topic], when, data, pub)


def reprocess(bag_path: str, out_dir: str, params: Optional[Dict[str, Any]] = None,
              stages: Sequence[str] = ('observer',), copy_inputs: bool = True,
              namespace: str = '', batch: bool = True) -> Report:
    """Run ``stages`` over ``bag_path`` and write ``out_dir`` (a new bag directory).

    ``params``: see the module doc; ``namespace`` is the one the live nodes ran in;
    ``batch=False``: message by message (same output, slower).
    Raises ValueError for bad parameters or an unknown stage, BagError for a bad bag.
    """
    stages = list(stages)
    unknown = [s for s in stages if s not in STAGES]
    if unknown or not stages:
        raise ValueError(f'unknown stage(s) {unknown}: known are {sorted(STAGES)}')
    bag = Bag(bag_path)
    chain = [STAGES[s](p, namespace) for s, p in zip(stages, stage_params(params or {},
                                                                          stages))]
    wanted, live = _topics(bag, chain)
    made_by = {t: i for i, st in enumerate(chain) for t in st.outputs}
    run = _Run(chain, batch, copy_inputs, _Retimer(live) if live else None,
               {made_by[t] for t in live})
    report = Report(out_dir=out_dir)
    writer, ids = _open(out_dir, bag, chain, wanted, copy_inputs)
    first = last = None
    runs = read_runs(bag, wanted + live) if batch else _single_runs(bag, wanted + live)
    t0 = time.perf_counter()
    try:
        for rows in itertools.chain(runs, [None]):
            end = rows is None
            if end:
                if run.retimer is None or not run.retimer.held:
                    break
                rows = Rows.empty()
            elif not len(rows):
                continue
            else:
                first = rows.log_time[0] if first is None else first
                last = rows.log_time[-1]
            _write(writer, ids, run.feed(rows, end), batch)
    finally:
        writer.close()
        _sync(writer)
    report.wall_time = time.perf_counter() - t0
    report.inputs = run.inputs
    report.outputs = dict(run.counts)
    report.bag_duration = 0.0 if first is None else (last - first) * 1e-9
    report.stages = {st.name: st.summary() for st in chain}
    return report
