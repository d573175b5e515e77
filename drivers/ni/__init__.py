"""NI-DAQmx backend through the ``nidaqmx`` package: :mod:`.errors` (NI codes -> project
exceptions), :mod:`.streams` (synchronized AI/AO streams), :mod:`.backend` (``create``)."""
