"""The ``codesign`` command line (``app``: the executable and its exit codes).

- ``reproduction``: ``run``, ``report``, ``evaluate``, ``train``, ``pareto``;
- ``lab``: ``codesign lab ablate|nested|compare``, the research tools beside a finished run;
- ``watch``: ``progress``, ``render``, ``ui``, ``serve``, ``config``;
- ``options``: the options and choices the commands share; ``inputs``: each command's input checks, which only
  read; ``runner``: claiming the output folder, building the flow and running it under the interrupt handlers.
"""
