//! User zones: GeoJSON Polygon / MultiPolygon features (change budgets per zone, areas the
//! merge keeps out of the alignment), named by their `name` property (else `zone-<n>`). A
//! point belongs to a zone when it is inside one of the zone's polygons by the even–odd rule
//! over all rings (so holes work).
//!
//! Coordinates are in the site CRS (easting, northing) or in WGS84 (longitude, latitude),
//! decided by the file's `crs` member (`EPSG:4326`, `CRS84`, or the site's own EPSG code);
//! without one, a file whose every coordinate is a valid longitude/latitude is WGS84 (as
//! RFC 7946 requires), any other is in the site CRS (projected coordinates of a site are
//! hundreds of kilometres, so the two cannot be confused in practice).

use std::path::Path;

/// A zones file that cannot be used: what is wrong, with the file.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct ZonesError {
    /// The file.
    pub path: String,
    /// What is wrong and what to do.
    pub message: String,
}

/// One zone.
#[derive(Debug, Clone, PartialEq)]
pub struct Zone {
    /// Name.
    pub name: String,
    /// Polygons, each a list of rings of (x, y): (easting, northing) in the site CRS.
    pub polygons: Vec<Vec<Vec<[f64; 2]>>>,
}

impl Zone {
    /// True when (easting, northing) is inside.
    pub fn contains(&self, e: f64, n: f64) -> bool {
        self.polygons.iter().any(|rings| {
            let mut inside = false;
            for ring in rings {
                let m = ring.len();
                for k in 0..m {
                    let (a, b) = (ring[k], ring[(k + 1) % m]);
                    if (a[1] > n) != (b[1] > n) {
                        let x = a[0] + (n - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
                        if e < x {
                            inside = !inside;
                        }
                    }
                }
            }
            inside
        })
    }

    /// Bounding box `[min_x, min_y, max_x, max_y]`.
    pub fn bbox(&self) -> [f64; 4] {
        let mut b = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        for p in self.polygons.iter().flatten().flatten() {
            b = [
                b[0].min(p[0]),
                b[1].min(p[1]),
                b[2].max(p[0]),
                b[3].max(p[1]),
            ];
        }
        b
    }
}

/// True when (e, n) is inside any of `zones`.
pub fn in_any(zones: &[Zone], e: f64, n: f64) -> bool {
    zones.iter().any(|z| z.contains(e, n))
}

/// The coordinate system of a zones file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ZoneCrs {
    /// The site CRS (easting, northing).
    Site,
    /// WGS84 (longitude, latitude).
    Wgs84,
}

/// A parsed zones file, before conversion to the site CRS.
#[derive(Debug, Clone, PartialEq)]
pub struct Zones {
    /// Coordinate system of the polygons.
    pub crs: ZoneCrs,
    /// The zones, in `crs`.
    pub zones: Vec<Zone>,
}

impl Zones {
    /// The zones in the site CRS; `lonlat_to_site` maps (longitude, latitude) to (easting,
    /// northing) for WGS84 files.
    ///
    /// # Errors
    ///
    /// [`ZonesError`] naming the zone and the point when `lonlat_to_site` cannot convert a
    /// point of a WGS84 file.
    pub fn into_site(
        self,
        path: &str,
        lonlat_to_site: impl Fn(f64, f64) -> Option<(f64, f64)>,
    ) -> Result<Vec<Zone>, ZonesError> {
        if self.crs == ZoneCrs::Site {
            return Ok(self.zones);
        }
        let mut out = self.zones;
        for z in &mut out {
            for p in z.polygons.iter_mut().flatten().flatten() {
                let (e, n) = lonlat_to_site(p[0], p[1]).ok_or_else(|| ZonesError {
                    path: path.to_string(),
                    message: format!(
                        "zone `{}`: point ({}, {}) cannot be converted to the site CRS",
                        z.name, p[0], p[1]
                    ),
                })?;
                *p = [e, n];
            }
        }
        Ok(out)
    }
}

fn ring(v: &serde_json::Value) -> Option<Vec<[f64; 2]>> {
    v.as_array()?
        .iter()
        .map(|p| {
            let p = p.as_array()?;
            let (x, y) = (p.first()?.as_f64()?, p.get(1)?.as_f64()?);
            (x.is_finite() && y.is_finite()).then_some([x, y])
        })
        .collect()
}

