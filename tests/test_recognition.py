"""The ST-GCN recognizer: training on synthetic motion, causality, online use, checkpoints, the chain into `bench har`.

Every network here is tiny (1/16 of the paper's channels) and every trial synthetic, so the module
runs in seconds; the real-data run is `stagetrack har crossval` (README).
"""

import io
import json

import numpy as np
import pytest
from rich.console import Console
from typer.testing import CliRunner

from stagetrack.cli import app
from stagetrack.errors import DataError
from stagetrack.recognition import SkeletonRecognizer, SkeletonTrial, frame_scores
from stagetrack.recognition import progress as progress_module
from stagetrack.recognition.crossval import leave_one_trial_out, load_or_fit
from stagetrack.recognition.online import OnlineRecognizer
from stagetrack.recognition.recognizer import _sampling_weights
from stagetrack.recognition.windows import WindowSource, augment, frame_offsets
from stagetrack.skeletons import make_skeleton

pytestmark = [pytest.mark.nn, pytest.mark.usefixtures("one_torch_thread")]

CLASSES = {0: "rest", 1: "swing left-right", 2: "swing up-down"}
TINY = dict(layout="ha4m-armskel", width=1 / 16, dropout=0.0, window_s=1.0, fps=15.0, batch_size=16, stride_s=0.25)


@pytest.fixture(scope="module")
def trained(motion_trials):
    """A tiny recognizer trained on two synthetic motion trials, with a third for validation."""
    import torch

    torch.set_num_threads(1)
    recognizer = SkeletonRecognizer(**TINY, optimizer="adam", lr=3e-3, epochs=6, patience=3)
    return recognizer.fit([motion_trials(1), motion_trials(2)], CLASSES, validation=[motion_trials(3)], progress=False)


def test_tiny_training_separates_two_motion_classes(trained, motion_trials):
    test = motion_trials(9)
    predicted = trained.predict_proba(test).argmax(axis=1)
    # Windows straddling a change of class are ambiguous; judge the frames a whole window inside one class.
    settled = np.array([len(set(test.labels[max(0, t - 14) : t + 1])) == 1 for t in range(test.n_frames)])
    scores = frame_scores(test.labels[settled], predicted[settled])
    assert scores["accuracy"] > 85, scores
    # Two trials of 300 frames at 15 fps, a window per 0.25 s: 160 windows, 10 batches of 16 per epoch.
    assert trained.validation_["val_f1"] > 60 and trained.steps_ == len(trained.history_) * 10


def test_prediction_at_a_frame_ignores_later_frames(trained, motion_trials):
    trial = motion_trials(5, 120)
    changed = trial.skeleton.positions.copy()
    changed[60:] = changed[60:][::-1] * 1.5
    other = SkeletonTrial(trial.name, make_skeleton(changed, None, trained.skeleton_layout, "x"), trial.fps, trial.labels)
    before, after = trained.predict_proba(trial), trained.predict_proba(other)
    np.testing.assert_allclose(before[:60], after[:60], atol=1e-6)
    assert np.abs(before[60:] - after[60:]).max() > 1e-3
    # The offline variant centres its windows, so it does look ahead: the test above can fail.
    offline = SkeletonRecognizer(**TINY, causal=False, epochs=1).fit([trial], CLASSES, progress=False)
    assert np.abs(offline.predict_proba(trial)[:60] - offline.predict_proba(other)[:60]).max() > 1e-4


def test_online_recognizer_gives_the_batch_outputs(trained, motion_trials):
    trial = motion_trials(6, 60)
    online = OnlineRecognizer(trained, trial.fps)
    stream = np.stack([online.update(p) for p in trial.skeleton.positions])
    np.testing.assert_allclose(stream, trained.predict_proba(trial), atol=1e-5)
    fast = OnlineRecognizer(trained, trial.fps, bfloat16=True)
    np.testing.assert_allclose(np.stack([fast.update(p) for p in trial.skeleton.positions[:20]]), stream[:20], atol=2e-2)
    broken = trial.skeleton.positions[0].copy()
    broken[2, 0] = np.nan
    with pytest.raises(DataError, match=r"live skeleton: frame 60, joint 2 \(ELBOW_LEFT\): coordinates \[nan"):
        online.update(broken)


