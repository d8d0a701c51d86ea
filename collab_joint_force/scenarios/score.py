"""Score a recorded run: bag -> time series -> the scenario's metrics.

``python -m collab_joint_force.scenarios.score <bag> [--json] [--scenario NAME|FILE]
[--variant V]`` (also ``python -m collab_joint_force.demo score ...``). ``<bag>`` is a bag
directory (its ``metadata.yaml`` lists the files; without one every ``*.mcap`` in it) or a bare
``.mcap``. Messages are read with ``mcap`` and decoded with ``mcap_ros2``, so any bag with the
package's topics scores the same way, a real robot's included:

* the time grid is the stamps of ``/sim_bridge/ground_truth`` (else of ``/joint_states``),
  in seconds;
* stamped topics (``/external_torque``, ``/impedance_controller/status``, ``/collision``) are
  aligned by stamp, ``/expected_torque`` one cycle late (the observer's detector uses the
  expectation of the previous estimate);
  unstamped ones (``/contact``, ``/desired_force``, ``/reference_position``,
  ``/position_command``) held from their log time (the recorder's clock: sim time);
* ``F`` is the ground truth's ``contact_force`` and ``tau`` its ``tau_ext``; without ground truth
  (a real robot) ``F = max(0, -side tau_hat)`` and the observer metrics are undefined (null);
* which metrics to compute comes from the ``/scenario`` message the runner records (or
  ``--scenario``); a bag whose ``/scenario`` messages disagree holds more than one run and is
  refused. A bag with neither (recorded by hand, a real joint's) gets the metrics of any run
  (:mod:`.any_bag`: force error, contacts, collisions, reactions, time above force_max,
  free-motion noise, input gaps) and the reason for each one it cannot compute. Only the
  first joint is scored.
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import sys
from typing import Any, Dict, Iterator, List, Optional, Tuple

import numpy as np

from collab_joint_force.core import metrics as cm
from collab_joint_force.scenarios.measures import Series, compute

TRUTH = '/sim_bridge/ground_truth'
STATUS = '/impedance_controller/status'
READ_TOPICS = ['/joint_states', '/external_torque', '/contact', '/position_command',
               '/desired_force', '/reference_position', TRUTH, STATUS, '/scenario',
               '/expected_torque', '/collision']


class ScoreError(ValueError):
    """The path is not a readable bag, or lacks what scoring needs; one line, says which."""


def bag_files(path: str) -> List[pathlib.Path]:
    """The ``.mcap`` files of a bag directory (metadata.yaml order) or the file itself."""
    p = pathlib.Path(path)
    if p.is_file():
        return [p]
    if not p.is_dir():
        raise ScoreError(f'{path}: no such bag (neither a directory nor a file)')
    meta = p / 'metadata.yaml'
    if meta.is_file():
        import yaml
        try:
            info = (yaml.safe_load(meta.read_text()) or {}).get('rosbag2_bagfile_information',
                                                                {})
            files = [p / f for f in info.get('relative_file_paths') or []]
        except Exception:  # noqa: BLE001 - fall back to the directory listing
            files = []
        if files and all(f.is_file() for f in files):
            return files
    files = sorted(p.glob('*.mcap'))
    if not files:
        raise ScoreError(f'{path}: a directory without any .mcap file is not a bag')
    return files


def messages(path: str, topics: List[str]) -> Iterator[Tuple[str, int, Any]]:
    """(topic, log_time ns, decoded message) of a bag in log-time order per file."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    for f in bag_files(path):
        with open(f, 'rb') as stream:
            try:
                reader = make_reader(stream, decoder_factories=[DecoderFactory()])
                for _s, channel, msg, decoded in reader.iter_decoded_messages(
                        topics=topics, log_time_order=True):
                    yield channel.topic, msg.log_time, decoded
            except (McapError, ValueError, EOFError) as exc:
                raise ScoreError(f'{f}: not a readable MCAP file: {exc}') from None


