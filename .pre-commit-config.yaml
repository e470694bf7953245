# pre-commit install: ruff lint (with fixes) and ruff format on the files of each commit.
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.7  # the ruff version CI installs (pyproject: dev extra)
    hooks:
      - id: ruff-check
        args: [--fix]
      - id: ruff-format
