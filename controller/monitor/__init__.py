"""Read-only views of running cells over Zenoh: a state model fed by bus messages
(:mod:`controller.monitor.model`), the bus side that feeds it (:mod:`controller.monitor.feed`)
and a rich renderer (:mod:`controller.monitor.view`). The model needs no terminal and no bus.
"""

from controller.monitor.model import CellModel, MonitorModel

__all__ = ["CellModel", "MonitorModel"]
