"""Recording a cell's bus streams in Foxglove's formats: MCAP files and a live bridge.

:mod:`.topics` (the topics and their JSON schemas), :mod:`.logger` (bus -> Foxglove channels),
:mod:`.recorder` (into an MCAP file; also a process of its own), :mod:`.process` (the
recorder process ``cell run`` starts), :mod:`.reader` (reading a recording back),
:mod:`.bridge` (a WebSocket server for the Foxglove app).
"""
