"""The 6DTG benchmark: the submission formats, their validation, the ground truth, the metrics, the two
tracks' scoring and the leaderboard."""

from sixdtg.benchmark.predictions import read_predictions, write_predictions
from sixdtg.problems import ValidationError

__all__ = ["ValidationError", "read_predictions", "write_predictions"]