def test_checkpoint_round_trip_sidecar_and_layout_mismatch(trained, motion_trials, tmp_path):
    path = trained.save(tmp_path / "r.pt", data_dir="somewhere", trials=[motion_trials(1)], notes={"split": "random"})
    loaded = SkeletonRecognizer.load(path, layout="ha4m-armskel")
    trial = motion_trials(7, 40)
    np.testing.assert_array_equal(loaded.predict_proba(trial), trained.predict_proba(trial))
    sidecar = json.loads(path.with_suffix(".json").read_text())
    assert sidecar["layout"] == "ha4m-armskel" and sidecar["classes"]["2"] == "swing up-down"
    assert sidecar["trained_on"][0].startswith("synthetic-motion-1#") and sidecar["split"] == "random"
    assert sidecar["validation"]["trials"] == ["synthetic-motion-3"] and set(sidecar["versions"]) == {"stagetrack", "torch", "numpy"}
    assert sidecar["params"]["width"] == 1 / 16 and sidecar["steps"] == trained.steps_
    with pytest.raises(DataError, match=r"r\.pt: the recognizer was trained on layout 'ha4m-armskel' \(14 joints\), not 'ha4m-upskel' \(23 joints\)"):
        SkeletonRecognizer.load(path, layout="ha4m-upskel")
    (tmp_path / "bad.pt").write_text("no")
    with pytest.raises(DataError, match=r"bad\.pt: not a stagetrack checkpoint"):
        SkeletonRecognizer.load(tmp_path / "bad.pt")


def test_early_stopping_keeps_the_best_epoch(motion_trials):
    recognizer = SkeletonRecognizer(**TINY, optimizer="adam", lr=0.5, epochs=8, patience=1)
    recognizer.fit([motion_trials(1, 120)], CLASSES, validation=[motion_trials(3, 90)], progress=False)
    scores = [r["val_f1"] for r in recognizer.history_]
    best = int(np.argmax(scores))
    assert recognizer.validation_["epoch"] == best + 1 and recognizer.validation_["val_f1"] == max(scores)
    assert len(scores) == 8 or len(scores) == best + 2


def test_class_balanced_sampling_and_augmentation_keep_masks():
    labels = np.array([0] * 90 + [1] * 9 + [2])
    weights = _sampling_weights(labels, 4, balance=True)
    np.testing.assert_allclose([weights[labels == c].sum() for c in range(3)], 1 / 3)
    np.testing.assert_allclose(_sampling_weights(labels, 4, balance=False), 1 / 100)
    rng = np.random.default_rng(0)
    x = np.random.default_rng(1).normal(size=(5, 4, 7, 3)).astype(np.float32)
    x[:, 3] = 1.0
    x[:, :, 2, 1] = 0.0  # joint 1 missing in frame 2
    import torch

    moved = augment(torch.from_numpy(x), 3, rng, rotation_deg=30, scale=0.0, shift=0.0).numpy()
    np.testing.assert_allclose(np.linalg.norm(moved[:, :3], axis=1), np.linalg.norm(x[:, :3], axis=1), rtol=1e-5)
    np.testing.assert_allclose(moved[:, 1], x[:, 1], rtol=1e-5)  # y, the vertical axis, is kept
    assert not moved[:, :, 2, 1].any()


def test_windows_end_at_their_frame_and_pad_outside_the_trial():
    np.testing.assert_array_equal(frame_offsets(4, 2.0, causal=True), [-6, -4, -2, 0])
    np.testing.assert_array_equal(frame_offsets(5, 1.0, causal=False), [-2, -1, 0, 1, 2])
    features = [np.arange(1, 6, dtype=np.float32)[:, None, None] * np.ones((5, 2, 3)), np.full((3, 2, 3), 9.0)]
    source = WindowSource.stack(features)
    x = source.gather(np.array([0, 1]), np.array([1, 2]), frame_offsets(3, 1.0, causal=True)).numpy()
    assert x.shape == (2, 3, 3, 2)
    assert x[0, 0, :, 0].tolist() == [0.0, 1.0, 2.0] and x[1, 0, :, 0].tolist() == [9.0, 9.0, 9.0]


