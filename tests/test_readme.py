"""The README's promises: its Python example runs anywhere, its quick start names the Makefile
targets, and every table and figure it quotes is what benchmarks/readme_tables.py writes from the
run folders kept in docs/runs/."""

import importlib.util
import json
import re
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
SPEC = importlib.util.spec_from_file_location("readme_tables", ROOT / "benchmarks" / "readme_tables.py")
readme_tables = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(readme_tables)


def section(title: str) -> str:
    return re.search(rf"\n## {re.escape(title)}\n(.*?)(?=\n## |\Z)", README.read_text(), re.S).group(1)


def test_python_example_runs_from_any_folder_and_maps_class_ids_to_action_indices(tmp_path, monkeypatch, capsys):
    example = re.search(r"```python\n(.*?)```", README.read_text(), re.S).group(1)
    monkeypatch.chdir(tmp_path)
    names: dict = {}
    exec(compile(example, "README.md", "exec"), names)
    task, tracker, trial = names["task"], names["tracker"], names["trials"][12]
    assert capsys.readouterr().out == task.step_name(names["step"]) + "\n"
    # Fed the mapped class ids, the tracker ends where the trial's own action indices take it.
    assert names["step"] == tracker.predict(trial.actions)[-1]
    assert not np.array_equal(names["class_ids"], trial.actions)  # the ids are not the indices themselves


def test_hsmm_example_runs_from_the_project_root_and_reports_the_time_left(shared_data, tmp_path, monkeypatch, capsys):
    example = re.search(r"```python\n(.*?)```", section("hsmm: duration-aware tracking with the time left"), re.S).group(1)
    # Its data path is relative to the project's root; the model it saves goes to a scratch folder.
    example = example.replace('"../shared/data', f'"{shared_data}')
    monkeypatch.chdir(tmp_path)
    names: dict = {}
    exec(compile(example, "README.md", "exec"), names)
    estimate = names["tracker"].estimate()
    assert capsys.readouterr().out == f"{estimate}\n"
    assert estimate.step < names["fitted"].task.n_steps - 1 and estimate.step_remaining_s > 0
    assert len(estimate.step_starts_s) == names["fitted"].task.n_steps - 1 - estimate.step
    trial = names["trials"][12]
    assert np.array_equal(names["same"].predict(trial.actions), names["tracker"].predict(trial.actions))
    assert names["steps"].shape == (5000,)


def test_quick_start_is_two_make_targets_that_exist():
    quick = re.search(r"```bash\n(.*?)```", section("Quick start"), re.S).group(1)
    commands = [line.split("#")[0].strip() for line in quick.splitlines() if line.strip()]
    assert commands == ["make reproduce", "make test"]
    makefile = (ROOT / "Makefile").read_text()
    assert "\nreproduce: setup" in makefile and "\ntest: setup" in makefile
    assert "make test" in (ROOT / ".ci" / "run").read_text()


def _regions():
    return readme_tables.regions(README.read_text())


def _needs_data(spec: str) -> bool:
    return spec.startswith("inspect ")


@pytest.mark.parametrize("spec", [m.group("spec") for m in _regions()])
def test_every_generated_region_equals_what_its_runs_give(spec, request):
    if _needs_data(spec):
        request.getfixturevalue("shared_data")
    body = next(m.group("body") for m in _regions() if m.group("spec") == spec)
    assert body == readme_tables.render(spec, ROOT), f"rerun: python benchmarks/readme_tables.py update ({spec})"


def test_kept_runs_are_small_and_every_one_is_quoted():
    quoted = {part for m in _regions() for part in m.group("spec").split() if part.startswith("docs/runs/")}
    kept = {str(p.relative_to(ROOT)) for p in (ROOT / "docs" / "runs").iterdir() if p.is_dir()}
    assert kept == quoted
    for run in kept:
        files = {p.name for p in (ROOT / run).iterdir()}
        assert set(readme_tables.KEPT) <= files <= {*readme_tables.KEPT, *readme_tables.KEPT_IF_PRESENT}, run


def test_every_table_with_figures_is_generated():
    text = README.read_text()
    outside = readme_tables.REGION.sub("", text).splitlines()
    numeric = [line for line in outside if re.fullmatch(r"\|(\s*:?-+:?\s*\|)+", line) and "-:" in line]
    assert numeric == [], "a table with right-aligned (numeric) columns is written by hand"


