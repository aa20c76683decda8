"""The run scripts' command line: how its flags read and are refused, its help, the variants and run directory
names it gives, and the closing line it prints."""

import dataclasses

import pytest

from dove_ref import Config
from dove_ref.runs import VARIANTS, build_parser, config_from_args, default_run_dir, main, outcome, variant_config
from dove_ref.tasks import TASKS
from tests.run_helpers import TINY, records, tiny_argv, tiny_task, without_time


def test_a_boolean_config_flag_reads_true_and_false_and_rejects_anything_else(capsys):
    from dove_ref.runs import build_parser, config_from_args

    parser = build_parser(TASKS["sparse_mountain_car"])
    for text, value in (("true", True), ("False", False), ("TRUE", True)):
        args = parser.parse_args(["--clip_rollout_states", text])
        assert config_from_args(TASKS["sparse_mountain_car"], args).clip_rollout_states is value
    with pytest.raises(SystemExit):
        parser.parse_args(["--clip_rollout_states", "yes"])
    assert "expected true or false, got 'yes'" in capsys.readouterr().err


@pytest.mark.parametrize("name", sorted(TASKS))
def test_every_run_script_prints_its_help_with_every_config_field(name, capsys):
    """--help formats each Config field's docstring (a '%' in one once broke argparse's formatting)."""
    from dove_ref.runs import build_parser

    with pytest.raises(SystemExit) as exit_info:
        build_parser(TASKS[name]).parse_args(["--help"])
    out = capsys.readouterr().out
    assert exit_info.value.code == 0
    assert "--perturb_cap" in out and "90% of the initial conditions" in " ".join(out.split())


def test_elementwise_threads_give_the_same_run_bit_for_bit(tmp_path, capsys):
    """--elementwise-threads shares the blocks of mlp's elementwise work (dove_ref.blocks): here the
    model's hidden layer (M, 64, 256) is several blocks, so the threads take part."""
    from dove_ref import blocks
    from tests.builders import elementwise_threads

    task = tiny_task()
    argv = ["--episodes", "2", "--model_hidden", "256", "--batch_size", "64", "--quiet"]
    with elementwise_threads(1):  # main sets the count for the process; this puts it back
        for n in (1, 2):
            main(task, [*argv, "--elementwise-threads", str(n), "--out", str(tmp_path / f"threads{n}")])
            assert blocks.threads() == n
        with pytest.raises(SystemExit):
            main(task, [*argv, "--elementwise-threads", "0"])
        assert "expected an integer >= 1, got '0'" in capsys.readouterr().err
    assert without_time(records(tmp_path / "threads1")) == without_time(records(tmp_path / "threads2"))


def test_the_variants_set_m_and_beta_as_the_paper_compares_them_and_nothing_else():
    task = TASKS["sparse_pendulum"]
    assert task.config.M > 1 and task.config.beta > 0.0
    expected = {"dove": (task.config.M, task.config.beta), "dve": (task.config.M, 0.0), "single": (1, 0.0)}
    for variant, (M, beta) in expected.items():
        cfg = variant_config(task, variant, {})
        assert (cfg.M, cfg.beta) == (M, beta), variant
        assert dataclasses.replace(cfg, M=task.config.M, beta=task.config.beta) == task.config, variant
    assert sorted(VARIANTS) == sorted(expected)


def test_the_default_run_directory_names_the_variant_the_seed_and_only_a_changed_beta_or_m():
    task = TASKS["sparse_pendulum"]

    def name(variant: str, **overrides) -> str:
        return str(default_run_dir(task, variant, variant_config(task, variant, overrides)))

    assert name("dove", seed=3) == "runs/sparse_pendulum-dove-seed3"
    assert name("single", seed=0) == "runs/sparse_pendulum-single-seed0"
    assert name("dove", seed=0, beta=1.5, M=7) == "runs/sparse_pendulum-dove-beta1.5-M7-seed0"
    assert name("dve", seed=1, M=3, B=7) == "runs/sparse_pendulum-dve-M3-seed1"  # B: refused on a clash instead


def test_the_closing_line_gives_the_last_episodes_goal_steps_or_return():
    summary = {"first_reward_episode": 2, "goal_steps": [0, 5, 3], "returns": [-1.0, 4.0, 2.5]}
    assert outcome(TASKS["sparse_pendulum"], summary) == "first_reward_episode=2 final_goal_steps=3"
    assert outcome(TASKS["hopper"], summary) == "final_return=2.5"


def test_bad_flags_are_argparse_errors_that_name_the_flag(tmp_path, capsys):
    task = tiny_task()
    for flags, message in ((["--gamma", "1.5"], "Config.gamma: expected a value in [0, 1), got 1.5"),
                           (["--model_hidden", "128,,64"], "argument --model_hidden: expected hidden widths as "
                                                           "comma-separated integers such as 128,128"),
                           (["--model_hidden", "(128, 128)"], "('' for none), got '(128, 128)'"),
                           (["--model_hidden", "64,0"], "argument --model_hidden: expected hidden widths >= 1"),
                           (["--B", "abc"], "argument --B: expected an integer, got 'abc'"),
                           (["--episodes", "0"], "argument --episodes: expected an integer >= 1, got '0'"),
                           (["--model_activation", "sin"], "argument --model_activation: invalid choice"),
                           (["--variant", "dve", "--beta", "1"], "beta=1.0: the variant dve has beta = 0.0"),
                           (["--variant", "single", "--M", "3"], "M=3: the variant single has M = 1"),
                           # argparse kept the last of these, and read an abbreviation and int()'s spellings
                           (["--B", "3"], "--B given twice"),
                           (["--gamma", "0.9", "--gamma", "0.95"], "--gamma given twice"),
                           (["--episodes", "2"], "--episodes given twice"),
                           (["--gam", "0.9"], "unrecognized arguments: --gam 0.9"),
                           (["--seed", "\u0663"], "argument --seed: expected an integer, got '\u0663'"),
                           (["--T", "1_0"], "argument --T: expected an integer, got '1_0'"),
                           (["--N", "1_000"], "argument --N: expected an integer or none, got '1_000'"),
                           (["--T", "-1"], "Config.T: expected an integer >= 1, got -1")):
        with pytest.raises(SystemExit):
            main(task, [*tiny_argv(tmp_path / "run"), *flags])
        assert message in capsys.readouterr().err, flags
    assert not (tmp_path / "run").exists()