def test_progress_lines_when_not_a_terminal(monkeypatch):
    monkeypatch.setattr(progress_module, "LINE_EVERY_S", 0.0)
    out = io.StringIO()
    with progress_module.EpochProgress(console=Console(file=out, width=200), what="st-gcn") as bar:
        bar.epoch("epoch 1/2", 2)
        bar.advance("loss 1.0")
        bar.line("epoch 1: done")
    assert out.getvalue().splitlines() == ["st-gcn epoch 1/2: batch 1/2 loss 1.0", "st-gcn epoch 1: done"]


def test_load_or_fit_reuses_a_saved_recognizer(motion_trials, tmp_path):
    trials = [motion_trials(1, 60)]
    first, path, loaded = load_or_fit(SkeletonRecognizer(**TINY, epochs=1), trials, CLASSES, tmp_path)
    again, same, reloaded = load_or_fit(SkeletonRecognizer(**TINY, epochs=1), trials, CLASSES, tmp_path)
    assert not loaded and reloaded and path == same and path.name.startswith("stgcn__ha4m-armskel__")
    other, elsewhere, _ = load_or_fit(SkeletonRecognizer(**TINY, epochs=2), trials, CLASSES, tmp_path)
    assert elsewhere != path


def test_a_change_of_training_code_is_a_new_recognizer_key(motion_trials, monkeypatch):
    from stagetrack.recognition import recognizer as recognizer_module

    trials = [motion_trials(1, 60)]
    before = SkeletonRecognizer(**TINY).key(trials)
    monkeypatch.setattr(recognizer_module, "TRAINING_MODULES", (*recognizer_module.TRAINING_MODULES, "stagetrack.splits"))
    assert SkeletonRecognizer(**TINY).key(trials) != before


def test_leave_one_trial_out_predicts_each_trial_with_a_network_that_never_saw_it(motion_trials, tmp_path):
    trials = [motion_trials(s, 60) for s in (1, 2, 3)]
    result = leave_one_trial_out(trials, CLASSES, TINY | {"epochs": 1}, models_dir=tmp_path, progress=False)
    assert [r["test"] for r in result.rotations] == [t.name for t in trials]
    assert all(r["test"] not in r["train"] and len(r["train"]) == 2 for r in result.rotations)
    assert {k: v.shape for k, v in result.probabilities.items()} == {t.name: (60, 3) for t in trials}
    assert "| mean |" in result.table()
    # A rerun loads each rotation's checkpoint and its kept held-out predictions.
    again = leave_one_trial_out(trials, CLASSES, TINY | {"epochs": 1}, models_dir=tmp_path, progress=False)
    assert all(r["loaded"] for r in again.rotations) and len(list(tmp_path.glob("*.heldout-*.npy"))) == 3
    for name, probabilities in result.probabilities.items():
        np.testing.assert_array_equal(again.probabilities[name], probabilities)


def write_ha4m_like_folder(root, n_trials=3, frames_per_action=6):
    """A synthetic HA4M feature-release folder (GroundTruth + UpSkel), labelled synthetic."""
    rng = np.random.default_rng(0)
    labels = np.repeat([0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 0], frames_per_action)
    for folder in ("GroundTruth", "UpSkel"):
        (root / "Synthetic" / folder).mkdir(parents=True)
    for i in range(1, n_trials + 1):
        name = f"IDU900V00{i}"
        (root / "Synthetic" / "GroundTruth" / f"{name}.txt").write_text("\n".join(map(str, labels)) + "\n")
        skeleton = rng.normal(0, 200, (69, 1)) + rng.normal(0, 10, (69, len(labels)))
        np.save(root / "Synthetic" / "UpSkel" / f"{name}.npy", skeleton)
    return labels


