"""Exceptions raised by ``sim_scenes``."""


class SceneError(ValueError):
    """A scene, object or task was asked for that does not exist; the message lists the valid ones."""


class PlacementError(SceneError):
    """A seed's random layout found no free spot for an object; another seed usually does."""


class DemonstrationFailed(RuntimeError):
    """A scripted demonstrator could not finish its task (the episode is discarded unless asked for)."""
