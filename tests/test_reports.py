"""Summary, tables and plots from a small hand-made set of per-trial results."""

import math

import numpy as np
import pandas as pd
import pytest

from stagetrack.errors import DataError
from stagetrack.metrics import confusion
from stagetrack.reports import (
    METRICS,
    SUMMARY_COLUMNS,
    paper_table,
    paper_table_frame,
    confusion_figure,
    example_trial_figure,
    f1_vs_noise_figure,
    save_figure,
    segment_table,
    summarise,
)
from stagetrack.reports.plots import PAGE_WIDTH
from stagetrack.task import load_task

DATASETS = {"ha4m_gear_train": "ha4m", "lack_side_table": "ikea_asm", "lack_tv_bench": "ikea_asm"}
METHODS = {"baseline": True, "hmm": True, "hmm-viterbi": False}
# acc of every (task, condition, method); the other metrics follow from it.
ACC = {"baseline": 40.0, "hmm": 60.0, "hmm-viterbi": 90.0}
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _row(task, condition, method, split_seed, trial, noise_seed=0, acc=None) -> dict:
    acc = ACC[method] + (10.0 if task == "ha4m_gear_train" else 0.0) if acc is None else acc
    return {
        "task": task,
        "dataset": DATASETS[task],
        "condition": condition,
        "noise": float(condition) if condition != "stgcn" else math.nan,
        "method": method,
        "online": METHODS[method],
        "split_seed": split_seed,
        "noise_seed": noise_seed,
        "trial": trial,
        **{m: acc for m in METRICS if m not in ("delay_s", "backward_jumps")},
        "delay_s": 1.0,
        "backward_jumps": 2.0,
    }


@pytest.fixture
def per_trial() -> pd.DataFrame:
    """Three tasks, two noise levels and a recognizer, three methods, two splits of two test trials."""
    rows = [
        _row(task, condition, method, split, f"trial{split}{i}")
        for task in DATASETS
        for condition in ("stgcn", "0.3", "0.0")
        for method in METHODS
        for split in (0, 1)
        for i in range(2)
        if (task, condition, method) != ("ha4m_gear_train", "0.0", "baseline")
    ]
    # One group worked by hand: split 0 has two trials under two noise seeds, split 1 two trials.
    for split, trial, noise_seed, acc in [
        (0, "a", 0, 10.0), (0, "a", 1, 20.0), (0, "b", 0, 30.0), (0, "b", 1, 40.0),
        (1, "c", 0, 50.0), (1, "d", 0, 70.0),
    ]:
        rows.append(_row("ha4m_gear_train", "0.0", "baseline", split, trial, noise_seed, acc))
    frame = pd.DataFrame(rows)
    frame.loc[frame["trial"] == "d", "delay_s"] = math.nan  # no start detected in that trial
    return frame


def test_summary_means_within_splits_then_over_splits(per_trial):
    summary = summarise(per_trial)
    assert list(summary.columns) == list(SUMMARY_COLUMNS)
    row = summary.query("task == 'ha4m_gear_train' and condition == '0.0' and method == 'baseline'").iloc[0]
    # Split means 25 and 60.
    assert row["acc"] == pytest.approx(42.5)
    assert row["acc_std"] == pytest.approx(35 / math.sqrt(2))
    assert row["n_trials"] == 2 and row["n_splits"] == 2
    # The trial without a delay is left out of its split's mean, not counted as zero.
    assert row["delay_s"] == pytest.approx(1.0)
    assert len(summary) == len(DATASETS) * 3 * len(METHODS)


def test_summary_orders_noise_levels_then_recognizers_and_keeps_them(per_trial):
    summary = summarise(per_trial)
    conditions = summary.loc[summary["task"] == "lack_side_table", "condition"].drop_duplicates().tolist()
    assert conditions == ["0.0", "0.3", "stgcn"]
    assert summary.loc[summary["condition"] == "stgcn", "noise"].isna().all()


