"""``bag info|recover|reprocess <bag>``: the ``ros2 bag info|reindex`` of this package.

(The ``bag`` console script, :mod:`collab_joint_force.bag_command`, adds ``bag score``.)

* ``info <bag>``: files, size, storage, distro, duration, start/end, per-topic counts, types,
  QoS summary and whether each file is complete and indexed (``docs/bags.md``). Counts and
  times are what the files hold; a ``Warning:`` line per field where metadata.yaml disagrees
  (:mod:`.consistency`), then a hint to run ``recover``, which rewrites it from the files.
* ``recover <bag> [--no-backup]``: after a SIGKILL or power cut, rebuild every file that lacks
  its summary from what is on disk and regenerate metadata.yaml, like
  ``ros2 bag reindex`` / ``mcap recover``; originals are kept as ``*.mcap.orig``.
* ``reprocess <bag> <out_dir> [--stages observer [controller]] [-p [STAGE.]NAME:=VALUE ...]
  [--params-file F] [--namespace NS] [--no-copy] [--json]``: the offline path
  (:mod:`.reprocess`): the observer (``external_torque``, ``contact``, ``collision``) and / or
  the impedance controller (``position_command``, ``impedance_controller/status``) with the
  given parameters over the bag's joint_states and expected_torque (and desired_force,
  reference_position; ``--stages controller`` alone uses the recorded external_torque,
  contact and collision), written to a new bag. ``-p Ka:=3000``
  sets a parameter on every stage that has it, ``-p observer.Ka:=3000`` /
  ``-p impedance_controller.M:=1.5`` on one; ``--params-file`` reads a ROS params file's
  ``observer:`` and ``impedance_controller:`` sections (and ``/**`` for both; names a node
  does not declare are ignored there, as ROS does), ``-p`` wins.

Exit code 0 on success, 2 on bad input with one line naming the file and the reason. Arguments
after ``--ros-args`` are accepted and ignored (this tool starts no node).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import sys
from typing import Any, Callable, Dict, List, Mapping, Optional, Tuple

from collab_joint_force.bag.mcap_io import McapError
from collab_joint_force.bag.metadata import INT64_MAX, MetadataError
from collab_joint_force.bag.recover import recover
from collab_joint_force.bag.storage import Bag, BagError


def _size(n: float) -> str:
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if n < 1024 or unit == 'GiB':
            return f'{n:.1f} {unit}' if unit != 'B' else f'{int(n)} B'
        n /= 1024.0
    return f'{n} B'


def _when(ns: int) -> str:
    if ns >= INT64_MAX:
        return '-'
    t = datetime.datetime.fromtimestamp(ns / 1e9)
    return (f'{t.strftime("%b %d %Y %H:%M:%S")}.{(ns // 1_000_000) % 1000:03d} '
            f'({ns // 1_000_000_000}.{ns % 1_000_000_000:09d})')


def info_text(path: str) -> str:
    """The text ``bag info`` prints for ``path``."""
    bag = Bag(path)
    md = bag.metadata
    lines = [f'Files:             {", ".join(os.path.basename(f) for f in bag.files)}',
             f'Bag size:          {_size(sum(os.path.getsize(f) for f in bag.files))}',
             f'Storage id:        {md.storage_identifier or "mcap"}',
             f'ROS Distro:        {md.ros_distro or "-"}',
             f'Metadata version:  {md.version}',
             f'Duration:          {md.duration // 10 ** 9}.{md.duration % 10 ** 9:09d}s',
             f'Start:             {_when(md.starting_time)}',
             f'End:               '
             f'{_when(md.starting_time + md.duration if md.message_count else INT64_MAX)}',
             f'Messages:          {md.message_count}']
    width = max([len(t.name) for t in md.topics] + [1])
    for i, t in enumerate(sorted(md.topics, key=lambda t: t.name)):
        rel = {q['reliability'] for q in t.offered_qos_profiles} or {'-'}
        head = 'Topic information: ' if i == 0 else '                   '
        lines.append(f'{head}Topic: {t.name:<{width}} | Type: {t.type} | Count: '
                     f'{t.message_count} | Serialization Format: {t.serialization_format} | '
                     f'QoS: {len(t.offered_qos_profiles)} offer(s) {"/".join(sorted(rel))}')
    for f, s in zip(bag.files, bag.summaries):
        state = ('complete, indexed' if s.complete and s.indexed else
                 'complete, no message index (file order)' if s.complete else
                 'NO SUMMARY (truncated?): run `bag recover`')
        lines.append(f'File {os.path.basename(f)}: {state}')
    lines += [f'Warning:           {m}' for m in bag.mismatches]
    if bag.mismatches:
        lines.append(f'Warning:           metadata.yaml disagrees with the files (the files are '
                     f'used): `bag recover {path}` rewrites it from them')
    return '\n'.join(lines)


def _value(text: str) -> Any:
    import yaml
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def _params(pairs: List[str], params_file: Optional[str], stages: List[str]) -> Dict[str, Any]:
    out: Dict[str, Any] = {}
    if params_file:
        import yaml
        from .reprocess import STAGES
        try:
            with open(params_file, encoding='utf-8') as f:
                doc = yaml.safe_load(f) or {}
            known = {p.name for s in stages if s in STAGES for p in STAGES[s].schema()}
            common = (doc.get('/**') or {}).get('ros__parameters') or {}
            out.update({k: v for k, v in common.items() if k in known})
            for name, cls in STAGES.items():   # names a node does not declare: ignored, as ROS
                section = (doc.get(cls.node) or {}).get('ros__parameters') or {}
                mine = {p.name for p in cls.schema()}
                out.update({f'{name}.{k}': v for k, v in section.items() if k in mine})
        except (OSError, ValueError, AttributeError, yaml.YAMLError) as exc:
            raise ValueError(f'{params_file}: cannot read parameters ({exc})') from None
    for pair in pairs:
        name, sep, value = pair.partition(':=')
        if not sep:
            name, sep, value = pair.partition('=')
        if not sep or not name:
            raise ValueError(f'parameter {pair!r} is not NAME:=VALUE')
        out[name.strip()] = _value(value)
    return out


#: a subcommand added by the caller: (help line, ``main(args) -> exit code``)
Command = Tuple[str, Callable[[List[str]], int]]


def _parser(more: Mapping[str, Command]) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='bag', description=__doc__.split('\n')[0])
    sub = p.add_subparsers(dest='command', required=True)
    info = sub.add_parser('info', help='describe a bag')
    info.add_argument('bag')
    rec = sub.add_parser('recover', help='rebuild summaries and metadata.yaml after a crash')
    rec.add_argument('bag')
    rec.add_argument('--no-backup', action='store_true', help='do not keep *.mcap.orig')
    rep = sub.add_parser('reprocess', help='run the observer and / or the controller offline '
                         'over a bag')
    rep.add_argument('bag')
    rep.add_argument('out_dir', help='new bag directory to write')
    rep.add_argument('-p', '--param', action='append', default=[],
                     metavar='[STAGE.]NAME:=VALUE',
                     help='parameter of every stage that has NAME, or of STAGE only '
                     '(observer., impedance_controller.); repeatable')
    rep.add_argument('--params-file', help='ROS params YAML: observer: and '
                     'impedance_controller: sections (/** for both)')
    rep.add_argument('--stages', nargs='+', default=['observer'],
                     help='stages in order: observer, controller (default: observer)')
    rep.add_argument('--namespace', default='', help='namespace the live nodes ran in')
    rep.add_argument('--no-copy', action='store_true', help='do not copy the input topics')
    rep.add_argument('--json', action='store_true', help='print the report as JSON')
    for name, (text, _) in more.items():
        sub.add_parser(name, help=text, add_help=False)
    return p


def main(argv: Optional[List[str]] = None, more: Optional[Mapping[str, Command]] = None) -> int:
    """Entry point; returns the exit code. ``more``: subcommands of layers above this one
    (the ``bag`` console script adds ``score``: :mod:`collab_joint_force.bag_command`), each
    given the arguments after its name."""
    args = list(sys.argv[1:] if argv is None else argv)
    more = more or {}
    if '--ros-args' in args:
        args = args[:args.index('--ros-args')]
    if args[:1] and args[0] in more:
        return more[args[0]][1](args[1:])
    ns = _parser(more).parse_args(args)
    try:
        if ns.command == 'info':
            print(info_text(ns.bag))
        elif ns.command == 'recover':
            for line in recover(ns.bag, backup=not ns.no_backup):
                print(line)
        else:
            from .reprocess import reprocess
            if os.path.exists(ns.out_dir):
                raise BagError(f'{ns.out_dir}: already exists, not overwriting it')
            params = _params(ns.param, ns.params_file, ns.stages)
            bag = Bag(ns.bag)
            for m in bag.file_warnings() + [str(m) for m in bag.mismatches]:
                print(f'warning: {m}', file=sys.stderr)
            report = reprocess(ns.bag, ns.out_dir, params, ns.stages,
                               copy_inputs=not ns.no_copy, namespace=ns.namespace)
            summary = {'out_dir': report.out_dir, 'inputs': report.inputs,
                       'outputs': report.outputs, 'bag_duration_s': report.bag_duration,
                       'wall_time_s': report.wall_time, 'speed_x_realtime': report.speed,
                       'stages': report.stages}
            if ns.json:
                print(json.dumps(summary))
            else:
                print(f'{report.out_dir}: {report.inputs} inputs -> {report.outputs} in '
                      f'{report.wall_time:.3f} s ({report.speed:.1f}x real time)')
    except (BagError, McapError, MetadataError, ValueError, FileExistsError) as exc:
        print(f'error: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}',
              file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
