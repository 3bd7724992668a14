"""The command line: a bad option value is one line naming the flag, with exit status 2; --help shows defaults."""

import re

import pytest
from typer.testing import CliRunner

from stagetrack.cli import app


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


def test_a_bad_config_file_names_the_file_and_field(tmp_path):
    path = tmp_path / "bench.yaml"
    path.write_text("seeds: 0\ncolour: red\n")
    result = run("bench", "noise", "--config", path, "--out", tmp_path)
    assert result.exit_code == 2
    assert result.output.strip() == (
        f"error: {path}: seeds must be ≥ 1 (got 0); {path}: colour: unknown option (expected some of "
        + result.output.split("(expected some of ")[1].strip()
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
    result = CliRunner().invoke(app, [*command, "--help"], terminal_width=200)
    assert result.exit_code == 0
    text = re.sub(r"\s+", " ", result.output)
    for flag, default in defaults.items():
        assert re.search(rf"{re.escape(flag)}\b.*?\[default: \(?{re.escape(default)}", text), (flag, default)
    # Every option but --help says its default (or is required).
    options = [line for line in result.output.splitlines() if re.match(r"\W*--[a-z]", line.strip("│ "))]
    for i, line in enumerate(options):
        flag = re.search(r"--[a-z-]+", line).group()
        if flag != "--help":
            block = result.output.split(flag, 1)[1].split("\n--", 1)[0]
            assert "default" in block or "required" in block, flag
