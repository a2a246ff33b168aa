# Contributors: `pip install pre-commit && pre-commit install` (or `make hooks`).
# The hooks run the project's own pinned tools from .venv (`make setup` installs them), so a
# commit is checked exactly as `.ci/run` checks it, without fetching hook repositories.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff (lint)
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types: [python]
      - id: mypy
        name: mypy (types of the package)
        entry: .venv/bin/mypy
        language: system
        pass_filenames: false
        files: ^rendspace_photo/
      - id: quick-tests
        name: pytest (quick subset, no slow tests)
        entry: .venv/bin/python -m pytest -q -m "not slow" -x
        language: system
        pass_filenames: false
        stages: [pre-push]
