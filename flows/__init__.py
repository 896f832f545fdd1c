"""Prefect flows composing the tasks into the paper's pipeline (Fig. 1), and the ``codesign`` CLI."""
