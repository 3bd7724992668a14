"""Forecast and ablation report pieces, and a whole run with hsmm variants on synthetic trials."""

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from stagetrack.cli import app
from stagetrack.cli.common import csv_list
from stagetrack.config import load_config
from stagetrack.errors import DataError
from stagetrack.reports.forecasts import ablation_table, lag_variants
from stagetrack.trackers import parse_method

METHODS = "baseline,hmm-viterbi,hsmm,hsmm[lag_s=0.5],hsmm[lag_s=1],hsmm[durations=geometric,skips=false]"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("hsmm-run")
    config = out / "small.yaml"
    config.write_text("synthetic_trials: 12\n")
    result = CliRunner().invoke(app, ["bench", "noise", "--config", str(config), "--methods", METHODS,
                                      "--tasks", "lack_side_table", "--noise", "0,0.3", "--seeds", "1",
                                      "--out", str(out / "run"), "--jobs", "1"])
    assert result.exit_code == 0, result.output
    return out / "run"


def test_method_variants_parse_and_survive_the_command_line():
    assert parse_method("hsmm[lag_s=0.5, skips=false]") == ("hsmm", {"lag_s": 0.5, "skips": False})
    assert parse_method("baseline") == ("baseline", {})
    assert csv_list(METHODS)[-1] == "hsmm[durations=geometric,skips=false]"
    assert load_config(None, methods=csv_list(METHODS)).methods == csv_list(METHODS)
    with pytest.raises(DataError, match="unknown method 'magic'"):
        parse_method("magic[x=1]")
    with pytest.raises(DataError, match=r"--methods: unknown method\(s\) hsmm\["):
        load_config(None, methods=["hsmm[", "baseline"])


def test_a_run_with_hsmm_variants_writes_forecasts_ablations_and_the_lag_curve(run):
    for name in ("forecasts.md", "forecasts.csv", "ablations.md", "errors.md", "reliability.png", "f1_vs_lag.png"):
        assert (run / name).stat().st_size > 0, name
    report = (run / "report.md").read_text()
    assert "## Time left and calibration" in report and "## hsmm ablations (F1)" in report
    forecasts = pd.read_csv(run / "forecasts.csv")
    online = forecasts[forecasts["method"] == "hsmm"]
    assert (online["step_left_mae_s"] > 0).all() and online["ece"].between(0, 100).all()
    # Lagged variants report no forecasts, and tables treat them as not online.
    lagged = forecasts[forecasts["method"] == "hsmm[lag_s=1]"]
    assert lagged["step_left_mae_s"].isna().all() and not lagged["online"].any()
    table = (run / "table.md").read_text()
    assert "hsmm[lag_s=1] (offline)" in table and "| hsmm |" in table


def test_the_ablation_table_compares_every_variant_with_the_full_model(run):
    summary = pd.read_csv(run / "results.csv")
    assert lag_variants(summary) == {"hsmm": 0.0, "hsmm[lag_s=0.5]": 0.5, "hsmm[lag_s=1]": 1.0}
    table = ablation_table(summary)
    variants = [m for m in csv_list(METHODS) if m.startswith("hsmm[")]
    for condition in (0.0, 0.3):
        f1 = summary[summary["condition"] == condition].set_index("method")["f1"]
        # One task: its column and the average are the same number.
        assert f"| hsmm | {f1['hsmm']:.1f} | {f1['hsmm']:.1f} |  |" in table
        for variant in variants:
            assert f"| {variant} | {f1[variant]:.1f} | {f1[variant]:.1f} | {f1[variant] - f1['hsmm']:+.1f} |" in table, variant
    assert table.count("\n") == 1 + 2 * (1 + len(variants))  # header, rule, and a row per method and condition
    assert ablation_table(summary[summary["method"] == "baseline"]) is None


