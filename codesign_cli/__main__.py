"""``python -m codesign_cli``: the ``codesign`` executable."""

from codesign_cli.app import console_main

console_main()
