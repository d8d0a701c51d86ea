"""Closed loop in separate processes over udp_multicast: drive_sim + drive_bridge + observer +
impedance_controller on still_medium_0.8 at a 2 ms SYNC for 10 s, against sim_bridge doing the
same (about 30 s with both runs here)."""

from __future__ import annotations


def test_closed_loop_over_can_matches_sim_bridge(tmp_path: object) -> None:
    from collab_joint_force.bench.loop.can import run_loop
    drive = run_loop('drive', 10.0, work=tmp_path / 'drive')
    sim = run_loop('sim', 10.0, work=tmp_path / 'sim')
    assert all(code == 0 for code in drive['exit_codes'].values()), drive
    # 500 Hz nominal; what this process receives over DDS on a loaded 2-core machine was
    # 320-500 Hz here: the bound says the loop ran, the force error says how well
    assert drive['joint_states_hz'] > 150.0, drive
    assert drive['max_force'] > 0.5, drive                   # it did make contact and push
    assert drive['ss_mean_abs_ef'] <= 2.0 * max(sim['ss_mean_abs_ef'], 0.005), (drive, sim)
    # one SYNC, one RPDO and two TPDOs per cycle, plus the heartbeat every 50 ms; a drive
    # process starved on a loaded machine misses TPDOs, which the master counts (a loaded
    # fresh-clone run: 153 Hz of joint states, 3.889 frames a cycle): up to two frames fewer
    # per missed cycle, never more frames than the protocol's
    missed = drive.get('missed_cycles_in_run', 0) / max(drive.get('syncs_in_run', 1), 1)
    assert 3.9 - 2.0 * missed < drive['frames_per_cycle'] < 4.2, drive