def test_summary_of_one_split_has_no_std(per_trial):
    summary = summarise(per_trial[per_trial["split_seed"] == 0])
    assert (summary["n_splits"] == 1).all()
    assert summary["acc_std"].isna().all()


def test_summary_names_missing_columns(per_trial):
    with pytest.raises(DataError, match="split_seed"):
        summarise(per_trial.drop(columns="split_seed"))


def test_paper_table_frame_averages_ikea_tasks_and_all_tasks(per_trial):
    frame = paper_table_frame(summarise(per_trial))
    hmm = frame[(frame["condition"] == "0.3") & (frame["method"] == "hmm")].iloc[0]
    assert hmm["HA4M Gear Train Acc"] == 70.0
    assert hmm["Lack Side Table F1"] == 60.0
    assert hmm["IKEA ASM Acc"] == 60.0
    assert hmm["Average Acc"] == pytest.approx(190 / 3)
    assert hmm["HA4M Gear Train Acc std"] == 0.0
    assert math.isnan(hmm["Average Acc std"])
    assert frame["condition"].drop_duplicates().tolist() == ["0.0", "0.3", "stgcn"]


def test_ikea_and_average_columns_need_two_tasks(per_trial):
    one_ikea = paper_table_frame(summarise(per_trial[per_trial["task"] != "lack_tv_bench"]))
    assert "IKEA ASM Acc" not in one_ikea.columns and "Average Acc" in one_ikea.columns
    alone = paper_table_frame(summarise(per_trial[per_trial["task"] == "lack_side_table"]))
    assert [c for c in alone.columns if c.endswith(" Acc")] == ["Lack Side Table Acc"]


def _cells(markdown_line: str) -> list[str]:
    return [cell.strip() for cell in markdown_line.strip("|").split("|")]


def test_paper_table_bolds_the_best_online_method_and_labels_offline_ones(per_trial):
    table = paper_table(summarise(per_trial[per_trial["split_seed"] == 0]))
    lines = table.splitlines()
    assert "HA4M Gear Train Acc" in lines[0] and "Lack TV Bench F1" in lines[0]
    assert "IKEA ASM Acc" in lines[0] and "Average F1" in lines[0]
    # The condition is printed once per block, like the paper's multirow; methods in the same order.
    first_block = [_cells(line)[:2] for line in lines[2:5]]
    assert first_block == [["0.0", "baseline"], ["", "hmm"], ["", "hmm-viterbi (offline)"]]
    assert sum(line.startswith("| 0.3 |") for line in lines) == 1
    hmm = [line for line in lines if "| hmm |" in line]
    assert len(hmm) == 3 and all(line.endswith("| **60.0** | **63.3** | **63.3** |") for line in hmm)
    viterbi = [line for line in lines if "hmm-viterbi (offline)" in line]
    assert len(viterbi) == 3 and not any("**" in line for line in viterbi)
    assert "**" not in "".join(line for line in lines if "| baseline |" in line)
    assert "±" not in table


def test_paper_table_shows_the_spread_over_several_splits(per_trial):
    table = paper_table(summarise(per_trial))
    assert "42.5 ± 24.7" in table
    plain = paper_table(summarise(per_trial), markdown=False)
    assert "|" not in plain and "**" not in plain and "70.0 ± 0.0*" in plain


def test_paper_table_reads_back_from_results_csv(per_trial, tmp_path):
    summary = summarise(per_trial[per_trial["condition"] != "stgcn"])
    summary.to_csv(tmp_path / "results.csv", index=False)
    assert paper_table(pd.read_csv(tmp_path / "results.csv")) == paper_table(summary)


def test_segment_table_lists_segment_and_online_metrics(per_trial):
    table = segment_table(summarise(per_trial))
    header = table.splitlines()[0]
    for title in ("Edit", "F1@10", "F1@25", "F1@50", "Delay (s)", "Detected (%)", "Backward jumps"):
        assert title in header
    assert sum("| Lack Side Table |" in line for line in table.splitlines()) == 1
    assert "1.00 ± 0.00" in table and "hmm-viterbi (offline)" in table