def test_prose_quotes_only_numbers_of_the_generated_tables():
    """Outside its tables, the README cites a decimal number only if a generated table holds it.

    Not results, and so left out: the paper's numbers ("paper 83.3 / 82.0"), code and commands
    (in backticks or code blocks), Python versions, and the hand-written tables of settings (the
    numeric tables are generated: see the test above).
    """
    text = README.read_text()
    tables = "".join(m.group("body") for m in _regions())
    prose = re.sub(r"```.*?```", "", readme_tables.REGION.sub("", text), flags=re.S)
    prose = re.sub(r"`[^`\n]*`|^\|.*$|Python [≥ ]*\d+\.\d+", "", prose, flags=re.M)
    # A number may end a sentence ("56.4."), but is not one part of a version or a longer number.
    cited = [(m.start(), m.group()) for m in re.finditer(r"(?<![\w.])\d+\.\d+(?!\w|\.\d)", prose)]
    ours = [number for start, number in cited if not re.search(r"paper [\d.\s/%]*$", prose[:start])]
    assert ours, "the prose cites none of the tables' figures"
    unknown = [number for number in ours if not re.search(rf"(?<![\d.]){re.escape(number)}(?!\d)", tables)]
    assert unknown == [], f"numbers in the prose that no generated table holds: {unknown}"


def test_readme_tables_renders_a_kept_run_as_its_command_and_table():
    spec = next(m.group("spec") for m in _regions() if m.group("spec").startswith("paper "))
    run = ROOT / spec.split()[1]
    text = readme_tables.render(spec, ROOT)
    assert text.startswith(f"```bash\n{readme_tables.read_meta(run)['command']}\n```\n")
    assert text.count("\n| ") >= len(readme_tables.read_results(run)["condition"].unique())


def test_keep_copies_only_the_small_files_and_check_finds_a_stale_region(tmp_path, per_trial_run):
    kept = readme_tables.keep(per_trial_run, "tiny", tmp_path)
    assert sorted(p.name for p in kept.iterdir()) == sorted(readme_tables.KEPT)
    readme = tmp_path / "README.md"
    readme.write_text("Intro.\n\n<!-- generated: paper docs/runs/tiny -->\nstale\n<!-- end generated -->\n\nEnd.\n")
    assert readme_tables.main(["check", str(readme)]) == 1
    assert readme_tables.main(["update", str(readme)]) == 0
    text = readme.read_text()
    assert text.startswith("Intro.\n\n<!-- generated: paper docs/runs/tiny -->\n```bash\nstagetrack bench noise")
    assert "| 0.0 | baseline |" in text and text.endswith("<!-- end generated -->\n\nEnd.\n")
    assert readme_tables.main(["check", str(readme)]) == 0


@pytest.fixture
def per_trial_run(tmp_path):
    from stagetrack.config import load_config
    from stagetrack.experiments import run_benchmark
    from stagetrack.reports import summarise

    config = load_config(None, methods=["baseline"], tasks=["lack_side_table"], noise=[0.0], synthetic_trials=3, n_jobs=1)
    result = run_benchmark(config, progress=False)
    run = tmp_path / "run"
    run.mkdir()
    summarise(result.per_trial).to_csv(run / "results.csv", index=False)
    result.per_trial.to_csv(run / "per_trial.csv", index=False)  # not kept
    (run / "config.json").write_text(json.dumps({"command": "stagetrack bench noise --methods baseline"}))
    return run


@pytest.fixture(scope="module")
def hsmm_run(tmp_path_factory):
    """A tiny synthetic run of a paper method, the offline reference, hsmm and a variant, written as a run folder."""
    from stagetrack.config import load_config
    from stagetrack.experiments import run_benchmark
    from stagetrack.run_folder import RunStart, write_run

    out = tmp_path_factory.mktemp("runs") / "hsmm"
    config = load_config(
        None, methods=["baseline", "hmm-viterbi", "hsmm", "hsmm[skips=false]"], noise=[0.0, 0.3], seeds=1,
        tasks=["lack_side_table", "lack_tv_bench"], synthetic_trials=5, n_jobs=1, out=out,
    )
    # A start two seconds back with a load no host reports: the reading kept must be this one.
    started = RunStart(time.monotonic() - 2.0, 12.5)
    return write_run(run_benchmark(config, progress=False), config, "stagetrack bench noise --tiny", started)


