# The checks CI runs first, for contributors: pip install -c constraints.txt -e '.[all]' && pre-commit install.
# Local hooks call the pinned tools of the environment (pre-commit's remote hook repositories are not reachable here,
# and the versions must be the ones constraints.txt holds, not a second copy of them).
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format --check
        entry: ruff format --check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: mypy
        name: mypy (strict, over dsecmod/, as pyproject.toml says)
        entry: mypy
        language: system
        pass_filenames: false
        types: [python]
