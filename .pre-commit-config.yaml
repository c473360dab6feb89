# Local hooks only: each runs the tool of the project's virtual environment (`make lint`
# installs them into .venv), so pre-commit downloads nothing. They check what `make lint` checks.
#   .venv/bin/pre-commit install            # once: run the hooks on every commit
#   .venv/bin/pre-commit run --all-files    # now, on the whole tree
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check --fix
        entry: .venv/bin/ruff check --fix --force-exclude
        language: system
        types_or: [python, pyi]
        require_serial: true
      - id: ruff-format
        name: ruff format
        entry: .venv/bin/ruff format --force-exclude
        language: system
        types_or: [python, pyi]
        require_serial: true
      # mypy runs when a file of simulate/, features/ or detect/ changes, and checks the
      # packages [tool.mypy] lists (pass_filenames: false), like `make lint`.
      - id: mypy
        name: mypy
        entry: .venv/bin/mypy
        language: system
        types_or: [python, pyi]
        files: ^(simulate|features|detect)/
        pass_filenames: false
        require_serial: true
