"""Exceptions shared across modules, importable without MuJoCo (the CLI imports them first)."""


class Interrupted(Exception):
    """Raised (e.g. by a SIGTERM handler) to stop a run cleanly."""

    def __init__(self, signal_name: str = "SIGINT"):
        super().__init__(signal_name)
        self.signal_name = signal_name


class VideoError(Exception):
    """No OpenGL backend works (the message says what to install), or rendering failed."""