def test_widths_read_as_comma_separated_integers_and_an_empty_value_is_none():
    from dove_ref.runs import build_parser, config_from_args

    parser = build_parser(TASKS["sparse_pendulum"])
    args = parser.parse_args(["--model_hidden", "32, 16", "--value_hidden", "", "--N", "none"])
    cfg = config_from_args(TASKS["sparse_pendulum"], args)
    assert (cfg.model_hidden, cfg.value_hidden, cfg.N) == ((32, 16), (), None)
    assert parser.parse_args(["--N", "None"]).N is None and parser.parse_args(["--N", "30"]).N == 30


@pytest.mark.parametrize("name", ["sparse_pendulum", "sparse_mountain_car", "hopper"])
def test_the_help_gives_the_tasks_episodes_the_resume_rule_and_every_flags_format(name, capsys):
    from dove_ref.mlp import ACTIVATIONS
    from dove_ref.runs import build_parser

    with pytest.raises(SystemExit):
        build_parser(TASKS[name]).parse_args(["--help"])
    out = " ".join(capsys.readouterr().out.split())
    k = TASKS[name].config.K
    assert f"episodes to run (Config.K; default {k}); with --resume, the episodes the run goes on to" in out
    assert "an error if --out holds no checkpoint" in out and "--overwrite" in out
    widths = ",".join(map(str, TASKS[name].config.model_hidden))
    assert "--model_hidden W,W" in out and f"'' for none. (default {widths})" in out
    assert "--clip_rollout_states {true,false}" in out and "(default false)" in out
    assert f"--policy_activation {{{','.join(sorted(ACTIVATIONS))}}}" in out


def test_a_task_without_a_goal_does_not_report_reward_finding(tmp_path, capsys):
    hopper = dataclasses.replace(TASKS["hopper"], config=Config(K=1, N=5, **TINY))
    main(hopper, [arg for arg in tiny_argv(tmp_path) if arg != "--quiet"])
    last = capsys.readouterr().out.splitlines()[-1]
    assert last.startswith("# final_return=") and "first_reward_episode" not in last and "goal_steps" not in last
    main(tiny_task(), [arg for arg in tiny_argv(tmp_path / "pendulum") if arg != "--quiet"])
    assert capsys.readouterr().out.splitlines()[-1].startswith("# first_reward_episode=None final_goal_steps=")


def test_n_none_replaces_a_tasks_own_episode_length():
    """`--N none` is the env's time limit, also for a task whose default N is a number."""
    task = dataclasses.replace(TASKS["hopper"], config=Config(K=1, N=5, **TINY))
    args = build_parser(task).parse_args(["--N", "none"])
    assert config_from_args(task, args).N is None
    assert config_from_args(task, build_parser(task).parse_args([])).N == 5


@pytest.mark.parametrize("flags", [["--out", "elsewhere"], ["--variant", "dve", "--variant", "dove"],
                                   ["--elementwise-threads", "1", "--elementwise-threads", "2"]])
def test_a_run_scripts_flag_given_twice_is_refused(flags, tmp_path, monkeypatch, capsys):
    """tiny_argv gives --out once already; argparse kept the last use."""
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as refused:
        main(tiny_task(), [*tiny_argv(tmp_path / "run"), *flags])
    assert refused.value.code == 2 and f"{flags[-2]} given twice" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_named_task_reads_the_first_argument_as_the_task_and_refuses_a_missing_or_unknown_one(capsys):
    """any_env.py's and mujoco_tasks.py's command line: one implementation (flags.named_task)."""
    from dove_ref.flags import named_task
    from dove_ref.tasks import get_task

    args = ("any_env.py", "ENV_ID", get_task, "DOC\n")
    assert named_task(["hopper", "--T", "3"], *args, missing="need one") == (TASKS["hopper"], ["--T", "3"],
                                                                             "any_env.py hopper")
    for argv, message in (([], "any_env.py: error: need one"),
                          (["Nope-v0"], "any_env.py: error: 'Nope-v0' is neither a task")):
        with pytest.raises(SystemExit) as refused:
            named_task(argv, *args, missing="need one")
        err = capsys.readouterr().err
        assert refused.value.code == 2 and err.startswith("usage: python examples/any_env.py ENV_ID [flags]\n")
        assert message in err
    with pytest.raises(SystemExit) as helped:
        named_task(["-h"], *args, missing="need one", usage="usage: U")
    assert helped.value.code == 0
    assert capsys.readouterr().out == "usage: U\n\nDOC\nflags: python examples/any_env.py ENV_ID --help\n"
