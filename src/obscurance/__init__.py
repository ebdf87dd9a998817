"""obscurance: obscurance relief shading for DEM GeoTIFFs."""

__version__ = "0.1.0"
