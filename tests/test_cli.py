"""The command line: a bad option value is one line naming the flag, with exit status 2; --help shows defaults."""

import re

import pytest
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
    ],
)
def test_a_bad_option_value_is_one_line_naming_the_flag(args, message, tmp_path):
    result = run(*args, *(["--out", tmp_path] if args[0] == "bench" else []))
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(message), result.output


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
    ],
)
def test_a_config_value_that_would_be_ignored_or_misread_is_an_error(tmp_path, text, message):
    path = tmp_path / "bench.yaml"
    path.write_text(text)
    result = run("bench", "noise", "--config", path, "--out", tmp_path)
    assert result.exit_code == 2 and result.output.startswith(f"error: {path}") and message in result.output, result.output
    assert result.output.count("\n") == 1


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
        (["bench", "har"], {"--predictions": "stgcn", "--soft": "--top1", "--models": "runs/models"}),
        (["reproduce"], {"--out": "runs/reproduce", "--models": "runs/models", "--split-seeds": "1"}),
        (["train"], {"--seed": "0", "--models": "runs/models"}),
        (["data", "calibrate"], {"--out": "print it"}),
    ],
)
def test_help_shows_every_default(command, defaults):
    helps = option_help(command)
    for flag, default in defaults.items():
        assert re.search(rf"\[default: \(?{re.escape(default)}", helps[flag]), (flag, default, helps[flag])
    # Every option but --help says its default (or is required).
    for flag, text in helps.items():
        if flag != "--help":
            assert "[default:" in text or "[required]" in text, (flag, text)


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
        body = line.strip().strip("│").strip()
        start = re.match(r"(?:\*\s+)?(--[a-z][a-z-]*)", body)
        if start:
            flag = start.group(1)
            helps[flag] = body
        elif flag is not None:
            helps[flag] += " " + body
    assert helps, result.output
    return {flag: re.sub(r"\s+", " ", text) for flag, text in helps.items()}
