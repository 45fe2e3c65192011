"""Glove input: the take format, sources (files, the P5, UDP), recording and calibration.

Import the submodules directly (``simglove.glove.take``, ``simglove.glove.source``, ...); this
package imports nothing heavy, so ``hid`` is only loaded when a P5 is actually used.
"""
