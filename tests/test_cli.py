"""The command line: a bad option value is one line naming the flag, with exit status 2; --help shows defaults."""

import re
from importlib import metadata
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from stagetrack.cli import app
from stagetrack.config import BenchConfig


def run(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["bench", "noise", "--noise", "0,abc"], "error: --noise: 'abc' is not a number"),
        (["bench", "noise", "--noise", "0,1.5"], "error: --noise: noise levels must lie in [0, 1], got 1.5"),
        (["bench", "noise", "--jobs", "0"], "error: --jobs must be ≥ 1 (got 0)"),
        (["bench", "noise", "--split-seeds", "0"], "error: --split-seeds must be ≥ 1 (got 0)"),
        (["bench", "noise", "--seeds", "x"], "error: --seeds must be a valid integer"),
        (["bench", "noise", "--split", "bogus"], "error: --split must be 'random' or 'file' (got 'bogus')"),
        (["bench", "har", "--soft", "--outside-classes", "keep"], "error: --outside-classes must be 'drop' or 'null' (got 'keep')"),
        (["bench", "noise", "--methods", "baseline,magic"], "error: --methods: unknown method(s) magic; expected"),
        (["bench", "har", "--data", "/no/such/folder"], "error: --data: folder /no/such/folder does not exist"),
        (["data", "inspect", "--data", "/no/such/folder"], "error: --data: folder /no/such/folder does not exist"),
        (["reproduce", "--jobs", "-1"], "error: --jobs must be ≥ 1 (got -1)"),
        (["bench", "noise", "--nois", "0.1"], "error: No such option: --nois"),
        (["train"], "error: Missing option '--method'"),
        (["train", "--method", "baseline"], "error: --method: 'baseline' is not a network tracker (expected one of task-lstm,"),
        (["bench", "noise", "--methods", ","], "error: --methods: no method given; expected some of baseline,"),
        (["bench", "noise", "--methods", "baseline,hmm,baseline"], "error: --methods: baseline named more than once"),
        (["bench", "noise", "--methods", "hsmm[bogus=1]"],
         "error: --methods: method 'hsmm[bogus=1]': unexpected keyword argument 'bogus'; hsmm takes durations, evidence,"),
        (["bench", "noise", "--methods", "baseline[x=1]"],
         "error: --methods: method 'baseline[x=1]': unexpected keyword argument 'x'; baseline takes none"),
        (["bench", "noise", "--methods", "hsmm[lag_s=1"],
         "error: --methods: unknown method(s) hsmm[lag_s=1 (its bracket is not closed); expected"),
        (["bench", "har"], "error: bench har needs --data DIR (or data: in --config)"),
        (["train", "--method", "task-lstm", "--seed", "-1"], "error: --seed must be greater than or equal to 0"),
        (["replay", "--synthetic", "lack_side_table", "--seed", "-1"], "error: --seed must be greater than or equal to 0"),
        (["har", "train", "--data", ".", "--seed", "-1"], "error: --seed must be greater than or equal to 0"),
        (["bench", "noise", "--methods", "task-lstm[lr=-1]"], "error: --methods: task-lstm: parameter 'lr' must be a number > 0, got -1"),
        (["bench", "noise", "--methods", "hsmm[temper=2]"], "error: --methods: hsmm: parameter 'temper' must be a number in (0, 1], got 2"),
        (["bench", "noise", "--tasks", "bogus"], "error: --tasks: unknown task 'bogus'; expected one of"),
        (["har", "train", "--data", "/no/such/folder"], "error: --data: folder /no/such/folder does not exist"),
        (["har", "crossval", "--data", "/no/such/folder"], "error: --data: folder /no/such/folder does not exist"),
        (["har", "predict", "--data", "/no/such/folder", "--model", "x.pt"], "error: --data: folder /no/such/folder does not exist"),
        (["har", "train", "--data", ".", "--layout", "bogus"], "error: --layout: unknown skeleton layout 'bogus': expected one of"),
        (["har", "train", "--data", ".", "--tasks", "bogus"], "error: --tasks: unknown task 'bogus'; expected one of"),
        (["har", "train", "--data", ".", "--pose-root", "/no/such/folder"], "error: --pose-root: folder /no/such/folder does not exist"),
        (["replay", "--data", "/no/such/folder", "--trial", "x"], "error: --data: folder /no/such/folder does not exist"),
        (["replay", "--synthetic", "lack_side_table", "--noise", "2"], "error: --noise must be a noise level in [0, 1] (got 2)"),
        (["replay", "--synthetic", "lack_side_table", "--noise", "nan"], "error: --noise must be a noise level in [0, 1] (got nan)"),
        (["replay", "--synthetic", "bogus"], "error: --synthetic: no synthetic profile for task 'bogus': expected one of"),
        (["serve", "--stations", "a", "--method", "bogus", "--task", "lack_side_table"], "error: --method: unknown method 'bogus'"),
        (["serve", "--stations", "a", "--method", "baseline", "--task", "lack_side_table", "--train-data", "/no/such/folder"],
         "error: --train-data: folder /no/such/folder does not exist"),
    ],
)
def test_a_bad_option_value_is_one_line_naming_the_flag(args, message, tmp_path):
    result = run(*args, *(["--out", tmp_path] if args[0] == "bench" else []))
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(message), result.output


