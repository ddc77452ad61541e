"""hexplan: gait planning for six-legged robots on rough terrain."""

from hexplan.errors import HexplanError

__version__ = "0.1.0"

__all__ = ["HexplanError", "__version__"]
