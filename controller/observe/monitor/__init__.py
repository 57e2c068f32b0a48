"""Read-only views of running cells over Zenoh: a state model fed by bus messages
(:mod:`controller.observe.monitor.model`), the bus side that feeds it (:mod:`controller.observe.monitor.feed`)
and a rich renderer (:mod:`controller.observe.monitor.view`). The model needs no terminal and no bus.
"""

from controller.observe.monitor.model import CellModel, MonitorModel

__all__ = ["CellModel", "MonitorModel"]
