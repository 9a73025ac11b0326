"""Pictures of sixdtg datasets and results (``sixdtg show``): the 3-D PNG figures
(:mod:`sixdtg.viz.figures` and :mod:`sixdtg.viz.tolerance_figure`, drawn offscreen by
:mod:`sixdtg.viz.offscreen` from what :mod:`sixdtg.viz.figure_data` reads), the charts
(:mod:`sixdtg.viz.charts`), their 2-D drawing kit (:mod:`sixdtg.viz.draw`), the interactive 3-D pages
(:mod:`sixdtg.viz.scene_pages`), the leaderboard page (:mod:`sixdtg.viz.leaderboard_page`) and the one
palette they share (:mod:`sixdtg.viz.palette`)."""
