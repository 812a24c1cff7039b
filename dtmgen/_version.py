"""Version of dtmgen; recorded in the header of every generated module."""

__version__ = "0.1.0"
