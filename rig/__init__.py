"""The rig application: configuration, session runner, recorder, safety, live view, CLI."""

__version__ = "0.1.0"
