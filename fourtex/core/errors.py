"""The one error type fourtex raises for bad input."""


class FourtexError(Exception):
    """Bad input or a failed stage: the message names the file or key and the reason.

    Parameters
    ----------
    message : str
        What went wrong.
    path : str, optional
        The file (or scene key path) concerned; prefixed to the message.
    """

    def __init__(self, message: str, path: str | None = None):
        self.path = None if path is None else str(path)
        self.reason = message
        super().__init__(f"{self.path}: {message}" if self.path else message)