def _is_png(path) -> bool:
    return path.read_bytes()[:8] == PNG_MAGIC and path.stat().st_size > 5_000


def test_f1_vs_noise_plot_has_error_bars_and_says_what_each_point_rests_on(per_trial, tmp_path):
    summary = summarise(per_trial)
    figure = f1_vs_noise_figure(summary, noise_seeds=2)
    panels = [ax for ax in figure.axes if ax.get_visible()]
    assert len(panels) == len(DATASETS)
    assert panels[0].get_title() == "HA4M Gear Train\n2 test trials × 2 noise seeds per split, 2 splits"
    # One line per method, with error bars (std over splits); the offline one dashed.
    assert len(panels[0].containers) == len(METHODS) and all(c.has_yerr for c in panels[0].containers)
    styles = {c.get_label(): c.lines[0].get_linestyle() for c in panels[1].containers}
    assert styles == {"baseline": "-", "hmm": "-", "hmm-viterbi (offline)": "--"}
    assert "error bars: std over splits" in figure.legends[0].get_title().get_text()
    one_split = f1_vs_noise_figure(summarise(per_trial[per_trial["split_seed"] == 0]), noise_seeds=2)
    assert not any(c.has_yerr for ax in one_split.axes for c in ax.containers)
    assert "one split, so no error bars" in one_split.legends[0].get_title().get_text()
    assert _is_png(save_figure(figure, tmp_path / "f1.png"))
    with pytest.raises(ValueError, match="noise"):
        f1_vs_noise_figure(summarise(per_trial[per_trial["condition"] == "stgcn"]))


def _confusions(task, methods):
    truth = np.repeat(np.arange(task.n_steps), 20)
    lagging = np.maximum(truth - (np.arange(len(truth)) % 20 < 5), 0)
    return {method: confusion(truth, lagging if i % 2 else truth, task.n_steps) for i, method in enumerate(methods)}


def test_confusion_plot_is_a_grid_with_named_steps(tmp_path):
    task = load_task("ha4m_gear_train")
    methods = ["baseline", "baseline-prob", "hmm", "hmm-viterbi (offline)", "task-lstm"]
    figure = confusion_figure(_confusions(task, methods), task, "HA4M Gear Train, noise 0.3")
    figure.draw_without_rendering()  # the grid places its panels when drawn
    panels = [ax for ax in figure.axes if ax.get_title() in methods]
    assert [ax.get_title() for ax in panels] == methods
    rows = sorted({round(ax.get_position().y0, 3) for ax in panels})
    assert len(rows) == 3  # two 19-step panels a row fit a page, not one long strip
    left = min(panels, key=lambda ax: ax.get_position().x0)
    assert [t.get_text() for t in left.get_yticklabels()] == [task.step_name(s) for s in range(task.n_steps)]
    assert figure.get_size_inches()[0] <= PAGE_WIDTH and figure._suptitle.get_text() == "HA4M Gear Train, noise 0.3"
    # The column whose bottom panel is empty names its predicted steps under the panel above.
    last = panels[-2]
    assert last.get_xlabel() == "predicted step" and any(t.get_visible() for t in last.get_xticklabels())
    smaller = confusion_figure(_confusions(load_task("lack_side_table"), methods), load_task("lack_side_table"), "t")
    smaller.draw_without_rendering()
    assert len({round(ax.get_position().y0, 3) for ax in smaller.axes if ax.get_title() in methods}) == 2
    side = load_task("lack_side_table")
    assert _is_png(save_figure(confusion_figure(_confusions(side, ["baseline", "hmm"]), side, "t"), tmp_path / "c" / "m.png"))
    with pytest.raises(ValueError, match="shape"):
        confusion_figure({"hmm": np.eye(3)}, side, "wrong size")


