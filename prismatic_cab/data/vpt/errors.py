"""One error type for unusable recordings; its message always names the file (and line).

It survives pickling, so a ``--strict`` failure inside a ``--workers N`` process pool reaches the
command line as the same one-line error instead of a ``TypeError`` from unpickling.
"""


class RecordingError(ValueError):
    def __init__(self, path, message: str, line: int | None = None) -> None:
        where = f"{path}:{line + 1}" if line is not None else str(path)
        super().__init__(f"{where}: {message}")
        self.path, self.message, self.line = str(path), message, line

    def __reduce__(self):
        return type(self), (self.path, self.message, self.line)
