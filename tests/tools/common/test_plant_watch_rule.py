"""`tools.common.plant_watch.schedule_late`: the rule by which the plant's own sending was too
late for a run to be a measurement at its nominal timing."""

from __future__ import annotations

from tools.common.plant_watch import LATE_PERCENTILE, LATE_SHARE_OF_PERIOD, schedule_late
from vbus.wall import WallStats


def test_a_hosts_lone_stalls_do_not_make_a_late_schedule_a_late_tenth_does() -> None:
    """270 ticks of a 10 ms stop: 3 stalls of 9 ms (a busy host; the p99 is a stall) leave the
    schedule on time; 30 ticks 4 ms late (a flood delaying a tenth and more) make it late."""
    period_ns = 10_000_000
    for stalls, late_ns, judged_late in ((3, 9_000_000, False), (30, 4_000_000, True)):
        stats = WallStats(late_threshold_ns=2_000_000)
        for k in range(270):
            stats.record_tick(late_ns if k < stalls else 20_000)
        assert stats.lateness_percentile_ns(99) > LATE_SHARE_OF_PERIOD * period_ns
        p90_ns = stats.lateness_percentile_ns(LATE_PERCENTILE)
        assert schedule_late(p90_ns, period_ns) is judged_late, (stalls, p90_ns)