def test_per_trial_scores_carry_the_forecast_columns(run):
    per_trial = pd.read_csv(run / "per_trial.csv")
    assert per_trial.loc[per_trial["method"] == "baseline", ["step_left_mae_s", "ece"]].isna().all().all()
    hsmm = per_trial[per_trial["method"] == "hsmm"]
    assert np.isfinite(hsmm[["step_left_mae_s", "task_left_mae_s", "ece"]].to_numpy()).all()


def test_the_error_table_names_the_weakest_steps_and_confusions():
    from stagetrack.reports.errors import error_table
    from stagetrack.task import load_task

    task = load_task("lack_side_table")
    matrix = np.diag(np.full(task.n_steps, 10.0))
    matrix[4, 6] = 10.0  # step 4 reported as step 6 half the time: the tracker ran ahead
    table = error_table({("lack_side_table", "0.3", "hsmm"): matrix}, {task.name: task}, "hsmm")
    row = table.splitlines()[2]
    assert "| Lack Side Table | 0.3 | 0.0 / 8.3 |" in row
    assert "4: spin leg (67)" in row and "4 → 6: 50 %" in row
    assert error_table({}, {}, "hsmm") is None


def test_the_error_table_ranks_confusions_by_the_share_it_shows_and_leaves_out_negligible_ones():
    from stagetrack.reports.errors import error_table
    from stagetrack.task import load_task

    task = load_task("lack_side_table")
    matrix = np.diag(np.full(task.n_steps, 1000.0))
    matrix[2, 3] = 100.0  # more frames, but 9 % of step 2's
    matrix[5, 4] = 50.0  # fewer frames, 33 % of step 5's (its diagonal is lowered below)
    matrix[5, 5] = 100.0
    matrix[7, 8] = 1.0  # 0.1 %: not worth a place
    cell = error_table({("lack_side_table", "0.3", "hsmm"): matrix}, {task.name: task}, "hsmm").splitlines()[2].split(" | ")[-1]
    assert cell == "5 → 4: 33 %, 2 → 3: 9 % |"


def test_reliability_panels_wrap_to_rows_that_fit_a_page():
    from stagetrack.reports.forecasts import reliability_figure
    from stagetrack.reports.plots import PAGE_WIDTH

    # Per bin: frames, frames where the step is right, summed confidence.
    bins = np.array([[10.0, 4.0, 4.5], [30.0, 25.0, 26.0]])
    conditions = ["0.0", "0.1", "0.2", "0.3", "0.5"]
    calibration = {("lack_side_table", c, m): bins for c in conditions for m in ("hmm", "hsmm")}
    figure = reliability_figure(calibration, noise=True, title="t")
    figure.draw_without_rendering()
    shown = [ax for ax in figure.axes if ax.get_visible()]
    assert [ax.get_title() for ax in shown] == [f"noise {c}" for c in conditions]
    assert len({round(ax.get_position().y0, 3) for ax in shown}) == 2
    assert figure.get_size_inches()[0] <= PAGE_WIDTH


def test_the_lag_curve_of_four_tasks_and_their_average_wraps_to_two_rows_that_fit_a_page():
    from stagetrack.reports.forecasts import f1_vs_lag_figure
    from stagetrack.reports.plots import PAGE_WIDTH

    tasks = ["ha4m_gear_train", "lack_coffee_table", "lack_side_table", "lack_tv_bench"]
    methods = {"hsmm": 0.0, "hsmm[lag_s=1]": 1.0, "hmm-viterbi": None}
    summary = pd.DataFrame(
        [{"task": t, "condition": "0.3", "noise": 0.3, "method": m, "f1": 80.0 + (lag or 0)} for t in tasks for m, lag in methods.items()]
    )
    figure = f1_vs_lag_figure(summary, noise=True)
    figure.draw_without_rendering()
    shown = [ax for ax in figure.axes if ax.get_visible()]
    assert [ax.get_title() for ax in shown][-1] == "Average over tasks" and len(shown) == 5
    assert len({round(ax.get_position().y0, 3) for ax in shown}) == 2
    assert figure.get_size_inches()[0] <= PAGE_WIDTH
