"""Errors a user can cause, reported at the edge in one sentence with exit code 2."""


class BoidlabError(Exception):
    """A mistake in what the user asked for (a bad value, a missing or malformed file).

    The command-line program prints the message as one sentence and exits with
    code 2, without a traceback. Anything else that goes wrong is a bug.
    """


class ConfigError(BoidlabError, ValueError):
    """A configuration field holds a value outside what it accepts."""


class TrainingDiverged(BoidlabError, ArithmeticError):
    """Training made the learner's weights, its TD errors or its rewards non-finite."""
