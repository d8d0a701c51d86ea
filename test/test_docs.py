"""The repository's docs stand alone: no reference to a document outside it, and every
``docs/bags.md`` section a docstring names exists."""

from __future__ import annotations

import pathlib
import re

REPO = pathlib.Path(__file__).resolve().parents[1]
#: how the removed references to an outside document were spelled
OUTSIDE = re.compile(r'conventions doc|pitfall \d|§\s*\d|shared/docs', re.IGNORECASE)
SECTION = re.compile(r'``docs/bags\.md``,\s+"([^"]+)"')


def _sources() -> list:
    files = sorted((REPO / 'collab_joint_force').rglob('*.py')) + sorted(
        (REPO / 'test').glob('*.py')) + sorted((REPO / 'docs').glob('*.md')) + [
        REPO / 'README.md']
    return [f for f in files if f.name != 'test_docs.py']


def test_nothing_cites_a_document_outside_the_repository() -> None:
    hits = [f'{f.relative_to(REPO)}:{n}: {line.strip()}' for f in _sources()
            for n, line in enumerate(f.read_text(encoding='utf-8').splitlines(), 1)
            if OUTSIDE.search(line)]
    assert not hits, '\n'.join(hits)


def test_named_sections_of_the_bag_doc_exist() -> None:
    headings = [line.lstrip('#').strip() for line in
                (REPO / 'docs' / 'bags.md').read_text(encoding='utf-8').splitlines()
                if line.startswith('#')]
    named = {m.group(1).replace('\n', ' ') for f in _sources()
             for m in SECTION.finditer(re.sub(r'\s*\n\s*', ' ', f.read_text(encoding='utf-8')))}
    assert len(named) >= 5
    missing = sorted(n for n in named if not any(h.startswith(n) for h in headings))
    assert not missing, missing


def _bench_defaults(monkeypatch: object, *argv: str) -> object:
    """The options ``python -m collab_joint_force.bench`` would run with (nothing runs)."""
    import argparse
    from collab_joint_force.bench import __main__ as bench

    class Parsed(Exception):
        pass

    def grab(self: argparse.ArgumentParser, args: object = None, namespace: object = None):
        raise Parsed(self.parse_known_args(list(argv))[0])
    monkeypatch.setattr(argparse.ArgumentParser, 'parse_args', grab)
    try:
        bench.main(list(argv))
    except Parsed as got:
        return got.args[0]
    raise AssertionError('bench.main did not parse its arguments')


def test_readme_bench_windows_are_what_make_bench_runs(monkeypatch: object) -> None:
    """The README's bench figures say how they were taken ('the median of 3 consecutive 10 s
    windows'): that must be what `make bench` (no ARGS) runs."""
    text = re.sub(r'\s+', ' ', (REPO / 'README.md').read_text(encoding='utf-8'))
    said = re.findall(r'median of (\d+) consecutive (\d+(?:\.\d+)?) s windows', text)
    assert said, 'the README no longer says how the bench figures were taken'
    ns = _bench_defaults(monkeypatch)
    assert {(int(n), float(s)) for n, s in said} == {(ns.windows, ns.seconds)}, said
    make = (REPO / 'Makefile').read_text(encoding='utf-8')
    assert '$(PY) -m collab_joint_force.bench $(ARGS)' in make
