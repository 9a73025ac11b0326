"""Pictures of sixdtg datasets and results: PNG figures (:mod:`sixdtg.viz.figures`, ``sixdtg show``)."""
