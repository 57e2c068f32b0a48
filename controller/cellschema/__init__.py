"""Typed blocks of the cell file that are big enough for a module of their own.

:mod:`controller.cellschema.bus` is the ``bus:`` block (the Zenoh session),
:mod:`controller.cellschema.hardware` the ``hardware:`` block with its ``sim:`` physics. The
whole cell is :class:`controller.cellfile.CellSpec`, which uses them.
"""
