"""Attribution of missed realtime deadlines to the process that was late (pure, no ROS)."""

from __future__ import annotations

import math

from tv_bringup.deadlines import attribute, longest_run


def _run(slow: dict[int, tuple[str, float]], n: int = 20, period: float = 0.01):
    """A synthetic run: every stretch 0.3 ms, except ``slow[k] = (stretch, seconds)``."""
    sim = {"step": [], "published": [], "deadline": [], "woke": [], "command": []}
    ctrl = {"step": [], "received": [], "published": []}
    for k in range(n):
        tick = k * period
        d = dict.fromkeys(("publish", "to_controller", "compute", "to_sim"), 3e-4)
        if k in slow:
            d[slow[k][0]] = slow[k][1]
        pub = tick + d["publish"]
        recv = pub + d["to_controller"]
        sent = recv + d["compute"]
        cmd = sent + d["to_sim"]
        deadline = tick + period
        sim["step"].append(k)
        sim["published"].append(pub)
        sim["deadline"].append(deadline)
        sim["woke"].append(deadline + 1e-5)
        sim["command"].append(cmd if cmd <= deadline else math.nan)
        ctrl["step"].append(k)
        ctrl["received"].append(recv)
        ctrl["published"].append(sent)
    return sim, ctrl


def test_each_missed_step_goes_to_the_late_process() -> None:
    sim, ctrl = _run({3: ("compute", 0.02), 6: ("publish", 0.011), 7: ("to_controller", 0.03),
                      8: ("to_sim", 0.015)})
    out = attribute(sim, ctrl, 0.01)
    assert out["missed"] == 4
    assert out["by_stretch"] == {"compute": 1, "publish": 1, "to_controller": 1, "to_sim": 1}
    assert out["by_process"] == {"controller": 2, "sim": 2}
    assert out["longest_run"] == 3  # steps 6, 7, 8
    assert out["worst"][0][:2] == (7, "to_controller")
    assert abs(out["median_ms"]["compute"] - 0.3) < 1e-9


def test_a_state_the_controller_never_received() -> None:
    sim, ctrl = _run({})
    sim["command"][5] = math.nan
    for column in ctrl.values():
        del column[5]
    out = attribute(sim, ctrl, 0.01)
    assert out["missed"] == 1 and out["by_process"] == {"controller": 1}


def test_without_the_controller_log_only_the_sim_side_counts() -> None:
    sim, _ = _run({4: ("publish", 0.012)})
    out = attribute(sim, None, 0.01)
    assert out["missed"] == 1 and out["by_stretch"] == {"publish": 1}


def test_longest_run() -> None:
    assert longest_run([]) == 0
    assert longest_run([5]) == 1
    assert longest_run([1, 2, 3, 7, 8, 10]) == 3
