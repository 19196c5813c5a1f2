"""Scripts-side helpers kept importable from a checkout: ``from agents.baseline import BaselinePolicy``."""
