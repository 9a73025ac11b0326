"""The ``sixdtg`` command line: thin click commands over the library, one module per command group.

:mod:`~sixdtg.cli.app` holds the ``sixdtg`` group and :mod:`~sixdtg.cli.group` its error handling (a
:class:`sixdtg.errors.SixdtgError` or an OS error is one ``Error: ...`` line, exit 2). The commands:
:mod:`~sixdtg.cli.assets` (``assets build|info|sample-grasps``), :mod:`~sixdtg.cli.data` (``build-scenes``,
``render``, ``build``, ``info``), :mod:`~sixdtg.cli.export` (``export``), :mod:`~sixdtg.cli.score` (``validate``, ``score``, ``leaderboard``,
``brackets``), :mod:`~sixdtg.cli.baseline` (``baseline ...``), :mod:`~sixdtg.cli.show` (``show ...``
figures) and :mod:`~sixdtg.cli.pages` (the HTML pages). No click code lives outside this package.
"""

from sixdtg.cli import assets, baseline, data, export, pages, score, show  # noqa: F401  (each registers its commands)
from sixdtg.cli.app import main

main.add_command(show.show)
pages.register(show.show, score.leaderboard)

__all__ = ["main"]
