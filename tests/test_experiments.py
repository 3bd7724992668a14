"""End to end: the benchmarks on the real data of ../shared/data and on synthetic trials."""

import json

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from stagetrack.cli import app
from stagetrack.config import load_config
from stagetrack.durations import FittedTask
from stagetrack.errors import DataError
from stagetrack.experiments import run_benchmark

RULE_AND_HMM = "baseline,baseline-prob,hmm,hmm-viterbi"
LACK = ["lack_coffee_table", "lack_side_table", "lack_tv_bench"]
SCORES = ["acc", "f1", "edit", "f1_10", "f1_25", "f1_50", "detected"]


def invoke(*args):
    result = CliRunner().invoke(app, [str(a) for a in args])
    assert result.exit_code == 0, result.output
    return result


@pytest.fixture(scope="module")
def noise_run(shared_data, tmp_path_factory):
    out = tmp_path_factory.mktemp("noise")
    invoke("bench", "noise", "--data", shared_data / "ikea_asm", "--methods", RULE_AND_HMM,
           "--noise", "0,0.5", "--seeds", 2, "--split-seeds", 2, "--out", out, "--jobs", 2)
    return out


@pytest.mark.realdata
def test_noise_run_writes_every_output_on_the_real_lack_trials(noise_run):
    for name in ["config.json", "per_trial.csv", "results.csv", "table.md", "table.csv", "segments.md",
                 "report.md", "f1_vs_noise.png"]:
        assert (noise_run / name).stat().st_size > 0, name
    for task in LACK:
        assert FittedTask.load(noise_run / "fitted" / f"{task}__split1.json").task.name == task
        assert (noise_run / "confusion" / f"{task}__0.0.png").exists()
        assert (noise_run / "examples" / f"{task}__0.5.png").exists()
    table = (noise_run / "table.md").read_text()
    assert all(title in table for title in ["Lack Coffee Table", "Lack Side Table", "Lack TV Bench", "IKEA ASM"])
    assert "hmm-viterbi (offline)" in table and "±" in table
    meta = json.loads((noise_run / "config.json").read_text())
    assert meta["config"]["split_seeds"] == 2 and "numpy" in meta["versions"]
    # Where it ran: seeded networks come out otherwise on another instruction set.
    assert meta["versions"]["cpu"] and meta["versions"]["blas_architecture"]


@pytest.mark.realdata
def test_noise_results_are_percentages_and_the_baseline_suffers_from_noise(noise_run):
    results = pd.read_csv(noise_run / "results.csv")
    assert sorted(results["task"].unique()) == LACK
    assert set(results["method"]) == set(RULE_AND_HMM.split(","))
    assert results[SCORES].stack().between(0, 100).all()
    assert (results["n_splits"] == 2).all() and (results["n_trials"] == 3).all()
    baseline = results[results["method"] == "baseline"].set_index(["task", "noise"])["f1"]
    for task in LACK:
        assert baseline[(task, 0.0)] > baseline[(task, 0.5)]
    offline = results.set_index("method")["online"]
    assert not offline["hmm-viterbi"].any() and offline["hmm"].all()


@pytest.mark.realdata
def test_har_run_on_the_real_stgcn_outputs(shared_data, tmp_path):
    invoke("bench", "har", "--data", shared_data, "--predictions", "stgcn", "--methods", "baseline,hmm",
           "--out", tmp_path, "--jobs", 1)
    results = pd.read_csv(tmp_path / "results.csv")
    # HA4M has no recognizer outputs here: the HAR run covers the IKEA ASM tasks only.
    assert sorted(results["task"].unique()) == LACK
    assert (results["condition"] == "stgcn").all() and results["noise"].isna().all()
    assert results[SCORES].stack().between(0, 100).all()
    assert "left out of the scores" in (tmp_path / "report.md").read_text()
    # ...and gets no trackers of its own, which would be trained and never scored.
    assert sorted(f.name.split("__")[0] for f in (tmp_path / "fitted").iterdir()) == LACK


