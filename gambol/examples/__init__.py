"""Worked examples of the docs (docs/controllers.md): each file is the tutorial's code, tested as shipped."""
