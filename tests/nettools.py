"""Test helpers for the neural trackers."""

#: The networks whose sharpened outputs change step on a toy trial (action-lstm's chain does not).
SHARPENED = ("task-lstm", "trial-lstm")


def sharpen(tracker) -> None:
    """Scale a barely trained network's output weights, so that its step follows its hidden state.

    Trained for a moment, the networks give one step on every frame, and a check of state,
    causality or input forms would then pass whatever the tracker did; sharpened, they change step.
    """
    import torch

    with torch.no_grad():
        tracker.model_.out.weight.mul_(100.0)
    tracker._use(tracker.model_)
