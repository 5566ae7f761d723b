"""The rig's own exception types."""


class RigError(Exception):
    """Base class for errors the rig reports to its user."""


class PlantError(RigError):
    """The plant FMU refused a call or returned a bad status."""