def channel_topics(path: str) -> set:
    """The topics a bag has channels for, messages or not (from each file's summary)."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    topics = set()
    for f in bag_files(path):
        with open(f, 'rb') as stream:
            try:
                summary = make_reader(stream).get_summary()
            except (McapError, ValueError, EOFError):
                continue           # messages() says why, if the file cannot be read at all
            if summary is not None:
                topics |= {c.topic for c in summary.channels.values()}
    return topics


def _stamp(msg: Any) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


#: stamped first-joint columns: topic -> (message field, time column, value column)
_FIRST_JOINT = {'/joint_states': ('position', 'js_t', 'js_q'),
                '/external_torque': ('effort', 'et_t', 'et'),
                '/expected_torque': ('effort', 'ex_t', 'ex'),
                '/collision': ('position', 'col_t', 'col')}   # <joint>/active of the first
#: named vectors, whole rows: topic -> (names key, time column, value column)
_NAMED = {TRUTH: ('truth', 'truth_t', 'truth'), STATUS: ('status', 'st_t', 'st')}
#: unstamped first values on the log time: topic -> column
_LOGGED = {'/desired_force': 'fd', '/reference_position': 'ref', '/position_command': 'cmd'}


def read(path: str) -> Tuple[Dict[str, Any], Dict[str, Any]]:
    """Raw columns of a bag and its ``/scenario`` document (``{}`` when absent)."""
    cols: Dict[str, Any] = {k: [] for k in ('truth_t', 'truth', 'js_t', 'js_q', 'et_t', 'et',
                                            'st_t', 'st', 'contact', 'fd', 'ref', 'cmd',
                                            'ex_t', 'ex', 'col_t', 'col')}
    names: Dict[str, List[str]] = {}
    scens: List[str] = []
    for topic, log_ns, m in messages(path, READ_TOPICS):
        if topic in _FIRST_JOINT:
            field, t_col, v_col = _FIRST_JOINT[topic]
            values = getattr(m, field)
            if values:
                cols[t_col].append(_stamp(m))
                cols[v_col].append(values[0])
        elif topic in _NAMED:
            key, t_col, v_col = _NAMED[topic]
            names.setdefault(key, list(m.name))
            cols[t_col].append(_stamp(m))
            cols[v_col].append(list(m.position))
        elif topic == '/contact':
            cols['contact'].append((log_ns * 1e-9, float(m.data)))
        elif topic in _LOGGED:
            if m.data:
                cols[_LOGGED[topic]].append((log_ns * 1e-9, m.data[0]))
        elif topic == '/scenario':
            scens.append(m.data)
    cols['names'] = names
    cols['topics'] = channel_topics(path)
    return cols, _scenario(path, scens)


def _scenario(path: str, texts: List[str]) -> Dict[str, Any]:
    """The one ``/scenario`` document of a bag; ScoreError when its messages disagree (the bag
    holds more than one run, e.g. a latched message of an earlier run was recorded too)."""
    docs = []
    for text in texts:
        try:
            doc = json.loads(text)
        except ValueError:
            doc = {}
        if doc not in docs:
            docs.append(doc)
    if len(docs) > 1:
        runs = ', '.join(f"{d.get('name', '?')}/{d.get('variant', '?')}"
                         if isinstance(d, dict) else '?' for d in docs)
        raise ScoreError(f'{path}: {len(texts)} /scenario messages disagree ({runs}): the bag '
                         'holds more than one run, not scoring it')
    return docs[0] if docs and isinstance(docs[0], dict) else {}


def _held(t: np.ndarray, events: List[Tuple[float, float]], initial: float) -> np.ndarray:
    if not events:
        return np.full(t.shape, initial)
    ev = np.asarray(events, dtype=float)
    return cm.hold(t, ev[:, 0], ev[:, 1], initial)


def _by_stamp(t: np.ndarray, ts: List[float], vals: Any) -> np.ndarray:
    """Values of a stamped stream on the grid: the latest one stamped at or before each t."""
    if not len(ts):
        return np.full(t.shape, math.nan)
    return cm.hold(t, np.asarray(ts), np.asarray(vals, dtype=float), math.nan)


def series(cols: Dict[str, Any], side: int = 1) -> Series:
    """The :class:`Series` of a bag's columns (module docstring)."""
    names = cols['names']
    if cols['truth_t']:
        t = np.asarray(cols['truth_t'])
        tr = np.asarray(cols['truth'], dtype=float)
        idx = {n: i for i, n in enumerate(names['truth'])}

        def col(n: str) -> np.ndarray:
            return tr[:, idx[n]] if n in idx else np.full(t.shape, math.nan)
        force, tau, q, q_cmd, kv = (col('contact_force'), col('tau_ext'), col('q'),
                                    col('q_cmd'), col('kv'))
        source = 'truth'
    elif cols['js_t']:
        t = np.asarray(cols['js_t'])
        q = np.asarray(cols['js_q'], dtype=float)
        tau, kv, source = None, np.full(t.shape, math.nan), 'estimate'
        q_cmd = _held(t, cols['cmd'], math.nan)
    else:
        raise ScoreError('no /sim_bridge/ground_truth and no /joint_states: nothing to score')
    est = _by_stamp(t, cols['et_t'], cols['et'])
    if source == 'estimate':
        force = np.maximum(0.0, -side * np.nan_to_num(est))
    phase = k_est = np.full(t.shape, math.nan)
    reaction = None
    if cols['st_t']:
        st = np.asarray(cols['st'], dtype=float)
        sidx = {n.split('/', 1)[-1]: i for i, n in reversed(list(enumerate(names['status'])))}
        if 'phase' in sidx:
            phase = _by_stamp(t, cols['st_t'], st[:, sidx['phase']])
        if 'k_env' in sidx:
            k_est = _by_stamp(t, cols['st_t'], st[:, sidx['k_env']])
        if 'collision' in sidx:
            reaction = _by_stamp(t, cols['st_t'], st[:, sidx['collision']])
    ref0 = cols['ref'][0][1] if cols['ref'] else math.nan
    collision = expected = None
    if cols['col_t'] or cols['ex_t']:   # a run with the collision detector (issue 16)
        collision = cm.hold(t, np.asarray(cols['col_t']), np.asarray(cols['col']), 0.0) > 0.5
    if cols['ex_t']:   # the expectation of the previous stamp is the one used at t
        expected = cm.hold(t - 1e-4, np.asarray(cols['ex_t']), np.asarray(cols['ex']), 0.0)
    return Series(t=t, force=force, tau_true=tau, est=est,
                  flag=_held(t, cols['contact'], 0.0) > 0.5, fd=_held(t, cols['fd'], 0.0),
                  q=q, q_cmd=q_cmd, q_ref=_held(t, cols['ref'], ref0), kv=kv, k_est=k_est,
                  phase=phase, force_source=source, collision=collision, expected=expected,
                  reaction=reaction)


