"""The 6DTG benchmark: predictions format, validation, metrics, scoring and the leaderboard."""

from sixdtg.benchmark.predictions import ValidationError, read_predictions, write_predictions

__all__ = ["ValidationError", "read_predictions", "write_predictions"]