@pytest.mark.realdata
def test_a_soft_har_run_reads_the_probabilities_as_asked(shared_data, tmp_path):
    scores = {}
    for outside in ("drop", "null"):
        out = tmp_path / outside
        invoke("bench", "har", "--data", shared_data, "--predictions", "hcn", "--soft", "--outside-classes", outside,
               "--methods", "baseline-prob", "--tasks", "lack_side_table", "--out", out, "--jobs", 1)
        assert f"classes outside the task: {outside}" in (out / "report.md").read_text()
        scores[outside] = pd.read_csv(out / "results.csv")["f1"].iloc[0]
    assert scores["drop"] != scores["null"]


def test_synthetic_default_runs_and_is_reproducible(tmp_path):
    options = dict(methods=["baseline", "hmm"], noise=[0.0, 0.3], seeds=1, synthetic_trials=6, n_jobs=1)
    first = run_benchmark(load_config(None, out=tmp_path / "a", **options), progress=False)
    second = run_benchmark(load_config(None, out=tmp_path / "b", **options), progress=False)
    pd.testing.assert_frame_equal(first.per_trial, second.per_trial)
    assert first.per_trial["dataset"].str.startswith("synthetic-").all()
    assert set(first.per_trial["task"]) == {f"synthetic_{name}" for name in ["ha4m_gear_train", *LACK]}
    matrix = first.confusions[("synthetic_lack_side_table", "0.0", "baseline")]
    side_test_frames = first.per_trial.query(
        "task == 'synthetic_lack_side_table' and condition == '0.0' and method == 'baseline'"
    )
    assert matrix.shape == (11, 11) and matrix.sum() > 0 and len(side_test_frames) > 0


