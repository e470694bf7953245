# pre-commit install: ruff lint (with fixes) and ruff format on the files of each commit, and
# the mypy type check of the packages.
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.7  # the ruff version CI installs (pyproject: dev extra)
    hooks:
      - id: ruff-check
        args: [--fix]
      - id: ruff-format
  - repo: local
    hooks:
      - id: mypy
        name: mypy
        entry: mypy  # the mypy version CI installs (pyproject: test extra); settings in [tool.mypy]
        language: system
        types: [python]
        pass_filenames: false  # checks the packages named in [tool.mypy], as CI does
