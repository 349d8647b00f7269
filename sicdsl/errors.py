"""The base of the errors sicdsl reports to users as one sentence."""


class SicError(Exception):
    """A failure with a cause the user can act on (missing checkpoint, unsatisfiable sampler...)."""
