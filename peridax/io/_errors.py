"""The error of the results files and folders (shared by the writer, the lock and the readers)."""


class ResultsError(RuntimeError):
    """A results file or folder that cannot be used; the message names the file and what is wrong."""
