"""The operator's side of the MULLAYA HIL bridge: episodes, safety, navigation, guidance, logs, PILCO, CLI."""

__version__ = "0.1.0"
