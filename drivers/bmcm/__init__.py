"""bmcm USB-AD16f driver over LIBAD4 (ctypes): :mod:`.libad` (boundary), :mod:`.device`,
:mod:`.scan` (hardware-timed inputs), :mod:`.output` (software-timed outputs),
:mod:`.backend` (``create``)."""