def test_example_trial_plot_is_small_multiples_with_step_names_and_the_input_below(tmp_path):
    task = load_task("lack_side_table")
    truth = np.repeat(np.arange(task.n_steps), 25)
    hard = task.step_actions[truth]
    soft = np.eye(task.n_actions)[hard] * 0.6 + 0.1
    predictions = {"baseline": np.maximum(truth - 1, 0), "baseline-prob": truth, "hmm": truth}
    figure = example_trial_figure(task, truth, predictions, hard, 25.0, "trial x, noise 0.3")
    *panels, actions = figure.axes
    assert len(panels) == len(predictions)
    for ax, name in zip(panels, predictions):
        assert [t.get_text() for t in ax.texts] == [name]
        assert [t.get_text() for t in ax.get_yticklabels()] == [task.step_name(s) for s in range(task.n_steps)]
        estimate = ax.get_lines()[1].get_ydata()
        np.testing.assert_array_equal(estimate, predictions[name])
    assert [t.get_text() for t in actions.get_yticklabels()] == list(task.action_names)
    assert figure._suptitle.get_text() == "trial x, noise 0.3"
    for name, observations in (("hard", hard), ("soft", soft)):
        path = tmp_path / f"{name}.png"
        assert _is_png(save_figure(example_trial_figure(task, truth, predictions, observations, 25.0, name), path))
    with pytest.raises(ValueError, match="frames"):
        example_trial_figure(task, truth, {"hmm": truth[:-1]}, hard, 25.0, "short")


def test_example_trial_plot_of_many_methods_takes_two_columns_and_stays_about_a_page_tall():
    task = load_task("ha4m_gear_train")
    truth = np.repeat(np.arange(task.n_steps), 25)
    methods = ["baseline", "baseline-prob", "hmm", "hmm-viterbi", "task-lstm", "action-lstm", "hsmm", "trial-lstm"]
    figure = example_trial_figure(task, truth, dict.fromkeys(methods, truth), task.step_actions[truth], 25.0, "t")
    *panels, actions = figure.axes
    figure.canvas.draw()
    assert len({round(ax.get_position().x0, 3) for ax in panels}) == 2
    width, height = figure.get_size_inches()
    assert width <= 8 and height <= 12  # one column of eight 19-step panels was 19.8 in
    # Step names on the left column only, times under the last row: its scale is not the input panel's.
    named = [any(t.get_visible() for t in ax.get_yticklabels()) for ax in panels]
    timed = [any(t.get_visible() and t.get_text() for t in ax.get_xticklabels()) for ax in panels]
    assert named == [True, False] * 4 and timed == [False] * 6 + [True, True]


def test_a_tiny_run_renders_every_figure_and_labels_synthetic_trials(tmp_path):
    from stagetrack.config import load_config
    from stagetrack.experiments import run_benchmark
    from stagetrack.run_folder import write_run

    config = load_config(None, methods=["baseline", "hmm-viterbi"], tasks=["lack_side_table"], noise=[0.0, 0.3],
                         seeds=2, split_seeds=2, synthetic_trials=4, n_jobs=1, out=tmp_path / "run")
    folder = write_run(run_benchmark(config, progress=False), config, "stagetrack bench noise ...")
    figures = sorted(str(p.relative_to(folder)) for p in folder.rglob("*.png"))
    assert figures == [
        f"{kind}/synthetic_lack_side_table__{condition}.png" for kind in ("confusion", "examples") for condition in ("0.0", "0.3")
    ] + ["f1_vs_noise.png"]
    assert all(_is_png(folder / name) for name in figures)
    report = (folder / "report.md").read_text()
    assert report.startswith("# stagetrack benchmark: simulated noisy input on synthetic trials\n\n> **Synthetic trials.**")
    assert all(f"![{name}]({name})" in report for name in figures)
    table = (folder / "table.md").read_text()
    assert "Lack Side Table (synthetic) Acc" in table and "Lack Side Table Acc" not in table


def test_titles_name_the_noise_level_or_the_recognizer():
    from stagetrack.reports.tables import condition_title

    assert condition_title("0.3", noise=True) == "noise 0.3"
    assert condition_title("stgcn", noise=False) == "recognizer stgcn"