def test_crossval_outputs_feed_bench_har(tmp_path):
    """skeletons -> `har crossval` -> predictions/<name>.probs.npz + .json, scores/ -> `bench har` reads them as released outputs."""
    data = tmp_path / "ha4m"
    write_ha4m_like_folder(data)
    run = tmp_path / "run"
    tiny = ["--param", "width=0.0625", "--param", "fps=5", "--param", "window_s=1", "--param", "epochs=1", "--param", "stride_s=1"]
    result = CliRunner().invoke(app, ["har", "crossval", "--data", str(data), "--out", str(run), "--quiet", *tiny])
    assert result.exit_code == 0, result.output
    written = np.load(run / "predictions" / "stgcn-loto.probs.npz")
    assert sorted(written.files) == ["IDU900V001", "IDU900V002", "IDU900V003"] and written["IDU900V001"].shape == (84, 13)
    record = json.loads((run / "scores" / "config.json").read_text())
    assert len(record["rotations"]) == 3 and record["params"]["width"] == 0.0625
    assert record["command"].startswith("stagetrack ")
    import pandas as pd

    scores = pd.read_csv(run / "scores" / "results.csv")
    assert list(scores["held-out trial"]) == ["IDU900V001", "IDU900V002", "IDU900V003", "mean"]
    assert list(scores["frames"][:3]) == [84, 84, 84]
    assert scores["macro F1 (%)"].iloc[3] == pytest.approx(scores["macro F1 (%)"][:3].mean())

    from stagetrack.datasets import open_data

    folder = open_data(data)
    trials = folder.trials(["ha4m_gear_train"])
    hard = folder.recognizer(str(run / "predictions" / "stgcn-loto"), trials)
    soft = folder.recognizer(str(run / "predictions" / "stgcn-loto"), trials, soft=True)
    for trial in trials:
        stored = np.sort(written[trial.name].astype(np.float64), axis=1)
        clear = stored[:, -1] - stored[:, -2] > 1e-4  # the top-1 was taken before the float16 rounding of storage
        top1 = written[trial.name].astype(np.float64).argmax(axis=1)
        np.testing.assert_array_equal(hard.observations(trial)[clear], top1[clear])
        assert clear.any() and soft.observations(trial).shape == (84, 13)

    bench = CliRunner().invoke(app, [
        "bench", "har", "--data", str(data), "--predictions", str(run / "predictions" / "stgcn-loto"),
        "--methods", "baseline,hmm", "--jobs", "1", "--out", str(tmp_path / "bench"),
    ])
    assert bench.exit_code == 0, bench.output
    results = pd.read_csv(tmp_path / "bench" / "results.csv")
    assert set(results["condition"]) == {"stgcn-loto"} and set(results["method"]) == {"baseline", "hmm"}


@pytest.mark.parametrize("name, value", [
    ("window_s", 0), ("width", 0), ("lr", 0.0), ("dropout", 1.0), ("momentum", -0.1), ("weight_decay", -1e-4),
    ("lr_steps", (0.5, 1.0)), ("epochs", 0), ("batch_size", 0), ("patience", 0), ("scale", 1.0), ("speed", -0.2),
    ("min_confidence", 1.5), ("random_state", -1), ("lr_steps", 0.5), ("lr_steps", None),
])
def test_a_parameter_out_of_range_is_one_line_naming_it(name, value):
    with pytest.raises(DataError, match=f"parameter '{name}' must be .*, got "):
        SkeletonRecognizer(**{name: value})


def test_har_params_prints_a_file_that_params_reads(tmp_path):
    from stagetrack.cli.har import _recognizer_params

    printed = CliRunner().invoke(app, ["har", "params"])
    assert printed.exit_code == 0 and "# layout: " in printed.output
    (tmp_path / "p.yaml").write_text(printed.output)
    defaults = SkeletonRecognizer().get_params()
    assert _recognizer_params("ha4m-upskel", None, tmp_path / "p.yaml") == defaults | {"lr_steps": tuple(defaults["lr_steps"])}


