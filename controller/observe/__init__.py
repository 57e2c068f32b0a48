"""Observability tools: they read the bus or a run's files and never steer a cell.

``monitor`` (the live view), ``recording`` (run.mcap, the recorder process, the Foxglove
bridge), ``plot`` (F/T of a run with its firings) and ``netpicture`` (a net drawn at a moment
of a run). Everything here works from another machine, against a live cell or a run
directory.
"""