def test_bad_input_gives_one_clear_line_and_exit_status_2(tmp_path):
    (tmp_path / "gt_segments.json").write_text("{not json")
    result = CliRunner().invoke(app, ["bench", "noise", "--data", str(tmp_path), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2
    assert "gt_segments.json" in result.output and "Traceback" not in result.output
    result = CliRunner().invoke(app, ["bench", "noise", "--methods", "baseline,magic", "--out", str(tmp_path)])
    assert result.exit_code == 2 and "magic" in result.output
    result = CliRunner().invoke(app, ["bench", "har", "--out", str(tmp_path)])
    assert result.exit_code == 2 and "recognizer outputs" in result.output


@pytest.mark.realdata
def test_unknown_recognizer_lists_the_available_ones(shared_data, tmp_path):
    result = CliRunner().invoke(app, ["bench", "har", "--data", str(shared_data), "--predictions", "nope",
                                      "--methods", "baseline", "--out", str(tmp_path)])
    assert result.exit_code == 2 and "stgcn" in result.output


def test_recognizer_outputs_for_no_trial_are_one_line_not_a_traceback(shared_data, tmp_path):
    empty = tmp_path / "empty.json"
    empty.write_text(json.dumps({"version": "1", "results": {}, "external_data": {}}))
    result = CliRunner().invoke(app, ["bench", "har", "--data", str(shared_data), "--predictions", str(empty),
                                      "--tasks", "lack_side_table", "--methods", "baseline", "--out", str(tmp_path / "run")])
    assert result.exit_code == 2 and result.output.strip().endswith("no test trial to score (with recognizer outputs, where the run reads them)")


@pytest.mark.realdata
def test_data_inspect_reports_the_scripted_trials(shared_data):
    from stagetrack.datasets import load_dataset
    from stagetrack.datasets.deviations import deviation_report

    output = invoke("data", "inspect", "--data", shared_data).output
    for task in deviation_report(load_dataset(shared_data)):
        assert f"`{task.task}`)\n\n{task.n_trials} trials, " in output
        assert f"{task.n_following} follow the script exactly, {task.n_trials - task.n_following} deviate" in output
    assert "Kallax" in output


def test_tasks_list_and_show_a_user_task(tmp_path):
    assert "lack_tv_bench" in invoke("tasks", "list").output
    path = tmp_path / "mine.yaml"
    path.write_text("name: mine\nfps: 30\nactions: {0: idle, 3: screw}\nsteps: [0, 3, 3, 0]\n")
    assert "step 2: screw" in invoke("tasks", "show", path).output
    path.write_text("name: mine\nactions: {3: screw}\nsteps: [0, 3, 0]\n")
    result = CliRunner().invoke(app, ["tasks", "show", str(path)])
    assert result.exit_code == 2 and "mine.yaml" in result.output and "actions" in result.output


def test_a_config_file_sets_options_and_the_command_line_wins(tmp_path):
    path = tmp_path / "bench.yaml"
    path.write_text("methods: [baseline]\nnoise: [0.1, 0.2]\nseeds: 2\n")
    config = load_config(path, seeds=5)
    assert config.methods == ["baseline"] and config.noise == [0.1, 0.2] and config.seeds == 5
    path.write_text("noise: [2.0]\n")
    with pytest.raises(DataError, match="bench.yaml.*noise"):
        load_config(path)
    np.testing.assert_equal(load_config(None).noise, [0.0, 0.1, 0.2, 0.3, 0.5])


@pytest.mark.nn
def test_train_saves_models_that_the_benchmark_then_loads(tmp_path):
    pytest.importorskip("torch")
    models = tmp_path / "models"
    config = tmp_path / "tiny.yaml"
    config.write_text("method_params:\n  task-lstm: {hidden: 8, layers: 1, fc: 8, epochs: 1, min_steps: 0}\nsynthetic_trials: 5\n")
    output = invoke("train", "--method", "task-lstm", "--config", config, "--tasks", "lack_side_table",
                    "--models", models).output
    assert "saved" in output
    invoke("bench", "noise", "--config", config, "--methods", "task-lstm", "--tasks", "lack_side_table",
           "--noise", "0", "--seeds", 1, "--models", models, "--out", tmp_path / "run", "--jobs", 1)
    checkpoints = sorted(models.rglob("*.pt"))
    assert len(checkpoints) == 1 and checkpoints[0].with_suffix(".json").exists()
    sidecar = json.loads(checkpoints[0].with_suffix(".json").read_text())
    assert sidecar["split_seed"] == 0 and sidecar["split"] == "random" and sidecar["task"] == "synthetic_lack_side_table"
    stamp = checkpoints[0].stat().st_mtime_ns
    invoke("bench", "noise", "--config", config, "--methods", "task-lstm", "--tasks", "lack_side_table",
           "--noise", "0", "--seeds", 1, "--models", models, "--out", tmp_path / "again", "--jobs", 1)
    assert checkpoints[0].stat().st_mtime_ns == stamp
    first = pd.read_csv(tmp_path / "run" / "per_trial.csv")
    pd.testing.assert_frame_equal(first, pd.read_csv(tmp_path / "again" / "per_trial.csv"))


def test_trials_without_recognizer_outputs_are_named_by_task_or_one_by_one():
    from stagetrack.datasets.synthetic import synthetic_dataset
    from stagetrack.experiments import _uncovered_notes

    trials = synthetic_dataset(3, tasks=["lack_side_table", "lack_tv_bench"])
    missing = {trials[1].name} | {t.name for t in trials if t.task.name.endswith("tv_bench")}

    class Outputs:
        def covers(self, trial):
            return trial.name not in missing

    side, bench = trials[0].task.name, trials[-1].task.name
    assert _uncovered_notes(trials, Outputs()) == [
        f"no recognizer outputs for 1 of the 3 trials of {side} ({trials[1].name}): not scored where they are "
        "test trials; where they are training trials, only their labels are learnt from",
        f"no recognizer outputs for {bench}: left out of the scores and given no trackers of its own; its trials "
        "still train the trackers that learn from every task",
    ]
