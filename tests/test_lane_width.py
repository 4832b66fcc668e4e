"""The lane count per instruction set (mechatron.lane_width) and the default 3-DOF loop's use of it."""

import numba
import pytest

from mechatron import lane_width
from mechatron.lane_width import LaneChoice, lane_choice, lanes_for, target_features, vector_isa
from mechatron.problems.serial_parallel_3dof import CLOSED_LOOP, LANE_CHOICE, LANES
from mechatron.simulation import MAX_LANES

ZNVER2 = "+64bit,+avx,+avx2,+fma,-avx512f,-avx512vl,+sse2,+sse4.2"  # this project's AVX2-only host, abridged


@pytest.mark.parametrize("features, isa, width, lanes", [
    (ZNVER2, "avx2", 4, 16),
    ("+avx,-avx2,+sse4.2", "avx", 4, 16),
    ("+avx2,+avx512f,+avx512dq,+fma", "avx512", 8, 32),
    ("+sse2,+sse4.2,-avx,-avx2,-avx512f", "sse2", 2, 8),
    ("", "sse2", 2, 8),  # numba's "generic" target: no features named
])
def test_lanes_per_instruction_set(features, isa, width, lanes):
    assert vector_isa(features) == (isa, width)
    assert lanes_for(features) == lanes
    assert lanes % width == 0 and 1 <= lanes <= MAX_LANES
    assert lanes_for(features, registers=1) == width
    assert lanes_for("+avx512f", registers=100) == MAX_LANES


def test_registers_are_checked():
    with pytest.raises(ValueError, match="registers must be an integer >= 1, got 0"):
        lanes_for(ZNVER2, registers=0)


def test_the_choice_follows_numbas_target(monkeypatch):
    """NUMBA_CPU_FEATURES (numba.core.config.CPU_FEATURES) decides, as it does numba's code; else the host's."""
    monkeypatch.setattr(numba.core.config, "CPU_FEATURES", "+avx2,+avx512f")
    monkeypatch.setattr(numba.core.config, "CPU_NAME", "skylake-avx512")
    assert lane_choice() == LaneChoice("avx512", 8, 32, "skylake-avx512")
    monkeypatch.setattr(numba.core.config, "CPU_FEATURES", "")
    monkeypatch.setattr(numba.core.config, "CPU_NAME", "generic")
    assert lane_choice() == LaneChoice("sse2", 2, 8, "generic")
    monkeypatch.setattr(numba.core.config, "CPU_FEATURES", None)
    monkeypatch.setattr(numba.core.config, "CPU_NAME", None)
    cpu, features = target_features()
    assert features == numba.core.codegen.get_host_cpu_features() and cpu
    assert lane_choice().lanes == lanes_for(features)


def test_the_default_loop_takes_the_hosts_choice():
    assert LANE_CHOICE == lane_width.lane_choice() and CLOSED_LOOP.lanes == LANES == LANE_CHOICE.lanes