def test_an_unreachable_scheduler_is_one_line_after_the_synthetic_note_and_before_any_fitting(tmp_path):
    pytest.importorskip("distributed", reason="the dask extra is not installed")
    result = run("bench", "noise", "--scheduler", "bogus", "--out", tmp_path)
    assert result.exit_code == 2, result.output
    note, error = result.output.strip().splitlines()
    assert note.startswith("Synthetic trials") and error.startswith("error: --scheduler bogus: cannot reach a Dask scheduler")


def test_a_file_that_is_not_a_folder_is_named_so(tmp_path):
    path = tmp_path / "file.txt"
    path.write_text("x")
    result = run("bench", "noise", "--data", path)
    assert result.exit_code == 2 and result.output.strip() == f"error: --data: {path} is not a folder"


def test_a_config_file_not_utf8_or_with_a_negative_seed_is_one_line(tmp_path):
    path = tmp_path / "bench.yaml"
    path.write_bytes(b"seeds: 1\n# caf\xe9\n")
    result = run("bench", "noise", "--config", path, "--out", tmp_path)
    assert result.exit_code == 2 and result.output.strip() == f"error: {path}: not UTF-8 text (byte 14)"
    path.with_name("synthetic.yaml").write_text("synthetic_seed: -5\n")
    result = run("bench", "noise", "--config", path.with_name("synthetic.yaml"), "--out", tmp_path)
    assert result.exit_code == 2 and result.output.strip().endswith("synthetic.yaml: synthetic_seed must be ≥ 0 (got -5)")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("kind: har\n", "kind: set by the command (bench noise, bench har), not by a configuration file"),
        ("seeds: [1\nnoise: 0\n", "not valid YAML: line 2, column 6: expected ',' or ']', but got ':'"),
        ("seeds: true\n", "seeds must be a valid integer (got True)"),
        ("tasks: []\n", "tasks must hold at least 1 value (got none)"),
        ("methods: [baseline]\nmethod_params: {hsmm: {lag_s: 1}}\n",
         "method_params names hsmm, not among the run's methods (baseline)"),
        ("methods: [hsmm]\nmethod_params: {hsmm: {bogus: 1}}\n", "method 'hsmm': unexpected keyword argument 'bogus'; hsmm takes"),
    ],
)
def test_a_config_value_that_would_be_ignored_or_misread_is_an_error(tmp_path, text, message):
    path = tmp_path / "bench.yaml"
    path.write_text(text)
    result = run("bench", "noise", "--config", path, "--out", tmp_path)
    assert result.exit_code == 2 and result.output.startswith(f"error: {path}") and message in result.output, result.output
    assert result.output.count("\n") == 1


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("jobs: 2\n", "jobs: unknown option, did you mean n_jobs? (expected some of"),
        ("split-seeds: 2\n", "split-seeds: unknown option, did you mean split_seeds? (expected some of"),
        ("seed: 2\n", "seed: unknown option, did you mean seeds? (expected some of"),
        ("methods: baseline\n", "methods must be a list, e.g. [baseline] (got 'baseline')"),
        ("noise: 0.1\n", "noise must be a list, e.g. [0.1] (got 0.1)"),
        ("data: /no/such/folder\n", "data: folder /no/such/folder does not exist"),
    ],
)
def test_a_config_mistake_names_the_file_and_field_and_says_what_was_meant(tmp_path, text, message):
    path = tmp_path / "bench.yaml"
    path.write_text(text)
    result = run("bench", "noise", "--config", path, "--out", tmp_path)
    assert result.exit_code == 2 and result.output.startswith(f"error: {path}: {message}"), result.output


def test_a_bad_config_file_names_the_file_and_field(tmp_path):
    path = tmp_path / "bench.yaml"
    path.write_text("seeds: 0\ncolour: red\n")
    result = run("bench", "noise", "--config", path, "--out", tmp_path)
    assert result.exit_code == 2
    options = ", ".join(BenchConfig.model_fields)
    assert result.output.strip() == (
        f"error: {path}: seeds must be ≥ 1 (got 0); {path}: colour: unknown option (expected some of {options})"
    )


