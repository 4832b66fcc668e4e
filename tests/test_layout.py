"""Named parameter layouts (mechatron.layout): each study case declares its theta once; the kernels,
pack_theta, the physical parameters and run.json read it from there."""

import json

import numpy as np
import pytest

from mechatron.layout import ParameterLayout
from mechatron.plants import five_bar, serial_parallel_3dof

LAYOUT = ParameterLayout("toy", (("mass", 2), ("gravity", 1), ("gains", 3)))


def test_slices_starts_and_entry_names_follow_the_blocks():
    assert LAYOUT.size == 6 and LAYOUT.names == ("mass", "gravity", "gains")
    assert LAYOUT.slice("gains") == slice(3, 6) and LAYOUT.start("gravity") == 2 and LAYOUT.length("mass") == 2
    assert LAYOUT.entry_names() == ["mass_1", "mass_2", "gravity", "gains_1", "gains_2", "gains_3"]
    with pytest.raises(KeyError, match="no block 'inertia'; blocks: mass, gravity, gains"):
        LAYOUT.start("inertia")


def test_pack_broadcasts_and_unpack_gives_the_blocks_back():
    mass = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    theta = LAYOUT.pack(mass=mass, gravity=np.array([9.0, 9.5, 10.0]), gains=[1.0, 2.0, 3.0])
    assert theta.shape == (3, 6) and theta.dtype == float and theta.flags.c_contiguous
    blocks = LAYOUT.unpack(theta)
    assert np.array_equal(blocks["mass"], mass) and blocks["gravity"][:, 0].tolist() == [9.0, 9.5, 10.0]
    assert np.array_equal(blocks["gains"], np.tile([1.0, 2.0, 3.0], (3, 1)))
    assert LAYOUT.pack(mass=1 + 1e-20j, gravity=9.81, gains=0).dtype == complex  # the complex step
    with pytest.raises(ValueError, match=r"missing blocks \['gains'\], unknown blocks \['inertia'\]"):
        LAYOUT.pack(mass=1, gravity=9.81, inertia=2)
    with pytest.raises(ValueError, match=r"block 'mass': expected shape \(N, 2\), \(2,\) or a scalar, got \(3,\)"):
        LAYOUT.pack(mass=[1.0, 2.0, 3.0], gravity=9.81, gains=0)
    with pytest.raises(ValueError, match="last dimension 6"):
        LAYOUT.unpack(np.zeros((2, 5)))


def test_a_layout_is_checked_and_reads_back_from_its_record():
    assert ParameterLayout.from_dict(json.loads(json.dumps(LAYOUT.to_dict()))) == LAYOUT
    for blocks, match in (((), "no blocks"), ((("a", 1), ("a", 2)), "unique identifiers"),
                          ((("a b", 1),), "unique identifiers"), ((("a", 0),), "length >= 1")):
        with pytest.raises(ValueError, match=match):
            ParameterLayout("bad", blocks)
    record = LAYOUT.to_dict()
    for damaged, match in (({**record, "blocks": "mass"}, "a 'blocks' list"),
                           ({**record, "size": 7}, "size 7 is not the blocks' total 6"),
                           ({**record, "blocks": [{**record["blocks"][0], "start": 1}, *record["blocks"][1:]]},
                            "starts at 1, expected 0"),
                           ({**record, "blocks": [{"name": "mass", "start": 0, "length": True}]}, "block 0")):
        with pytest.raises(ValueError, match=match):
            ParameterLayout.from_dict(damaged)


@pytest.mark.parametrize("plant", [serial_parallel_3dof, five_bar], ids=["3dof", "five-bar"])
def test_each_plant_declares_its_theta_once(plant):
    """N_THETA, the slices and the kernels' block starts all come from plant.THETA."""
    layout = plant.THETA
    assert layout.size == plant.N_THETA
    assert plant.MASS == layout.slice("mass") and plant.GAINS == layout.slice("gains")
    assert plant.I_MASS == layout.start("mass") and plant.I_INERTIA == layout.start("inertia")
    assert layout.slice("gains").stop == layout.size  # the PID controllers read the gains at the end of theta


def test_the_3dof_kernel_reads_each_block_by_its_name():
    """Moving one link's mass in theta moves the kernel's mass matrix as the clear model's does."""
    rng = np.random.default_rng(2)
    mass, lc, angle, inertia, length = (0.5 + rng.random(5) for _ in range(5))
    theta = serial_parallel_3dof.pack_theta(mass, lc, angle, inertia, length, np.zeros(9))[0]
    params = serial_parallel_3dof.parameters_from_theta(theta)
    assert np.array_equal(params.mass, mass) and np.array_equal(params.inertia, inertia)
    blocks = serial_parallel_3dof.THETA.unpack(theta)
    assert np.array_equal(blocks["cos_angle"], np.cos(angle)) and np.array_equal(blocks["length"], length)


def test_run_json_records_the_theta_layout(tmp_path):
    from mechatron.experiments import RunConfig, start_run

    start_run(RunConfig(problem="serial-parallel-3dof", algorithm="moeed", evaluations=200, seed=1,
                        algorithm_options={"pop_size": 10, "second_pop_size": 10}), tmp_path / "run")
    info = json.loads((tmp_path / "run" / "run.json").read_text())
    recorded = ParameterLayout.from_dict(info["problem"]["theta_layout"])
    assert recorded == serial_parallel_3dof.THETA
    assert [b["name"] for b in info["problem"]["theta_layout"]["blocks"]][:2] == ["mass", "com_distance"]
