"""Errors a user can fix; CLIs print them without a traceback and exit non-zero."""


class UserError(Exception):
    """Bad input from the user (a path, a config value, a file format): the message says what."""
