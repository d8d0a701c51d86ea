"""The demo's figures: a colour per variant, no empty panel, parameter changes marked, the
force error drawn only while tracking a real contact."""

from __future__ import annotations

import numpy as np
import pytest

from collab_joint_force.scenarios import plots, spec
from collab_joint_force.scenarios.measures import Series

T = np.round(np.arange(1, 2001) * 0.002, 6)          # 4 s


def _scenario(controller: bool = True) -> spec.Scenario:
    doc = {'name': 'x', 'duration': 4.0, 'desired_force': 1.0, 'controller': controller,
           'environment': {'stiffness': 2000.0},
           'variants': {v: {} for v in ('ours', 'base', 'third', 'fourth')},
           'ours': 'ours', 'baseline': 'base', 'metrics': {'overshoot': {}},
           'changes': [{'time': 1.5, 'node': 'observer', 'set': {'Ka': 900.0}},
                       {'time': 3.0, 'node': 'sim_bridge', 'set': {'surface_stiffness': 0.0}}]}
    return spec.parse(doc, 'x.yaml', 'x')


def _series(offset: float = 0.0, onsets: tuple = (1.0, 3.2)) -> Series:
    """Free until 1 s, onset to 1.2 s, contact to 2.5 s (a false contact 2.0-2.2 s: tracking
    with no true force), release to 3 s, free after."""
    phase = np.select([T < 1.0, T < 1.2, T < 2.5, T < 3.0], [0.0, 1.0, 2.0, 3.0], 0.0)
    force = np.where((T >= 1.0) & (T < 2.5), 1.0 + offset, 0.0)
    force[(T >= 2.0) & (T < 2.2)] = 0.0
    tau = np.zeros_like(T)
    for t0 in onsets:
        tau[(T >= t0) & (T < t0 + 0.4)] = -2.0
    n = len(T)
    return Series(t=T, force=force, tau_true=tau, est=tau + 0.01, flag=tau < -0.5,
                  fd=np.full(n, 1.0), q=np.zeros(n), q_cmd=np.zeros(n), q_ref=np.zeros(n),
                  kv=np.full(n, 2000.0), k_est=np.full(n, 1800.0), phase=phase)


def test_every_variant_has_its_own_colour() -> None:
    sc = _scenario()
    colours = {v: plots._color(sc, v) for v in sc.variants}
    assert colours['ours'] == plots.OURS and colours['base'] == plots.BASE
    assert len(set(colours.values())) == 4, colours
    fig = plots.force_figure(sc, {v: _series(0.01 * i) for i, v in enumerate(sc.variants)})
    lines = [ln for ln in fig.axes[0].get_lines() if ln.get_label().startswith('contact force')]
    assert len({ln.get_color() for ln in lines}) == 4


def test_the_force_error_is_drawn_only_while_tracking_a_real_contact() -> None:
    sc = _scenario()
    s = _series()
    ef = plots.tracking_error(s)
    tracking = (T >= 1.0) & (T < 2.5) & ~((T >= 2.0) & (T < 2.2))
    assert np.all(np.isfinite(ef[tracking])) and np.all(np.isnan(ef[~tracking]))
    assert np.array_equal(plots.false_contact(s), (T >= 2.0) & (T < 2.2))
    fig = plots.force_figure(sc, {'ours': s})
    (line,) = [ln for ln in fig.axes[1].get_lines() if ln.get_label().startswith('ef')]
    y = np.asarray(line.get_ydata(), dtype=float)
    assert np.isnan(y[(T >= 2.5) & (T < 3.0)]).all(), 'ef drawn through the release'
    assert np.isnan(y[(T >= 2.0) & (T < 2.2)]).all(), 'ef drawn through a false contact'
    labels = [c.get_label() for c in fig.axes[1].collections]
    assert any(lb.startswith('false contact') for lb in labels)


@pytest.mark.parametrize('controller', [True, False], ids=['force', 'observer'])
def test_parameter_changes_are_marked_on_every_panel(controller: bool) -> None:
    sc = _scenario(controller)
    runs = {'ours': _series(), 'base': _series(0.02)}
    fig = plots.force_figure(sc, runs) if controller else plots.observer_figure(sc, runs, 0.3)
    panels = fig.axes if controller else [fig.axes[0]] + fig.axes[-2:]
    for a in panels:
        xs = sorted(ln.get_xdata()[0] for ln in a.get_lines() if ln.get_color() == plots.MARK
                    and ln.get_xdata()[0] == ln.get_xdata()[-1])
        assert xs == [1.5, 3.0], xs
    texts = [t.get_text() for t in fig.axes[0].texts]
    assert 'observer: Ka=900' in texts and 'sim_bridge: surface_stiffness=0' in texts


@pytest.mark.parametrize('onsets', [(), (1.0,), (1.0, 3.2)], ids=['none', 'one', 'two'])
def test_observer_layout_has_no_empty_panel(onsets: tuple) -> None:
    sc = _scenario(controller=False)
    fig = plots.observer_figure(sc, {'ours': _series(onsets=onsets)}, 0.3)
    assert all(a.get_visible() for a in fig.axes)
    assert len(fig.axes) == 3 + len(onsets)
    boxes = sorted((a.get_position() for a in fig.axes), key=lambda b: -b.y1)
    rows = []
    for b in boxes:                                   # rows of panels, top to bottom
        if not rows or abs(rows[-1].y1 - b.y1) > 1e-6:
            rows.append(b)
    gaps = [upper.y0 - lower.y1 for upper, lower in zip(rows, rows[1:])]
    assert max(gaps) < 0.12, gaps
