//! Skin regions and the layer thicknesses that differ between them.
//!
//! Defaults, each from a measurement or a stated assumption:
//! - dermis thickness by ultrasound (Chopra et al. 2015: 0.6–2.0 mm by
//!   site; Meng et al. 2022, forehead 1.17/0.86 mm male/female — 1.2 mm taken);
//! - hypodermis (subcutaneous fat) thickness: forehead ≈ 2 mm, chin ≈ 5 mm, temple ≈ 6 mm
//!   (Iyengar et al. 2018); cheek 6 mm (malar fat pad,
//!   assumed like the temple); periorbital 1.5 mm, nose 1.5 mm and glabella 2.5 mm (thin fat
//!   layers, assumed); perioral 4 mm, jaw 5 mm and neck 4 mm (assumed between chin and cheek).
//!
//! Units: metres.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Region {
    Forehead,
    Glabella,
    Periorbital,
    Nose,
    Cheek,
    Perioral,
    Chin,
    Jaw,
    Neck,
}

impl Region {
    pub const ALL: [Region; 9] = [
        Region::Forehead,
        Region::Glabella,
        Region::Periorbital,
        Region::Nose,
        Region::Cheek,
        Region::Perioral,
        Region::Chin,
        Region::Jaw,
        Region::Neck,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Region::Forehead => "forehead",
            Region::Glabella => "glabella",
            Region::Periorbital => "periorbital",
            Region::Nose => "nose",
            Region::Cheek => "cheek",
            Region::Perioral => "perioral",
            Region::Chin => "chin",
            Region::Jaw => "jaw",
            Region::Neck => "neck",
        }
    }

    pub fn index(self) -> u8 {
        Region::ALL.iter().position(|&r| r == self).unwrap_or(0) as u8
    }

    /// Default dermis (skin) thickness, m.
    pub fn default_dermis_thickness_m(self) -> f64 {
        1e-3 * match self {
            Region::Forehead => 1.2,
            Region::Glabella => 1.3,
            Region::Periorbital => 0.6,
            Region::Nose => 1.5,
            Region::Cheek => 1.4,
            Region::Perioral => 1.5,
            Region::Chin => 1.6,
            Region::Jaw => 1.5,
            Region::Neck => 1.2,
        }
    }

    /// Default hypodermis thickness, m: the rest length of the connective springs.
    pub fn default_hypodermis_thickness_m(self) -> f64 {
        1e-3 * match self {
            Region::Forehead => 2.0,
            Region::Glabella => 2.5,
            Region::Periorbital => 1.5,
            Region::Nose => 1.5,
            Region::Cheek => 6.0,
            Region::Perioral => 4.0,
            Region::Chin => 5.0,
            Region::Jaw => 5.0,
            Region::Neck => 4.0,
        }
    }
}