fn polygon(v: &serde_json::Value) -> Option<Vec<Vec<[f64; 2]>>> {
    v.as_array()?.iter().map(ring).collect()
}

/// The EPSG code in a CRS name (`EPSG:32615`, `urn:ogc:def:crs:EPSG::32615`), or 4326 for
/// `CRS84`.
fn epsg_of(name: &str) -> Option<u32> {
    let upper = name.to_ascii_uppercase();
    if upper.ends_with("CRS84") {
        return Some(4326);
    }
    let at = upper.rfind("EPSG")?;
    upper[at + 4..]
        .trim_start_matches(':')
        .trim_start_matches(':')
        .parse()
        .ok()
}

/// The file's CRS from its `crs` member, or from its coordinates.
fn zone_crs(
    doc: &serde_json::Value,
    zones: &[Zone],
    site_crs: &str,
    err: &dyn Fn(String) -> ZonesError,
) -> Result<ZoneCrs, ZonesError> {
    let named = doc
        .get("crs")
        .and_then(|c| c.get("properties"))
        .and_then(|p| p.get("name"))
        .and_then(|n| n.as_str());
    if let Some(name) = named {
        let code = epsg_of(name);
        return match code {
            Some(4326) => Ok(ZoneCrs::Wgs84),
            Some(c) if epsg_of(site_crs) == Some(c) => Ok(ZoneCrs::Site),
            _ => Err(err(format!(
                "the zones are in `{name}`; give them in EPSG:4326 (longitude, latitude) or in the site CRS {site_crs}"
            ))),
        };
    }
    let lonlat = zones
        .iter()
        .flat_map(|z| z.polygons.iter().flatten().flatten())
        .all(|p| (-180.0..=360.0).contains(&p[0]) && (-90.0..=90.0).contains(&p[1]));
    Ok(if lonlat {
        ZoneCrs::Wgs84
    } else {
        ZoneCrs::Site
    })
}

/// One feature's zone (`k` its index, for messages and the default name).
fn feature_zone(
    f: &serde_json::Value,
    k: usize,
    err: &dyn Fn(String) -> ZonesError,
) -> Result<Zone, ZonesError> {
    let name = f
        .get("properties")
        .and_then(|p| p.get("name"))
        .and_then(|n| n.as_str())
        .map_or_else(|| format!("zone-{}", k + 1), str::to_string);
    let g = f
        .get("geometry")
        .ok_or_else(|| err(format!("feature {} (`{name}`) has no geometry", k + 1)))?;
    let coords = g.get("coordinates").cloned().unwrap_or_default();
    let polygons = match g.get("type").and_then(|t| t.as_str()) {
        Some("Polygon") => polygon(&coords).map(|p| vec![p]),
        Some("MultiPolygon") => coords
            .as_array()
            .and_then(|a| a.iter().map(polygon).collect::<Option<Vec<_>>>()),
        other => {
            return Err(err(format!(
                "feature {} (`{name}`): geometry {other:?} is not a Polygon or MultiPolygon",
                k + 1
            )));
        }
    }
    .ok_or_else(|| {
        err(format!(
            "feature {} (`{name}`): malformed coordinates",
            k + 1
        ))
    })?;
    if polygons.iter().flatten().any(|r| r.len() < 3) {
        return Err(err(format!(
            "feature {} (`{name}`): a ring has fewer than 3 points",
            k + 1
        )));
    }
    Ok(Zone { name, polygons })
}

