"""``python -m sixdtg`` runs the command line."""

from sixdtg.cli import main

main()