@pytest.mark.parametrize(
    ("command", "defaults"),
    [
        (["bench", "noise"], {"--data": "synthetic trials", "--noise": "0.0,0.1,0.2,0.3,0.5", "--seeds": "3; 1 on synthetic trials",
                              "--split-seeds": "1", "--split": "random", "--models": "runs/models",
                              "--jobs": "all cores", "--methods": "all installed", "--tasks": "all"}),
        (["bench", "noise"], {"--out": "(runs/noise; runs/synthetic-noise without --data)]"}),
        (["bench", "har"], {"--predictions": "stgcn", "--soft": "--top1", "--models": "runs/models", "--data": "(none)]",
                            "--outside-classes": "drop", "--out": "(runs/har-<predictions>)]"}),
        (["reproduce"], {"--out": "runs/reproduce", "--models": "runs/models", "--split-seeds": "1"}),
        (["train"], {"--seed": "0", "--models": "runs/models"}),
        (["data", "calibrate"], {"--out": "print it"}),
        (["har", "predict"], {"--trials": "(all)]", "--name": "(stgcn-<layout>, the checkpoint's layout)]"}),
    ],
)
def test_help_shows_every_default(command, defaults):
    helps = option_help(command)
    for flag, default in defaults.items():
        assert re.search(rf"\[default: \(?{re.escape(default)}", helps[flag]), (flag, default, helps[flag])


def leaf_commands(group=None, path=()):
    """Every command of the CLI that does something (not a group), as its words: ["bench", "noise"], ..."""
    group = group or typer.main.get_command(app)
    for name, command in group.commands.items():
        if hasattr(command, "commands"):
            yield from leaf_commands(command, (*path, name))
        else:
            yield [*path, name]


@pytest.mark.parametrize("command", list(leaf_commands()), ids=" ".join)
def test_every_option_of_every_command_shows_its_default_or_that_it_is_required(command):
    helps = option_help(command)
    click_command = typer.main.get_command(app)
    for word in command:
        click_command = click_command.commands[word]
    flags = {param.opts[0] for param in click_command.params if param.param_type_name == "option"}
    assert set(helps) - {"--help"} == flags, "the help parser missed an option"
    for flag, text in helps.items():
        if flag != "--help":
            assert re.search(r"\[default: [^\]]+\]|\[required\]", text), (flag, text)
            assert not re.search(r"\(default\b|default:? [a-z0-9]+\)", text.split("[default:")[0]), (flag, text)


@pytest.mark.parametrize("command", [[], *leaf_commands(), ["bench"], ["data"], ["tasks"], ["har"]], ids=" ".join)
def test_help_reads_plainly_without_restructuredtext_markup(command):
    result = CliRunner().invoke(app, [*command, "--help"])
    assert result.exit_code == 0 and "``" not in result.output, result.output


@pytest.mark.parametrize("command", list(leaf_commands()), ids=" ".join)
def test_help_paragraphs_are_single_lines_that_the_terminal_wraps(command):
    click_command = typer.main.get_command(app)
    for word in command:
        click_command = click_command.commands[word]
    # Rich keeps a docstring's line breaks, so a paragraph broken in the source is broken mid-sentence on screen.
    broken = [p for p in (click_command.help or "").split("\n\n") if "\n" in p.strip()]
    assert not broken, broken


def test_version_prints_the_installed_version():
    result = run("--version")
    assert result.exit_code == 0 and result.output == f"stagetrack {metadata.version('stagetrack')}\n"


def test_an_unknown_command_is_one_line():
    result = run("bogus")
    assert result.exit_code == 2 and result.output.strip().splitlines() == ["error: No such command 'bogus'."]


@pytest.mark.parametrize(
    ("args", "flag"),
    [
        (["bench", "noise", "--methods", "baseline", "--noise", "0", "--out", "{bad}"], "--out"),
        (["bench", "noise", "--methods", "task-lstm", "--noise", "0", "--out", "{tmp}/run", "--models", "{bad}"], "--models"),
        (["bench", "har", "--data", "{tmp}", "--methods", "baseline", "--out", "{bad}"], "--out"),
        (["reproduce", "--methods", "baseline", "--out", "{bad}"], "--out"),
        (["train", "--method", "task-lstm", "--models", "{bad}"], "--models"),
        (["har", "train", "--data", "{tmp}", "--out", "{bad}"], "--out"),
        (["har", "predict", "--data", "{tmp}", "--model", "{tmp}/none.pt", "--out", "{bad}"], "--out"),
        (["har", "crossval", "--data", "{tmp}", "--out", "{bad}"], "--out"),
    ],
)
def test_an_output_path_that_cannot_be_written_is_one_line_before_any_work(tmp_path, args, flag):
    file = tmp_path / "afile"
    file.write_text("x")
    for bad in (file, file / "below"):
        result = run(*[a.format(tmp=tmp_path, bad=bad) for a in args])
        # reproduce names the folder of its first run, below --out.
        problem = rf"({re.escape(str(file))} is a file; expected a folder|cannot create folder {re.escape(str(bad))}\S*: {re.escape(str(file))} is a file)"
        assert result.exit_code == 2 and re.fullmatch(rf"error: {flag}: {problem}\n", result.output), result.output


