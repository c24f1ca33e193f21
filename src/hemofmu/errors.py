"""The one error type for bad user input: it names the file and the key."""


class InputError(Exception):
    """Bad input in a model, parameter or scenario file (or an API argument)."""

    def __init__(self, source: str, key: str, message: str) -> None:
        super().__init__(f"{source}: {key}: {message}")
        self.source = source
        self.key = key
        self.message = message
