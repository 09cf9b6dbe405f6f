"""Position fixes far off are refused by the filter's innovation gate; fixes that stay off abort
the dive on their real cause, an unhealthy navigation filter (SIL plant, faults injected).

`offset:position=V` adds V to both north and east, so a fix is V * sqrt(2) off.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from firmware_iface.messages import ActuatorCommand
from tests.episode.harness import dive

CRUISE = ActuatorCommand(2000.0, 0.0, 0.0)


def _filtered_surge_error(d) -> float:  # type: ignore[no-untyped-def]
    """Largest |filtered u - true u| over the dive, m/s."""
    nav = np.array(d.result.trajectory)  # t, x..r
    true_u = np.interp(nav[:, 0], d.truth[:, 0], d.truth[:, 7])
    return float(np.max(np.abs(nav[:, 7] - true_u)))


def test_one_fix_2000_m_off_is_refused_and_the_dive_goes_on(tmp_path: Path) -> None:
    d = dive(tmp_path, command=CRUISE, faults=("offset:position=1414@10-10.05",), duration_s=20.0, noise=0.001)
    assert d.result.outcome.value == "timed_out", d.result.reason
    assert _filtered_surge_error(d) < 0.5
    rejected = [e for e in d.log.events if e.name == "navigation.rejected"]
    assert len(rejected) == 1 and rejected[0].values["group"] == "position"
    assert d.log.results["navigation_rejections"] == 1


def test_two_fixes_200_m_off_leave_the_surge_estimate_alone(tmp_path: Path) -> None:
    d = dive(tmp_path, command=CRUISE, faults=("offset:position=141@10-10.15",), duration_s=20.0, noise=0.001)
    assert d.result.outcome.value == "timed_out", d.result.reason
    assert _filtered_surge_error(d) < 0.5
    assert [e.values["group"] for e in d.log.events if e.name == "navigation.rejected"] == ["position"] * 2


def test_fixes_that_stay_off_abort_on_navigation_not_on_a_phantom_attitude(tmp_path: Path) -> None:
    d = dive(tmp_path, command=CRUISE, faults=("offset:position=141@10",), duration_s=20.0, noise=0.001)
    assert d.result.outcome.value == "aborted"
    assert d.result.abort is not None and d.result.abort.limit == "navigation.unhealthy"
    assert "position" in d.result.reason
    assert 10.0 <= d.result.abort.t_s < 11.0
    assert "envelope.navigation.unhealthy" in d.event_names() and "safe.commanded" in d.event_names()
