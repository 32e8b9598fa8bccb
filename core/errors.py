"""Exceptions raised by the core, each carrying a one-line message for the user."""

from __future__ import annotations


class FiedlerError(Exception):
    """Base class of every error the core reports to a user.

    ``str(error)`` is a single line that names the file (when there is one)
    and the problem; the command line and the viewer show it as it is.
    """


class ArgumentError(FiedlerError, ValueError):
    """An argument of a library call is of the wrong type or out of its range.

    A level outside the tree, a vertex count above the tree's leaves, a float or a
    string where an integer is needed: the library's counterpart of the command line's
    usage error. It is a ``ValueError`` (as numpy's and trimesh's errors for bad
    arguments are) and a :class:`FiedlerError`.
    """


class MeshError(FiedlerError):
    """A mesh file cannot be read, or its content is not a usable surface."""

    def __init__(self, path: object, problem: str) -> None:
        self.path = None if path is None else str(path)
        self.problem = problem
        text = problem if self.path is None else f"{self.path}: {problem}"
        super().__init__(text.replace("\n", " "))


class TreeFileError(FiedlerError):
    """A tree file is corrupt, foreign or of an unsupported version."""

    def __init__(self, path: object, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}".replace("\n", " "))


class ExportError(FiedlerError):
    """An output file cannot be written."""

    def __init__(self, path: object, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}".replace("\n", " "))


class BuildCancelled(FiedlerError):
    """The tree build was cancelled by the caller between two steps."""

    def __init__(self) -> None:
        super().__init__("the tree build was cancelled")
