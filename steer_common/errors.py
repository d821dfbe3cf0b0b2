"""Exceptions shared by the low-level helpers."""


class SteerCommonError(Exception):
    """Base class for errors raised by ``steer_common``."""


class DatasetIOError(SteerCommonError):
    """A dataset on disk is missing, incomplete or malformed."""


class CheckpointError(SteerCommonError):
    """A checkpoint is missing, incomplete, corrupt, or from an incompatible version.

    The root of every package's checkpoint error (the policy's, the RL learner's), so a caller can catch
    one type whatever wrote the checkpoint.
    """