def test_a_bad_option_is_reported_before_any_output_folder_is_made(tmp_path):
    result = run("reproduce", "--jobs", "0", "--out", tmp_path / "run")
    assert result.exit_code == 2 and not (tmp_path / "run").exists(), result.output


def test_calibrate_checks_its_output_file_before_reading_the_data(tmp_path):
    file = tmp_path / "afile"
    file.write_text("x")
    for out, problem in [(file / "x.json", f"{file} is a file; expected a folder"), (tmp_path, f"{tmp_path} is a folder; expected a file name")]:
        result = run("data", "calibrate", "--data", tmp_path, "--out", out)
        assert result.exit_code == 2 and result.output == f"error: --out: {problem}\n", result.output


def test_a_run_folder_named_in_the_config_file_is_checked_before_the_run(tmp_path):
    (tmp_path / "afile").write_text("x")
    path = tmp_path / "bench.yaml"
    path.write_text(f"out: {tmp_path / 'afile'}\nmethods: [baseline]\n")
    result = run("bench", "noise", "--config", path)
    assert result.exit_code == 2 and result.output == f"error: {path}: out: {tmp_path / 'afile'} is a file; expected a folder\n"


def test_an_output_folder_is_created_up_front(tmp_path):
    out = tmp_path / "new" / "predictions"
    result = run("har", "predict", "--data", tmp_path, "--model", tmp_path / "none.pt", "--out", out)
    assert out.is_dir(), result.output


def test_tasks_show_prints_the_actions_and_the_steps():
    result = run("tasks", "show", "lack_side_table")
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert lines[0] == "lack_side_table (Lack Side Table), 25 fps"
    assert lines[1:5] == ["  action 0 (class 0): NA", "  action 1 (class 7): flip table", "  action 2 (class 21): pick up leg",
                          "  action 3 (class 31): spin leg"]
    assert lines[5] == "  step 0: NA" and lines[-1] == "  step 10: NA"


def test_the_end_of_reproduce_prints_its_commands_unbroken(tmp_path):
    path = tmp_path / "quick.yaml"
    path.write_text("noise: [0]\n")
    result = run("reproduce", "--methods", "baseline", "--config", path, "--out", tmp_path / "run")
    assert result.exit_code == 0, result.output
    assert "`stagetrack reproduce --data DIR` runs it on IKEA ASM with DIR/ikea_asm/predictions/stgcn.json." in result.output


def option_help(command: list[str]) -> dict[str, str]:
    """Each option's own text in ``command --help`` (its lines of the options box, joined): flag -> text."""
    result = CliRunner().invoke(app, [*command, "--help"])
    assert result.exit_code == 0, result.output
    helps: dict[str, str] = {}
    flag = None
    for line in result.output.splitlines():
        if not line.lstrip().startswith("│"):
            flag = None  # outside a box (its top and bottom edges included)
            continue
        inside = line.strip().strip("│")
        body = inside.strip()
        # An option's first line begins at the box's edge; its help wraps onto indented lines.
        start = re.match(r"\s{1,4}(?:\*\s+)?(--[a-z][a-z-]*)", inside)
        if start:
            flag = start.group(1)
            helps[flag] = body
        elif flag is not None:
            helps[flag] += " " + body
    assert helps, result.output
    return {flag: re.sub(r"\s+", " ", text) for flag, text in helps.items()}


@pytest.mark.parametrize(("predictions", "out"), [("stgcn", "runs/synthetic-har-stgcn"), ("predictions/ours/", "runs/synthetic-har-ours")])
def test_a_recognizer_run_folder_is_named_by_the_recognizer_not_its_path(predictions, out):
    assert BenchConfig(kind="har", predictions=predictions).out == Path(out)


def test_reproduce_on_the_real_data_finds_the_folder_once_for_both_benchmarks(shared_data, tmp_path, monkeypatch):
    import stagetrack.datasets.folder as folder

    found = []
    monkeypatch.setattr(folder, "find_ikea_folder", lambda path, real=folder.find_ikea_folder: found.append(path) or real(path))
    result = run("reproduce", "--data", shared_data, "--methods", "baseline", "--split-seeds", "1", "--out", tmp_path, "--jobs", "1")
    assert result.exit_code == 0, result.output
    assert (tmp_path / "noise" / "results.csv").is_file() and (tmp_path / "har-stgcn" / "results.csv").is_file()
    assert found == [shared_data]
