# pre-commit (https://pre-commit.com): `pre-commit install` once, then ruff checks each commit
# with the project's ament rules (ruff.toml). A local hook: it runs the ruff that
# requirements.txt pins (the venv's, or any on PATH), so nothing is downloaded.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff (ament_flake8 + ament_pep257 rules)
        entry: ruff check --config ruff.toml
        language: system
        types: [python]
        require_serial: true
