# `pre-commit install` once; then every commit runs ruff on the staged files. The hook uses the
# ruff of the project's environment (`pip install -e ".[test]"`), so the version is the one
# pyproject.toml's test extra pins, and no hook repository is fetched from the network.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: python -m ruff check --force-exclude
        language: system
        types_or: [python, pyi, jupyter]
        require_serial: true
