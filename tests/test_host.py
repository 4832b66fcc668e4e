"""Every record says on which CPU it was made (docs/reproducibility.md)."""

import json

from mechatron.experiments.host import host_info, host_line
from mechatron.experiments.runner import RunConfig, start_run


def test_run_json_records_the_host(tmp_path):
    config = RunConfig(problem="pymoo:zdt1", algorithm="moeed", evaluations=300, seed=1, checkpoint_seconds=None)
    start_run(config, tmp_path / "run")
    host = json.loads((tmp_path / "run" / "run.json").read_text())["versions"]["host"]
    assert set(host) == {"cpu", "isa", "llvm_cpu", "cores", "platform"}
    assert host == json.loads(json.dumps(host_info()))
    assert isinstance(host["isa"], list) and host["cores"] >= 1 and host["cpu"]


def test_host_line_names_the_instruction_sets_or_says_it_was_not_recorded():
    info = {"cpu": "AMD EPYC", "isa": ["avx2", "fma", "sse4_2"], "llvm_cpu": "znver2", "cores": 2, "platform": "Linux"}
    line = host_line(info)
    assert line.startswith("Host: AMD EPYC (znver2;") and "avx2" in line and "no AVX-512" in line
    assert "no AVX-512" not in host_line({**info, "isa": ["avx512f", "avx2", "fma", "sse4_2"]})
    assert "not recorded" in host_line(None)
