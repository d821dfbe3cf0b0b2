"""Exceptions shared by the low-level helpers."""


class SteerCommonError(Exception):
    """Base class for errors raised by ``steer_common``."""


class DatasetIOError(SteerCommonError):
    """A dataset on disk is missing, incomplete or malformed."""
