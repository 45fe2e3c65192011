"""The finger-to-body mapping (paper Sec. 4-5).

Core, pure numpy/scipy:

* :mod:`simglove.mapping.signal`: moving average, Fourier smoothing (global or windowed), on
  :mod:`simglove.mapping.fourier` (design matrix, least squares, period estimate);
  :mod:`simglove.mapping.extrema`: tips and pits.
* :mod:`simglove.mapping.sync`: tip/pit matching, the finger -> joint time warp, half-cycles.
* :mod:`simglove.mapping.curves`: mapping curves y = f(x), Eq. (1) rescaling;
  :mod:`simglove.mapping.online`: the streaming :class:`~simglove.mapping.online.PhaseTracker`.
* :mod:`simglove.mapping.topology`: which finger drives which canonical joint.
"""
