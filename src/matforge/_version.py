"""matforge's version, in the lowest layer so that every module may record it."""

__version__ = "0.1.0"
