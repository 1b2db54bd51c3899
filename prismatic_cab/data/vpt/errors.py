"""One error type for unusable recordings; its message always names the file (and line)."""


class RecordingError(ValueError):
    def __init__(self, path, message: str, line: int | None = None) -> None:
        where = f"{path}:{line + 1}" if line is not None else str(path)
        super().__init__(f"{where}: {message}")
        self.path, self.line = str(path), line
