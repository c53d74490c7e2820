"""The learning stage (paper III-B, III-D): an LSTM-Q policy trained on simulated RRT transfers.

``train(recipe, out)`` runs it (``evoplan train``); ``LearnedPolicy.load(run_dir)`` reads the result
for the evaluation.
"""

from evoplan_cli.learning.env import ACTION_SCALES, PREVIEW_NAMES, feature_names
from evoplan_cli.learning.policy import MODEL_FILE, GreedyController, LearnedPolicy
from evoplan_cli.learning.train import train

__all__ = ["ACTION_SCALES", "MODEL_FILE", "PREVIEW_NAMES", "GreedyController", "LearnedPolicy", "feature_names", "train"]
