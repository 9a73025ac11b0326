# Hooks run with the tools that scripts/setup.sh installs into .venv (the 'dev' extra, pinned in
# constraints.txt): every hook is local, so installing or running them fetches nothing.
#   .venv/bin/pre-commit install              # run them on each commit
#   .venv/bin/pre-commit run --all-files      # run them on the whole tree
# The settings (line length, rules, typed modules) are in pyproject.toml.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types_or: [python, pyi]
        require_serial: true
      - id: ruff-format
        name: ruff format
        entry: .venv/bin/ruff format --force-exclude
        language: system
        types_or: [python, pyi]
        require_serial: true
      - id: mypy
        name: mypy
        # the files listed in [tool.mypy] of pyproject.toml, whichever files the commit touches
        entry: .venv/bin/mypy
        language: system
        types_or: [python, pyi]
        files: ^sixdtg/
        pass_filenames: false
        require_serial: true
