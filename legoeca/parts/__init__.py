"""The 72-part LEGO vocabulary with procedural geometry."""

from .catalog import Catalog, Part, UnknownPart, default_catalog
from .specs import ALIASES, SPECS, PartSpec

__all__ = ["ALIASES", "SPECS", "Catalog", "Part", "PartSpec", "UnknownPart", "default_catalog"]
