"""margin_undercut events (lightcrew/run/margin_watch.py): one per episode below the margin."""

from __future__ import annotations

import math

import numpy as np

from lightcrew.run.margin_watch import MarginWatch


def test_one_event_per_episode_below_the_margin_and_none_for_landing_uavs() -> None:
    watch = MarginWatch(("leader", "key"), scene_margin_m=0.1, team_margin_m=0.1)
    ticks = [  # (leader, key) scene clearance, closest pair, m
        ((0.5, 0.5), 0.5),
        ((0.08, 0.5), 0.5),  # leader dips: one event
        ((0.05, 0.5), 0.5),  # still the same episode
        ((0.2, 0.5), 0.09),  # leader back; the pair dips
        ((0.07, 0.5), 0.3),  # leader dips again: a second episode
    ]
    for i, (clearance, pair) in enumerate(ticks):
        watch.update(i / 10, np.array(clearance), pair)
    assert [(e.t_s, e.uav) for e in watch.events] == [(0.1, "leader"), (0.3, None), (0.4, "leader")]
    assert "0.0800 m from the scene (< 0.1 m" in watch.events[0].detail
    assert "between two UAVs" in watch.events[1].detail
    watch.update(0.5, np.array([0.3, 0.0]), 0.5, landing={"key"})  # the key touches down
    watch.update(0.6, np.array([0.3, math.nan]), 0.5)  # nothing measured: no verdict
    assert len(watch.events) == 3
