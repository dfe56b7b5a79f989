//! Budget zones: GeoJSON Polygon / MultiPolygon features in the site CRS (easting, northing),
//! named by their `name` property (else `zone-<n>`). A cell belongs to a zone when its centre
//! is inside one of the zone's polygons by the even–odd rule over all rings (so holes work).

use crate::error::ChangeError;
use std::path::Path;

/// One zone.
#[derive(Debug, Clone, PartialEq)]
pub struct Zone {
    /// Name.
    pub name: String,
    /// Polygons, each a list of rings of (easting, northing).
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
}

fn ring(v: &serde_json::Value) -> Option<Vec<[f64; 2]>> {
    v.as_array()?
        .iter()
        .map(|p| {
            let p = p.as_array()?;
            Some([p.first()?.as_f64()?, p.get(1)?.as_f64()?])
        })
        .collect()
}

fn polygon(v: &serde_json::Value) -> Option<Vec<Vec<[f64; 2]>>> {
    v.as_array()?.iter().map(ring).collect()
}

/// Parse a GeoJSON text.
pub fn parse_zones(text: &str, path: &str) -> Result<Vec<Zone>, ChangeError> {
    let err = |m: String| ChangeError::Zones {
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
    let mut out = Vec::new();
    for (k, f) in features.iter().enumerate() {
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
        if out.iter().any(|z: &Zone| z.name == name) {
            return Err(err(format!("zone name `{name}` is used twice")));
        }
        out.push(Zone { name, polygons });
    }
    Ok(out)
}

/// Read a zones file.
pub fn read_zones(path: &Path) -> Result<Vec<Zone>, ChangeError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| ChangeError::Zones {
        path: shown.clone(),
        message: format!("cannot read: {e}"),
    })?;
    parse_zones(&text, &shown)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polygon_with_hole_and_errors() {
        let t = r#"{"type":"FeatureCollection","features":[{"type":"Feature","properties":{"name":"pit"},
          "geometry":{"type":"Polygon","coordinates":[[[0,0],[10,0],[10,10],[0,10],[0,0]],[[4,4],[6,4],[6,6],[4,6],[4,4]]]}}]}"#;
        let z = parse_zones(t, "z.geojson").unwrap();
        assert_eq!(z[0].name, "pit");
        assert!(z[0].contains(1.0, 1.0));
        assert!(!z[0].contains(5.0, 5.0));
        assert!(!z[0].contains(11.0, 5.0));
        let bad = t.replace("Polygon", "LineString");
        let e = parse_zones(&bad, "z.geojson").unwrap_err().to_string();
        assert!(e.contains("LineString"), "{e}");
        assert!(parse_zones("[1,2]", "z").is_err());
    }
}
