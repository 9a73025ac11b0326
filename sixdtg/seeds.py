"""The named seed streams: every random draw of the toolkit takes ``default_rng([seed, ..., STREAM])``
with one of these, so that draws of different purposes never share a sequence and adding one changes
no other. The values are part of the benchmark's definition: changing one changes the dataset.

A scene ``i`` draws its placement from ``default_rng([seed, i])`` (no stream); the others are below.
"""

HELD_OUT_STREAM = 104729
"""Which procedural objects of a category are held out (novel): ``[seed, HELD_OUT_STREAM, category]``."""
CAMERA_STREAM = 7001
"""A scene's camera poses: ``[seed, scene, CAMERA_STREAM]``."""
NOISE_STREAM = 7002
"""A view's depth noise: ``[seed, scene, view, NOISE_STREAM]``."""
RESAMPLE_STREAM = 7003
"""A view's point resampling priorities: ``[seed, scene, view, RESAMPLE_STREAM]``."""
VAL_STREAM = 7004
"""Whether a train scene goes to val: ``[seed, scene, VAL_STREAM]`` (so that it changes nothing else)."""
BRACKET_STREAMS = {"ground-truth": 9101, "task-points": 9102, "uniform": 9103, "jitter": 9104}
"""The bracketing rows of the one-stage track (``sixdtg brackets``): ``[seed, triplet, stream]``."""