/// Parse a GeoJSON text (`site_crs` as configured, e.g. `EPSG:32615`).
///
/// # Errors
///
/// [`ZonesError`] naming `path` when the text is not JSON or not a FeatureCollection or
/// Feature; when a feature has no geometry, a geometry other than Polygon or MultiPolygon,
/// malformed coordinates or a ring of fewer than 3 points; when two zones share a name; or when
/// the zones' CRS is neither EPSG:4326 nor the site CRS.
pub fn parse_zones(text: &str, path: &str, site_crs: &str) -> Result<Zones, ZonesError> {
    let err = |m: String| ZonesError {
        path: path.to_string(),
        message: m,
    };
    let doc: serde_json::Value =
        serde_json::from_str(text).map_err(|e| err(format!("not JSON: {e}")))?;
    let features = match doc.get("type").and_then(|t| t.as_str()) {
        Some("FeatureCollection") => doc
            .get("features")
            .and_then(|f| f.as_array())
            .cloned()
            .ok_or_else(|| err("a FeatureCollection needs a `features` array".into()))?,
        Some("Feature") => vec![doc.clone()],
        other => {
            return Err(err(format!(
                "expected a FeatureCollection or Feature, got {other:?}"
            )));
        }
    };
    let mut zones: Vec<Zone> = Vec::new();
    for (k, f) in features.iter().enumerate() {
        let z = feature_zone(f, k, &err)?;
        if zones.iter().any(|o| o.name == z.name) {
            return Err(err(format!("zone name `{}` is used twice", z.name)));
        }
        zones.push(z);
    }
    let crs = zone_crs(&doc, &zones, site_crs, &err)?;
    Ok(Zones { crs, zones })
}

/// Read a zones file.
///
/// # Errors
///
/// [`ZonesError`] when the file cannot be read, and those of [`parse_zones`].
pub fn read_zones(path: &Path, site_crs: &str) -> Result<Zones, ZonesError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| ZonesError {
        path: shown.clone(),
        message: format!("cannot read: {e}"),
    })?;
    parse_zones(&text, &shown, site_crs)
}

#[cfg(test)]
mod tests {
    use super::*;

    const PIT: &str = r#"{"type":"FeatureCollection","features":[{"type":"Feature","properties":{"name":"pit"},
      "geometry":{"type":"Polygon","coordinates":[[[500000,3000000],[500010,3000000],[500010,3000010],[500000,3000010],[500000,3000000]],[[500004,3000004],[500006,3000004],[500006,3000006],[500004,3000006],[500004,3000004]]]}}]}"#;

    #[test]
    fn polygon_with_hole_and_errors() {
        let z = parse_zones(PIT, "z.geojson", "EPSG:32615").unwrap();
        assert_eq!(z.crs, ZoneCrs::Site);
        let z = z.zones;
        assert_eq!(z[0].name, "pit");
        assert!(z[0].contains(500001.0, 3000001.0));
        assert!(!z[0].contains(500005.0, 3000005.0));
        assert!(!z[0].contains(500011.0, 3000005.0));
        assert_eq!(z[0].bbox(), [500000.0, 3000000.0, 500010.0, 3000010.0]);
        let bad = PIT.replace("Polygon", "LineString");
        let e = parse_zones(&bad, "z.geojson", "EPSG:32615")
            .unwrap_err()
            .to_string();
        assert!(e.contains("LineString"), "{e}");
        assert!(parse_zones("[1,2]", "z", "EPSG:32615").is_err());
    }

    #[test]
    fn crs_from_member_or_coordinates() {
        let lonlat = r#"{"type":"Feature","geometry":{"type":"Polygon","coordinates":[[[-93.47,27.52],[-93.46,27.52],[-93.46,27.53],[-93.47,27.52]]]}}"#;
        let z = parse_zones(lonlat, "z", "EPSG:32615").unwrap();
        assert_eq!(z.crs, ZoneCrs::Wgs84);
        let site = z
            .clone()
            .into_site("z", |lon, lat| Some((lon * 10.0, lat * 10.0)))
            .unwrap();
        assert_eq!(site[0].polygons[0][0][0], [-934.7, 275.2]);
        let named = PIT.replacen(
            r#"{"type":"FeatureCollection","#,
            r#"{"type":"FeatureCollection","crs":{"type":"name","properties":{"name":"urn:ogc:def:crs:EPSG::32615"}},"#,
            1,
        );
        assert_eq!(
            parse_zones(&named, "z", "EPSG:32615").unwrap().crs,
            ZoneCrs::Site
        );
        let e = parse_zones(&named, "z", "EPSG:32616")
            .unwrap_err()
            .to_string();
        assert!(e.contains("EPSG:4326") && e.contains("EPSG:32616"), "{e}");
        let crs84 = named.replace(
            "urn:ogc:def:crs:EPSG::32615",
            "urn:ogc:def:crs:OGC:1.3:CRS84",
        );
        assert_eq!(
            parse_zones(&crs84, "z", "EPSG:32615").unwrap().crs,
            ZoneCrs::Wgs84
        );
    }
}
