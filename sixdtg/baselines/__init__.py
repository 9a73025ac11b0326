"""Baseline methods of the paper's Table 3; each writes a benchmark predictions file."""
