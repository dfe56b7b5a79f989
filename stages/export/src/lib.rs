//! # seachange-export
//!
//! Products users open in their own tools, written beside every bathymetry GeoTIFF of a run
//! (same output folder, `<product>_<method>.<ext>`) by one site node, `export[site]`:
//!
//! * **BAG** ([`bag`]): the Bathymetric Attributed Grid (ONS/IHO 1.6, HDF5) through GDAL's BAG
//!   driver — band 1 elevation (m, positive up), band 2 uncertainty (the GeoTIFF's band 4,
//!   1-σ), nodata 10⁶, the site CRS as WKT, and metadata naming the site, surface, method,
//!   software version and survey date (first ping, UTC).
//! * **Hillshade** ([`hillshade`]): GDAL's `gdaldem hillshade` (Horn's gradient
//!   ∂z/∂x = ((z₃ + 2z₆ + z₉) − (z₁ + 2z₄ + z₇)) / 8Δ; shade = 255·(sin a·cos s + cos a·sin s·cos(φ − θ))
//!   for light altitude a and azimuth φ, slope s and aspect θ), byte GeoTIFF, 0 = no data.
//! * **Contours** ([`contours`], [`gpkg`]): marching squares on the cell centres — a crossing
//!   between corner values a and b at t = (L − a)/(b − a), saddles by the mean of the four
//!   corners, no line through a square with a gap — chained into polylines and written to a
//!   GeoPackage `contours` layer with `elevation_m`.
//! * **Trajectories** ([`trajectory`]): every session's track of every navigation method as a
//!   GeoPackage line in the site CRS (`sessions/<s>/trajectory_<method>.gpkg`).
//! * **QGIS project** ([`qgis`], [`project`]): `site.qgs` at the root of the output folder with
//!   every surface (bathymetry ramp over its hillshade, contours, uncertainty, consistency) and
//!   change map (diverging ramp centred on 0, significance palette), paths relative to the
//!   project so the folder can be moved.
//!
//! Reproducibility: every product but the BAG is byte-identical between runs (the GeoPackage
//! timestamp is pinned); libhdf5 stamps object times into BAG files, so two BAGs of the same
//! surface have the same bands and metadata but not the same bytes.

pub mod bag;
pub mod contours;
pub mod date;
pub mod error;
pub mod gpkg;
pub mod hillshade;
pub mod link_layers;
pub mod links;
pub mod params;
pub mod products;
pub mod project;
pub mod qgis;
pub mod qgis_layers;
pub mod raster;
pub mod stage;
pub mod trajectory;

pub use error::ExportError;
pub use stage::ExportStage;
