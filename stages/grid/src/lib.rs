//! Bathymetric gridding, self-consistency and GeoTIFF export.
