"""The package logger."""

import logging

logger = logging.getLogger("vfix")
logger.addHandler(logging.NullHandler())
