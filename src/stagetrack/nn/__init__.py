"""The neural trackers' machinery: networks, training windows, the training loop and checkpoints.

``networks``, ``windows`` and ``training`` import torch; ``store`` does not, so that code which only
names saved models runs without it.
"""
