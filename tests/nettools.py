"""Test helpers for the trackers of the protocol tests, the neural ones above all."""

import numpy as np

#: The trackers whose networks :func:`randomize` redraws.
NEURAL = ("task-lstm", "action-lstm", "trial-lstm")
#: How many times a tracker of the protocol tests must change step on its test input: a check of
#: state, causality or input forms on a tracker that never changes step would pass whatever it did.
MIN_STEP_CHANGES = 5


def randomize(tracker, scale: float = 3.0) -> None:
    """Draw every weight of a fitted network anew, seeded, from N(0, scale²), so that its step follows its input.

    Trained for a moment, the networks give one step on every frame (their hidden state saturates),
    so that their step says nothing of what the protocol tests check; with large random weights it
    changes many times on a toy trial. For tests of the protocol only, never of accuracy.
    """
    import torch

    generator = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for parameter in tracker.model_.parameters():
            parameter.copy_(torch.randn(parameter.shape, generator=generator) * scale)
    tracker._use(tracker.model_)


def assert_changes_step(tracker, observations) -> None:
    """Fail unless ``tracker`` changes step at least :data:`MIN_STEP_CHANGES` times on ``observations``."""
    changes = (np.diff(tracker.predict(observations)) != 0).sum()
    assert changes >= MIN_STEP_CHANGES, f"{tracker.name} changes step {changes} times: the checks below would see nothing"
