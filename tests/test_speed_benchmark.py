"""benchmarks/speed.py on a tiny input: what it writes for the README's speed table."""

import importlib.util
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
SPEC = importlib.util.spec_from_file_location("speed", ROOT / "benchmarks" / "speed.py")
speed = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(speed)


def test_check_share_lies_within_its_range_over_rounds(tmp_path):
    speed.main(["--methods", "baseline", "hmm-viterbi", "--frames", "3000", "--repeats", "3", "--out", str(tmp_path)])
    results = pd.read_csv(tmp_path / "results.csv").set_index(["method", "input"])
    online = results.loc["baseline"]
    assert (online["frames_per_s"] > 0).all() and (online["unchecked_frames_per_s"] > 0).all()
    # The share over all rounds is a time-weighted mean of the single rounds' shares.
    assert (online["check_share_min"] <= online["check_share"] + 1e-12).all()
    assert (online["check_share"] <= online["check_share_max"] + 1e-12).all()
    # An offline tracker has no update to check: no share, rather than a share of zero.
    assert results.loc["hmm-viterbi"][["check_share", "check_share_min", "check_share_max"]].isna().all().all()