def clean(value: float) -> Optional[float]:
    """A metric for JSON: inf and nan become None, numbers are rounded to 6 significant
    digits (far below any target's resolution; keeps reports stable)."""
    if value is None or not math.isfinite(value):
        return None
    return float(f'{value:.6g}')


def fmt(value: Optional[float]) -> str:
    """A metric for people: 4 significant digits, 'never' for inf, '-' for undefined."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return '-'
    if math.isinf(value):
        return 'never'
    return f'{value:.4g}'


def score_bag(path: str, scenario: Optional[Dict[str, Any]] = None,
              force_max: Optional[float] = None, side: int = 1) -> Dict[str, Any]:
    """Metrics of one bag: ``{'scenario', 'variant', 'role', 'force_source', 'metrics'}``.

    ``scenario`` (a ``/scenario`` document) overrides the one recorded in the bag. Values are
    floats, ``inf`` = never and ``nan`` = undefined (:func:`clean` them for JSON). A bag with
    neither is scored as any recorded run (:func:`score_any`; ``force_max``, ``side``)."""
    cols, recorded = read(path)
    doc = scenario or recorded
    if not doc or 'metrics' not in doc:
        return score_any(cols, force_max, side)
    s = series(cols, int(doc.get('side', 1)))
    values = compute(s, doc['metrics'], float(doc.get('threshold', 0.3)))
    return {'scenario': doc.get('name', ''), 'variant': doc.get('variant', ''),
            'role': doc.get('role', ''), 'force_source': s.force_source,
            'metrics': values}


def score_any(cols: Dict[str, Any], force_max: Optional[float] = None,
              side: int = 1) -> Dict[str, Any]:
    """A run without ``/scenario`` (:mod:`.any_bag`): the metrics its topics allow, and in
    ``not_computed`` the reason for each one they do not; ``force_max`` defaults to the
    controller's, the contact threshold is the observer's default collision_threshold."""
    from collab_joint_force.params import defaults
    from collab_joint_force.scenarios.any_bag import score_run
    from collab_joint_force.schemas import impedance_controller, observer
    limit = (float(defaults(impedance_controller.SCHEMA)['force_max']) if force_max is None
             else float(force_max))
    threshold = float(defaults(observer.SCHEMA)['collision_threshold'])
    s = series(cols, side)
    recorded = {'desired_force': bool(cols['fd']), 'contact': bool(cols['contact']),
                'collision': bool(cols['col_t']) or '/collision' in cols.get('topics', ()),
                'status': bool(cols['st_t']),
                'estimate': bool(cols['et_t'])}
    stamps = {'joint_states': cols['js_t'], 'external_torque': cols['et_t']}
    values, why = score_run(s, recorded, stamps, limit, threshold)
    return {'scenario': '', 'variant': '', 'role': 'any recorded run',
            'force_source': s.force_source, 'force_max': limit, 'metrics': values,
            'not_computed': why}


def scenario_doc(name_or_path: str, variant: Optional[str]) -> Dict[str, Any]:
    """A ``/scenario`` document from a scenario file (for bags recorded without one)."""
    from collab_joint_force.scenarios.harness import scenario_message
    from collab_joint_force.scenarios.library import load
    sc = load(name_or_path)
    return json.loads(scenario_message(sc, variant or sc.ours))


def main(argv: Optional[List[str]] = None,
         prog: str = 'python -m collab_joint_force.scenarios.score') -> int:
    """CLI (module docstring); exit 0, or 2 with a one-line reason on a bad bag."""
    ap = argparse.ArgumentParser(prog=prog, description='Score a recorded run (bag).')
    ap.add_argument('bag', help='bag directory or .mcap file')
    ap.add_argument('--json', action='store_true', help='print the metrics as JSON')
    ap.add_argument('--scenario', help='scenario name or file (default: the one in the bag)')
    ap.add_argument('--variant', help='variant of --scenario (default: ours)')
    ap.add_argument('--force-max', type=float, default=None, metavar='NM',
                    help='without a scenario: the limit of above_force_max_s (default: the '
                    "controller's force_max)")
    ap.add_argument('--side', type=int, choices=(1, -1), default=1,
                    help='without ground truth: F = max(0, -side tau_hat) (default 1)')
    a = ap.parse_args(argv)
    try:
        doc = scenario_doc(a.scenario, a.variant) if a.scenario else None
        res = score_bag(a.bag, doc, a.force_max, a.side)
    except (ScoreError, ValueError, OSError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    if a.json:
        res['metrics'] = {k: clean(v) for k, v in res['metrics'].items()}
        print(json.dumps(res, indent=1, sort_keys=True))
        return 0
    if 'not_computed' in res:
        print('no /scenario in the bag: scored as any recorded run, force from '
              f"{res['force_source']}, force_max {res['force_max']:g} Nm")
    else:
        print(f"{res['scenario']} / {res['variant']} ({res['role'] or 'variant'}), "
              f"force from {res['force_source']}")
    for k, v in res['metrics'].items():
        print(f'  {k:<18} {fmt(v)}')
    for k, why in res.get('not_computed', {}).items():
        print(f'  {k:<18} not computed: {why}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