def test_har_commands_report_bad_input_in_one_line(tmp_path):
    data = tmp_path / "ha4m"
    write_ha4m_like_folder(data, n_trials=1)
    runner = CliRunner()
    unknown = runner.invoke(app, ["har", "crossval", "--data", str(data), "--param", "widht=1", "--quiet"])
    assert unknown.exit_code == 2 and "--param: unknown recognizer parameter 'widht'" in unknown.output
    for pair, expected in (("epochs=abc", "'epochs' must be an integer (got 'abc')"), ("causal=3", "'causal' must be true or false")):
        typed = runner.invoke(app, ["har", "crossval", "--data", str(data), "--param", pair, "--quiet"])
        assert typed.exit_code == 2 and expected in typed.output, typed.output
    share = runner.invoke(app, ["har", "train", "--data", str(data), "--validation-share", "2"])
    assert share.exit_code == 2 and "--validation-share must be less than or equal to 1" in share.output, share.output
    ranged = runner.invoke(app, ["har", "crossval", "--data", str(data), "--param", "lr=-1", "--quiet"])
    assert ranged.exit_code == 2 and "parameter 'lr' must be a number > 0, got -1" in ranged.output, ranged.output
    layout = runner.invoke(app, ["har", "crossval", "--data", str(data), "--param", "layout=openpose-coco18", "--quiet"])
    assert layout.exit_code == 2 and "give the skeleton layout with --layout" in layout.output, layout.output
    split = runner.invoke(app, ["har", "train", "--data", str(data), "--split", "bogus"])
    assert split.exit_code == 2 and "--split must be 'random' or 'file' (got 'bogus')" in split.output
    np.save(data / "Synthetic" / "UpSkel" / "IDU900V001.npy", np.ones((42, 84)))
    wrong = runner.invoke(app, ["har", "crossval", "--data", str(data), "--quiet"])
    assert wrong.exit_code == 2 and "UpSkel array has shape (42, 84), expected (69, frames)" in wrong.output
    arms = runner.invoke(app, [
        "har", "crossval", "--data", str(data), "--layout", "openpose-coco18", "--tasks", "ha4m_gear_train", "--quiet",
    ])
    assert arms.exit_code == 2 and "layout 'openpose-coco18' reads ikea_asm skeletons" in arms.output


def test_train_then_predict_commands(tmp_path):
    data = tmp_path / "ha4m"
    write_ha4m_like_folder(data, n_trials=4)
    tiny = ["--param", "width=0.0625", "--param", "fps=5", "--param", "window_s=1", "--param", "epochs=2", "--param", "stride_s=1"]
    runner = CliRunner()
    models = tmp_path / "models"
    trained = runner.invoke(app, ["har", "train", "--data", str(data), "--validation-share", "0.34", "--out", str(models), "--quiet", *tiny])
    assert trained.exit_code == 0, trained.output
    (checkpoint,) = models.glob("stgcn__ha4m-upskel__*.pt")
    sidecar = json.loads(checkpoint.with_suffix(".json").read_text())
    # 4 trials: 1 test by the random split, then a third of the 3 training trials lent to validation.
    assert len(sidecar["trained_on"]) == 2 and sidecar["validation"]["n_trials"] == 1 and len(sidecar["test_trials"]) == 1
    assert not set(sidecar["validation"]["trials"]) & set(sidecar["test_trials"])
    out = tmp_path / "predictions"
    predicted = runner.invoke(app, ["har", "predict", "--model", str(checkpoint), "--data", str(data), "--out", str(out), "--name", "ours"])
    assert predicted.exit_code == 0, predicted.output
    assert sorted(np.load(out / "ours.probs.npz").files) == [f"IDU900V00{i}" for i in range(1, 5)]
    assert set(json.loads((out / "ours.json").read_text())["results"]) == {f"IDU900V00{i}" for i in range(1, 5)}
    missing = runner.invoke(app, ["har", "predict", "--model", str(checkpoint), "--data", str(data), "--trials", "IDU1"])
    assert missing.exit_code == 2 and "no trial(s) IDU1" in missing.output
