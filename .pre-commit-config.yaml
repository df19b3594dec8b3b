# The quick checks CI runs, before each commit: `pip install pre-commit && pre-commit
# install` once (the hooks use the tools of the environment you work in: ruff and mypy
# from `pip install -e '.[test,dev]'`), `pre-commit run --all-files` at any time.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff (lint)
        entry: ruff check
        language: system
        types: [python]
      - id: mypy
        name: mypy (the package, at pyproject.toml's strictness)
        entry: mypy
        language: system
        types: [python]
        pass_filenames: false
      - id: docs-index
        name: the docs index and the API reference list every page and module
        entry: python -m pytest -q tests/test_docs.py
        language: system
        pass_filenames: false
        files: ^(docs/|ase_sheet/|README\.md)
      - id: citation
        name: CITATION.cff is valid
        entry: cffconvert --validate
        language: system
        pass_filenames: false
        files: ^CITATION\.cff$
