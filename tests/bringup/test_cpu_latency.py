"""tv_common.realtime.CpuLatency (``tv launch --cpu-latency``): the PM QoS limit is held in the
block, released after, and bad values or devices give clear errors."""

import os

import pytest

from tv_bringup.cli import main as tv_main
from tv_common.realtime import CPU_LATENCY_DEVICE, CpuLatency, current_cpu_latency


@pytest.mark.skipif(not os.access(CPU_LATENCY_DEVICE, os.W_OK),
                    reason=f"{CPU_LATENCY_DEVICE} is not writable here (needs root)")
def test_limit_is_held_in_the_block_and_released_after():
    before = current_cpu_latency()
    with CpuLatency(0):
        assert current_cpu_latency() == 0
        with CpuLatency(5000):  # the tightest request wins while both are held
            assert current_cpu_latency() == 0
    assert current_cpu_latency() == before


def test_bad_values_and_devices(tmp_path, capsys):
    with pytest.raises(ValueError, match="must be in"):
        CpuLatency(-1)
    missing = tmp_path / "no_such_device"
    with pytest.raises(OSError, match="cannot hold .*no_such_device"):
        with CpuLatency(0, device=str(missing)):
            pass
    assert tv_main(["launch", "--cpu-latency", "-5", "--log-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--cpu-latency" in err[0] and "must be in" in err[0]
