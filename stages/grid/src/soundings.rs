//! Georeferenced soundings in the site NED frame (structure of arrays).

use crate::GridError;

/// Soundings in the site's local NED frame with a vertical 1-σ and a submap id each.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Soundings {
    /// North, m (site NED frame).
    pub north_m: Vec<f64>,
    /// East, m (site NED frame).
    pub east_m: Vec<f64>,
    /// Down = depth below the vertical datum, m.
    pub down_m: Vec<f64>,
    /// Vertical 1-σ of the sounding, m.
    pub sigma_m: Vec<f32>,
    /// Submap id of the sounding (any u32; only equality matters).
    pub submap: Vec<u32>,
}

impl Soundings {
    /// Number of soundings.
    pub fn len(&self) -> usize {
        self.north_m.len()
    }

    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.north_m.is_empty()
    }

    /// Append one sounding.
    pub fn push(&mut self, ned_m: [f64; 3], sigma_m: f32, submap: u32) {
        self.north_m.push(ned_m[0]);
        self.east_m.push(ned_m[1]);
        self.down_m.push(ned_m[2]);
        self.sigma_m.push(sigma_m);
        self.submap.push(submap);
    }

    /// Append all soundings of `other` (e.g. another session of the same epoch).
    pub fn append(&mut self, mut other: Soundings) {
        self.north_m.append(&mut other.north_m);
        self.east_m.append(&mut other.east_m);
        self.down_m.append(&mut other.down_m);
        self.sigma_m.append(&mut other.sigma_m);
        self.submap.append(&mut other.submap);
    }

    /// Check that all columns have the same length.
    pub fn check(&self) -> Result<(), GridError> {
        let n = self.north_m.len();
        let lens = [
            ("east_m", self.east_m.len()),
            ("down_m", self.down_m.len()),
            ("sigma_m", self.sigma_m.len()),
            ("submap", self.submap.len()),
        ];
        for (name, l) in lens {
            if l != n {
                return Err(GridError::Input(format!(
                    "soundings: column `{name}` has {l} values but north_m has {n}"
                )));
            }
        }
        Ok(())
    }

    /// Horizontal extent of the finite soundings `[min_n, min_e, max_n, max_e]`, `None` if there
    /// are none.
    pub fn extent(&self) -> Option<[f64; 4]> {
        let mut ext = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        let mut any = false;
        for ((&n, &e), &d) in self.north_m.iter().zip(&self.east_m).zip(&self.down_m) {
            if n.is_finite() && e.is_finite() && d.is_finite() {
                any = true;
                ext[0] = ext[0].min(n);
                ext[1] = ext[1].min(e);
                ext[2] = ext[2].max(n);
                ext[3] = ext[3].max(e);
            }
        }
        any.then_some(ext)
    }
}