def test_timing_gives_the_load_at_the_start_of_a_run_and_as_its_folder_was_written(hsmm_run):
    timing = readme_tables.read_meta(hsmm_run)["timing"]
    assert timing["load_average_1min_at_start"] == 12.5 and timing["elapsed_s"] >= 2.0
    row = readme_tables.timing(hsmm_run.parent, [hsmm_run.name]).splitlines()[2]
    at_end = "–" if timing["load_average_1min"] is None else f"{timing['load_average_1min']:.1f}"
    assert row.endswith(f"| 12.5 / {at_end} |")
    # A run kept before the start was read has only the load as its folder was written.
    older = hsmm_run.parent / "older"
    shutil.copytree(hsmm_run, older)
    meta = readme_tables.read_meta(older)
    del meta["timing"]["load_average_1min_at_start"]
    meta["timing"]["load_average_1min"] = 2.94
    (older / "config.json").write_text(json.dumps(meta))
    assert readme_tables.timing(hsmm_run.parent, ["older"]).splitlines()[2].endswith("| – / 2.9 |")


def test_versus_gives_the_error_ratio_against_the_best_online_paper_method(hsmm_run):
    text = readme_tables.versus(hsmm_run.parent, ["IKEA-like (synthetic)", hsmm_run.name, "--methods", "hsmm"])
    frame = readme_tables.paper_table_frame(readme_tables.read_results(hsmm_run)).set_index(["condition", "method"])
    f1 = frame["IKEA-like (synthetic) F1"]
    row = next(line for line in text.splitlines() if line.startswith("| noise 0.3 |")).split(" | ")
    best, ours = f1[("0.3", "baseline")], f1[("0.3", "hsmm")]
    assert row[1] == f"baseline {best:.1f}" and row[2].strip("*") == f"{ours:.1f}"
    assert row[3] == f"{(100 - ours) / (100 - best):.2f}" and row[4].rstrip(" |") == f"{f1[('0.3', 'hmm-viterbi')]:.1f}"


def test_ablations_and_forecasts_render_every_variant_and_forecasting_method(hsmm_run):
    ablations = readme_tables.ablations(hsmm_run.parent, ["Average", "hsmm", hsmm_run.name])
    assert ablations.splitlines()[0] == "| Variant | noise 0.0 | noise 0.3 |"
    assert [line.split(" | ")[0] for line in ablations.splitlines()[2:]] == ["| `hsmm`", "| `hsmm[skips=false]`"]
    forecasts = readme_tables.forecasts(hsmm_run.parent, ["IKEA-like (synthetic)", hsmm_run.name])
    assert {line.split(" | ")[1] for line in forecasts.splitlines()[2:]} == {"hsmm", "hsmm[skips=false]"}


def test_inputs_lists_every_method_but_the_variants_with_a_column_per_condition(hsmm_run):
    text = readme_tables.inputs(hsmm_run.parent, ["Average", hsmm_run.name])
    f1 = readme_tables.paper_table_frame(readme_tables.read_results(hsmm_run)).set_index(["condition", "method"])["Average F1"]
    lines = text.splitlines()
    assert lines[0] == "| Method | noise 0.0 | noise 0.3 |"
    assert [line.split(" | ")[0] for line in lines[2:]] == ["| baseline", "| hmm-viterbi (offline)", "| hsmm"]
    assert lines[-1] == f"| hsmm | {f1[('0.0', 'hsmm')]:.1f} | {f1[('0.3', 'hsmm')]:.1f} |"


def test_table_prints_a_scripts_measurements_with_its_command(tmp_path):
    from stagetrack.run_folder import write_measurements

    write_measurements(tmp_path / "m", [{"method": "hsmm", "frames/s": 12345.6, "share (%)": 0.25}], "python benchmarks/x.py")
    assert readme_tables.table(tmp_path, ["m"]) == (
        "```bash\npython benchmarks/x.py\n```\n\n| method | frames/s | share (%) |\n| --- | ---: | ---: |\n| hsmm | 12,346 | 0.25 |\n"
    )
