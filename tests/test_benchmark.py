"""The benchmark script runs and reports what its docstring says.

Not a timed test: the numbers of a --smoke run mean nothing. That the fast path it times keeps the bits is
tests/test_mlp_fast_path.py.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dove_ref import blocks
from dove_ref.config import Config
from dove_ref.workers import THREAD_VARS
from tests.builders import EXAMPLES, load_example

TIMING_KEYS = {"size", "median_s", "min_s", "max_s", "spread", "times_s"}


def load_benchmark():
    return load_example("benchmark")


def load_work():
    """benchmark_work: the sizes, inputs and counts of what the benchmark times."""
    return load_example("benchmark_work")


def check_timing(obj: dict, named: bool = True) -> None:
    keys = TIMING_KEYS if named else TIMING_KEYS - {"size"}
    assert keys <= set(obj), sorted(keys - set(obj))
    assert obj["min_s"] <= obj["median_s"] <= obj["max_s"] and obj["min_s"] > 0
    assert len(obj["times_s"]) >= 1


def run_smoke(tmp_path: Path, *flags: str) -> dict:
    bench = load_benchmark()
    out = tmp_path / "bench.json"
    returned = bench.main(bench.parse_args(["--smoke", "--repeats", "2", "--warmup", "0", "--json", str(out), *flags]))
    data = json.loads(out.read_text())
    assert data["step"] and data["step"][0]["size"] == returned["step"][0]["size"]
    return data


def test_smoke_run_writes_the_documented_json(tmp_path, capsys):
    data = run_smoke(tmp_path, "--no-torch")
    assert set(data) == {"machine", "peak", "ufuncs", "step", "model", "env", "concurrent"}
    assert data["concurrent"] == []  # not a default part
    assert data["ufuncs"]["torch"] is None and data["ufuncs"]["numpy"]["tanh_ns"] > 0
    assert data["ufuncs"]["numpy"]["exp_ns"] > 0
    assert {"numpy", "cores", "cpu"} <= set(data["machine"])
    check_timing(data["peak"])
    assert data["peak"]["gflops"] > 0
    (step,) = data["step"]
    check_timing(step)
    step_keys = {"n", "m", "H", "M", "B", "T", "flops", "gflops", "frac_peak", "torch", "ratio_numpy_torch", "check",
                 "tanh_elements", "exp_elements"}
    assert step_keys <= set(step)
    assert step["torch"] is None and step["ratio_numpy_torch"] is None and step["flops"] > 0
    assert np.isfinite(step["check"]["J_numpy"]) and np.isfinite(step["check"]["value_loss_numpy"])
    for obj in data["model"]:
        check_timing(obj)
        assert obj["steps"] >= 1 and obj["flops"] > 0
    assert [obj["size"] for obj in data["env"]] == [
        "dove_envs/SparsePendulum-v0", "dove_envs/SparseMountainCar-v0", "dove_envs/Hopper-v0"
    ]
    for obj in data["env"]:
        check_timing(obj)
        assert obj["steps_per_s"] > 0
    printed = capsys.readouterr().out
    assert "| size |" in printed and "numpy/torch" in printed and "tanh and exp in one step" in printed


def test_help_describes_every_flag(capsys):
    bench = load_benchmark()
    with pytest.raises(SystemExit):
        bench.parse_args(["--help"])
    printed = " ".join(capsys.readouterr().out.split())  # argparse wraps the help lines
    for flag in ("--sizes", "--repeats", "--rounds", "--warmup", "--json", "--no-torch", "--threads",
                 "--elementwise-threads", "--parts", "--keep-memory", "--no-keep-memory", "--smoke"):
        assert flag in printed
    assert f"OPENBLAS_THREAD_TIMEOUT={bench.THREAD_TIMEOUT}" in printed and "numbers mean nothing" in printed


@pytest.mark.parametrize(("flag", "value", "minimum"), [
    ("--threads", "-1", 1), ("--threads", "0", 1), ("--threads", "two", 1), ("--repeats", "0", 1),
    ("--rounds", "0", 1), ("--elementwise-threads", "0", 1), ("--warmup", "-1", 0), ("--warmup", "1.5", 0),
    ("--repeats", "1_0", 1), ("--repeats", "\u0663", 1),  # int() reads both (10 and Arabic-Indic 3)
])
def test_a_count_out_of_range_is_an_argparse_error_naming_the_flag(flag, value, minimum, capsys):
    """--threads -1 used to reach torch.set_num_threads(-1) after NumPy's timings, and --threads 0 gave NumPy
    OPENBLAS_NUM_THREADS=0 but torch the BLAS default; none of the counts gives 0 a meaning."""
    bench = load_benchmark()
    with pytest.raises(SystemExit) as exit_:
        bench.parse_args([flag, value])
    assert exit_.value.code == 2
    assert f"argument {flag}: expected an integer >= {minimum}, got '{value}'" in capsys.readouterr().err
    args = bench.parse_args(["--threads", "1", "--warmup", "0"])
    assert args.threads == 1 and args.warmup == 0 and bench.parse_args([]).threads is None  # None: BLAS's default


def test_a_json_file_that_cannot_be_written_is_refused_before_the_benchmark_runs(tmp_path, capsys):
    # it was opened only after every part had run (minutes on a full run), and '' wrote nothing without a word
    bench = load_benchmark()
    (tmp_path / "file").write_text("")
    for path in (str(tmp_path / "no_dir" / "b.json"), str(tmp_path), "", str(tmp_path / "file" / "b.json")):
        with pytest.raises(SystemExit) as exit_:
            bench.parse_args(["--json", path])
        assert exit_.value.code == 2
        assert f"--json: expected a file's path in an existing directory, got {path!r}" in capsys.readouterr().err
    assert bench.parse_args(["--json", str(tmp_path / "b.json")]).json == str(tmp_path / "b.json")


def test_the_command_line_is_checked_before_numpy_is_imported():
    """Run as a script, a bad --threads stops at argparse before NumPy is imported (so before any timing): the
    readers cannot come from dove_ref, which imports NumPy, and BLAS reads the thread variables only then."""
    script = EXAMPLES / "benchmark.py"
    code = (f"import runpy, sys\nsys.path.insert(0, {str(EXAMPLES)!r})\n"
            f"sys.argv = [{str(script)!r}, '--threads', '-1', '--smoke', '--parts', 'env', '--warmup', '0']\n"
            "try:\n    runpy.run_path(sys.argv[0], run_name='__main__')\n"
            "except SystemExit as exit_:\n    print(exit_.code, 'numpy' in sys.modules)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.stdout.split() == ["2", "False"], (done.stdout, done.stderr)
    assert "argument --threads: expected an integer >= 1, got '-1'" in done.stderr


def test_the_thread_variables_are_the_sweeps():
    assert load_benchmark().THREAD_VARS == THREAD_VARS


def test_concurrent_part_times_one_copy_of_the_step_per_core(tmp_path, capsys):
    data = run_smoke(tmp_path, "--no-torch", "--parts", "step", "concurrent")
    (obj,) = data["concurrent"]
    check_timing(obj)
    assert obj["size"] == data["step"][0]["size"] and obj["copies"] >= 1
    assert obj["per_step_s"] == pytest.approx(obj["median_s"] / obj["copies"])
    assert "ms per step" in capsys.readouterr().out


def test_elementwise_threads_are_recorded_and_reset_afterwards(tmp_path):
    """(The smoke sizes fit in one block per array; that threads keep the bits is tested below.)"""
    data = run_smoke(tmp_path, "--no-torch", "--parts", "step", "--elementwise-threads", "3")
    assert data["machine"]["elementwise_threads"] == 3
    assert blocks.threads() == 1


def test_smoke_run_with_torch_agrees_and_gives_the_ratio(tmp_path):
    pytest.importorskip("torch")
    data = run_smoke(tmp_path, "--parts", "ufuncs", "step")
    assert set(data["ufuncs"]["torch"]) == {"tanh_ns", "exp_ns"} and min(data["ufuncs"]["torch"].values()) > 0
    (step,) = data["step"]
    check_timing(step["torch"], named=False)
    assert step["check"]["agree"], step["check"]
    assert step["ratio_numpy_torch"] == pytest.approx(step["median_s"] / step["torch"]["median_s"])


def test_pooled_rounds_keep_every_time_and_each_round_median():
    work = load_work()
    rounds = [work.summary([3.0, 1.0, 2.0]), work.summary([10.0, 20.0, 30.0])]
    merged = work.pooled(rounds)
    assert merged["times_s"] == [3.0, 1.0, 2.0, 10.0, 20.0, 30.0]
    assert merged["median_s"] == 6.5 and merged["min_s"] == 1.0 and merged["max_s"] == 30.0
    assert merged["spread"] == pytest.approx(29.0 / 6.5)
    assert merged["round_medians_s"] == [2.0, 20.0]


def test_rounds_pool_the_repetitions_of_peak_and_step(tmp_path, capsys):
    data = run_smoke(tmp_path, "--no-torch", "--parts", "peak", "step", "--rounds", "3")
    (step,) = data["step"]
    for obj in (data["peak"], step):
        check_timing(obj)
        assert len(obj["times_s"]) == 2 * 3 and len(obj["round_medians_s"]) == 3  # --repeats 2, three rounds
        assert obj["median_s"] == float(np.median(obj["times_s"]))
    assert step["round_ratios"] is None


def test_rounds_alternate_with_torch_and_give_each_round_ratio(tmp_path, capsys):
    pytest.importorskip("torch")
    data = run_smoke(tmp_path, "--parts", "peak", "step", "--rounds", "2")
    (step,) = data["step"]
    assert len(data["peak"]["round_medians_s"]) == 2 and data["peak"]["torch_gflops"] > 0
    assert len(step["torch"]["times_s"]) == 4 and step["check"]["agree"], step["check"]
    expected = [a / b for a, b in zip(step["round_medians_s"], step["torch"]["round_medians_s"], strict=True)]
    assert step["round_ratios"] == expected
    assert f"(rounds {min(expected):.2f}-{max(expected):.2f})" in capsys.readouterr().out


@pytest.mark.parametrize("size", ["tiny", "pendulum"])
def test_tanh_and_exp_counts_are_the_elements_one_step_passes_through_them(size, monkeypatch):
    """step_transcendentals against np.tanh and np.exp counted as the step calls them."""
    work = load_work()
    dims = {**work.SMOKE_STEP_SIZES, **work.STEP_SIZES}[size]
    counted = {"tanh": 0, "exp": 0}

    def counting(name):
        ufunc = getattr(np, name)

        def call(x, *args, **kwargs):
            counted[name] += np.size(x)
            return ufunc(x, *args, **kwargs)

        return call

    run = work.numpy_step(*work.step_inputs(dims))
    for name in counted:
        monkeypatch.setattr(np, name, counting(name))
    run()
    assert work.step_transcendentals(**dims) == counted


def test_flop_count_of_one_layer():
    work = load_work()
    f = work.matmul_flops((3, 5), rows=7)
    assert f == {"forward": 2 * 7 * 3 * 5, "backward": 2 * 2 * 7 * 3 * 5}
    assert work.matmul_flops((3, 5), rows=7, weights=False)["backward"] == 2 * 7 * 3 * 5


def test_an_unknown_size_is_a_usage_error_naming_it():
    done = subprocess.run([sys.executable, str(EXAMPLES / "benchmark.py"), "--smoke", "--no-torch", "--parts", "step",
                           "--sizes", "tiny", "tny"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stdout == ""
    assert "benchmark.py: error: --sizes: unknown tny; expected some of tiny" in done.stderr  # --smoke's sizes


def test_pytorch_gets_numpys_thread_count_from_the_environment_without_threadpoolctl(monkeypatch):
    # without threadpoolctl the machine's "blas" is None, and PyTorch got every core while OPENBLAS_NUM_THREADS=1
    # held NumPy to one: a 1-thread NumPy against a 2-thread PyTorch
    report = load_example("benchmark_report")
    for var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS"):
        monkeypatch.delenv(var, raising=False)
    assert report.blas_threads({"blas": None}) == (os.cpu_count() or 1)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    assert report.blas_threads({"blas": None}) == 3
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "1")  # OpenBLAS reads it before OMP_NUM_THREADS
    assert report.blas_threads({"blas": None}) == 1
    blas = [{"internal_api": "openblas", "num_threads": 2}]  # threadpoolctl's count, where it is installed
    assert report.blas_threads({"blas": blas}) == 2


def test_peak_flops_and_frac_peak_are_the_docstrings(tmp_path):
    """peak: 2 n^3 FLOPs of an n x n product (n = 256 with --smoke); frac_peak = GFLOP/s / peak GFLOP/s."""
    data = run_smoke(tmp_path, "--no-torch", "--parts", "peak", "step")
    peak, (step,) = data["peak"], data["step"]
    assert peak["size"] == "256x256" and peak["flops"] == 2 * 256**3
    assert peak["gflops"] == pytest.approx(peak["flops"] / peak["median_s"] / 1e9)
    assert step["frac_peak"] == pytest.approx(step["gflops"] / peak["gflops"])


def test_model_part_trains_d_over_256_steps_and_counts_their_flops(tmp_path):
    data = run_smoke(tmp_path, "--no-torch", "--parts", "step", "model")
    (obj,) = data["model"]  # --smoke: D = 512
    assert (obj["transitions"], obj["steps"], obj["batch"]) == (512, 2, 256)
    assert obj["flops"] == load_work().model_flops(3, 1, Config(), 2, 256)


def test_env_part_gives_steps_per_second(tmp_path):
    data = run_smoke(tmp_path, "--no-torch", "--parts", "step", "env")
    for obj in data["env"]:
        assert obj["steps"] == 50  # --smoke
        assert obj["steps_per_s"] == pytest.approx(obj["steps"] / obj["median_s"])


def test_ufuncs_alone_are_timed_in_torch_too():
    pytest.importorskip("torch")
    bench = load_benchmark()
    results = bench.main(bench.parse_args(["--smoke", "--repeats", "1", "--warmup", "0", "--parts", "ufuncs"]))
    assert set(results["ufuncs"]["torch"]) == {"tanh_ns", "exp_ns"}
    assert min(results["ufuncs"]["torch"].values()) > 0


def test_keep_memory_is_recorded_as_the_flag_says():
    import platform

    bench = load_benchmark()
    flags = ["--smoke", "--repeats", "1", "--warmup", "0", "--no-torch", "--parts", "ufuncs"]
    glibc = platform.libc_ver()[0] == "glibc"
    assert bench.main(bench.parse_args(flags))["machine"]["keep_memory"] is glibc
    assert bench.main(bench.parse_args([*flags, "--no-keep-memory"]))["machine"]["keep_memory"] is False


def test_blas_threads_skips_a_library_without_a_thread_count_and_a_zero_variable(monkeypatch):
    report = load_example("benchmark_report")
    for var in THREAD_VARS:
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    # machine_info without threadpoolctl: NumPy's build names the library, with no thread count
    assert report.blas_threads({"blas": [{"internal_api": "openblas", "num_threads": None}]}) == 3
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "0")  # no thread count: torch.set_num_threads(0) would fail
    assert report.blas_threads({"blas": None}) == 3


def test_the_report_formats_milliseconds_ratios_and_ufunc_times(capsys):
    report = load_example("benchmark_report")
    assert report.ms(0.0123) == "12.3"
    assert report.ratio({"ratio_numpy_torch": 1.5, "round_ratios": [1.5]}) == "1.50"  # one round: no range
    assert report.ratio({"ratio_numpy_torch": 1.5, "round_ratios": [1.4, 1.6]}) == "1.50 (rounds 1.40-1.60)"
    ns = {"tanh_ns": 1.5, "exp_ns": 0.5}
    assert report.ufunc_ms({"tanh_elements": 1_000_000, "exp_elements": 2_000_000}, ns) == pytest.approx(2.5)
    report.markdown("T", ["a", "b"], [["1", "2"]])
    assert capsys.readouterr().out == "\nT\n| a | b |\n| --- | --- |\n| 1 | 2 |\n"


def test_flop_counts_of_the_step_and_of_model_training_by_hand():
    """benchmark.py's docstring: forward products; backward the policy's weight and input gradients, only the
    input gradients of the models and V(s_T); the value step's V on B rows with weight gradients (no input
    gradient of its first layer)."""
    work = load_work()
    assert work.matmul_flops((3, 5, 2), rows=7, first_dx=False) == {
        "forward": 2 * 7 * (15 + 10), "backward": 2 * 7 * 10 + 2 * 7 * (15 + 10)}
    n, m, H, M, B, T = 3, 1, 8, 3, 16, 3  # SMOKE_STEP_SIZES["tiny"]
    R = M * B
    pol = 2 * R * (n * H + H * H + H * m)
    mod = 2 * R * ((n + m) * H + H * H + H * (n + 1))
    val = 2 * R * (n * H + H * H + H)
    rollout = T * (pol + mod) + val
    v = 2 * B * (n * H + H * H + H)
    total = rollout + T * (2 * pol + mod) + val + rollout + v + (v - 2 * B * n * H) + v
    assert work.step_flops(n, m, H, M, B, T) == total == 257280
    cfg = Config()  # M = 5, 128 x 128
    layers = 2 * cfg.M * 256 * np.array([(n + m) * 128, 128 * 128, 128 * (n + 1)])
    assert work.model_flops(n, m, cfg, 2, 256) == 2 * (layers.sum() + layers.sum() - layers[0] + layers.sum())


def test_ufunc_ns_is_per_element_of_every_call(monkeypatch):
    work = load_work()
    calls = work.UFUNC_CALLS * work.BLOCK_ELEMENTS
    monkeypatch.setattr(work, "timed", lambda fn, repeats, warmup: {"median_s": 2.0 * calls * 1e-9})
    x = work.ufunc_block()
    assert work.ufunc_ns(np.tanh, np.exp, x, np.empty_like(x), 1, 0) == pytest.approx({"tanh_ns": 2.0, "exp_ns": 2.0})
