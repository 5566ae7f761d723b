"""The rig's own exception types."""


class RigError(Exception):
    """Base class for errors the rig reports to its user."""


class FmuBuildError(RigError):
    """The plant FMU could not be generated, compiled or packed."""


class PlantError(RigError):
    """The plant FMU refused a call or returned a bad status."""
