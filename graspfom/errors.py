"""Exception hierarchy shared by every layer.

Each layer subclasses :class:`GraspFomError` (``sim.exceptions``, ``assets``' ``MeshError``, ...), so a
caller can catch one base class. Bad arguments raise the builtin ``ValueError``/``TypeError`` with a
message that names the input, the value and what is allowed.
"""

from __future__ import annotations


class GraspFomError(Exception):
    """Base class of every error raised on purpose by this project."""


class ConfigError(GraspFomError, ValueError):
    """A configuration field holds a value outside its documented range."""


class CacheError(GraspFomError):
    """A cached or shipped artefact is missing, corrupt or was built from other inputs."""


class PolicyError(GraspFomError, RuntimeError):
    """A policy could not answer an observation (a remote server died, timed out or replied malformed).

    The sweep ends that episode with this message as its reason and goes on with the next one.
    """
