"""anticipate: behavior-tree furniture arrangement with a person, anticipating human behavior."""
__version__ = "0.1.0"
