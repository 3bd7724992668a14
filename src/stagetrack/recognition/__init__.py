"""Human action recognition from skeletons: the ST-GCN recognizer, its training, prediction and cross-validation."""

from stagetrack.recognition.data import SkeletonTrial, skeleton_trials
from stagetrack.recognition.recognizer import SkeletonRecognizer, frame_scores

__all__ = ["SkeletonRecognizer", "SkeletonTrial", "frame_scores", "skeleton_trials"]
