//! The names of things every analysis speaks of: magnetometer families and sensors, the
//! localization methods, axes and sides. Each is an enum, so that a misspelt name is a
//! compile error or a usage error, never a row that silently matches nothing.

use std::fmt;

pub use msas_track::sensors::{Family, SensorId};
use serde::Serialize;

/// A localization method (thesis §4.2 and our additions), in report order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Each sensor alone, L1 distance (thesis "single").
    L1Single,
    /// The median of the sensors' L1 estimates.
    L1Median,
    /// The estimate most sensors' L1 estimates agree on (within the mode tolerance).
    L1Mode,
    /// The grid value most sensors' L1 estimates fall on exactly.
    L1ModeExact,
    /// The minimum of the sum of the sensors' L1 scores.
    L1Joint,
    /// The maximum of the sum of the sensors' cross-correlations.
    XcorrSum,
    /// The sensor with the strongest cross-correlation peak.
    XcorrMax,
    /// The median of the sensors' cross-correlation estimates.
    XcorrMedian,
    /// The mode of the sensors' cross-correlation estimates.
    XcorrMode,
    /// The maximum of the sum of zero-normalised cross-correlations.
    ZnccSum,
    /// The mode of the sensors' ZNCC estimates.
    ZnccMode,
}

impl Method {
    /// Every method, in report order.
    pub const ALL: [Method; 11] = [
        Method::L1Single,
        Method::L1Median,
        Method::L1Mode,
        Method::L1ModeExact,
        Method::L1Joint,
        Method::XcorrSum,
        Method::XcorrMax,
        Method::XcorrMedian,
        Method::XcorrMode,
        Method::ZnccSum,
        Method::ZnccMode,
    ];

    /// The name in result files (`l1-single`, …).
    pub fn name(self) -> &'static str {
        match self {
            Method::L1Single => "l1-single",
            Method::L1Median => "l1-median",
            Method::L1Mode => "l1-mode",
            Method::L1ModeExact => "l1-mode-exact",
            Method::L1Joint => "l1-joint",
            Method::XcorrSum => "xcorr-sum",
            Method::XcorrMax => "xcorr-max",
            Method::XcorrMedian => "xcorr-median",
            Method::XcorrMode => "xcorr-mode",
            Method::ZnccSum => "zncc-sum",
            Method::ZnccMode => "zncc-mode",
        }
    }

    /// The method of a name.
    pub fn parse(name: &str) -> Option<Method> {
        Method::ALL.into_iter().find(|m| m.name() == name)
    }

    /// Whether the estimate fuses every sensor of a family (all but `l1-single`).
    pub fn is_fused(self) -> bool {
        self != Method::L1Single
    }

    /// Whether it is one of the L1 methods.
    pub fn is_l1(self) -> bool {
        matches!(
            self,
            Method::L1Single
                | Method::L1Median
                | Method::L1Mode
                | Method::L1ModeExact
                | Method::L1Joint
        )
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(self.name())
    }
}

impl fmt::Display for Side {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(self.name())
    }
}

/// One axis of a magnetometer's frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    /// Along the track (forward).
    X,
    /// Across the track.
    Y,
    /// Vertical.
    Z,
}

impl Axis {
    /// Its index in `[x, y, z]`.
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }

    /// `x`, `y` or `z`.
    pub fn name(self) -> &'static str {
        match self {
            Axis::X => "x",
            Axis::Y => "y",
            Axis::Z => "z",
        }
    }

    /// The axis of a name, `x`, `y` or `z` (either case).
    pub fn parse(name: &str) -> Option<Axis> {
        match name.to_ascii_lowercase().as_str() {
            "x" => Some(Axis::X),
            "y" => Some(Axis::Y),
            "z" => Some(Axis::Z),
            _ => None,
        }
    }
}

/// A side of the array: element 1's (left) or the last element's (right).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    /// Element 1's side.
    Left,
    /// The last element's side.
    Right,
}

impl Side {
    /// `left` or `right`.
    pub fn name(self) -> &'static str {
        match self {
            Side::Left => "left",
            Side::Right => "right",
        }
    }

    /// The side of the sensor at `index` of `count` across the array (the middle one counts
    /// as left).
    pub fn of(index: usize, count: usize) -> Side {
        if 2 * index + 1 > count {
            Side::Right
        } else {
            Side::Left
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn method_names_are_those_of_the_result_files() {
        let names: Vec<&str> = Method::ALL.iter().map(|m| m.name()).collect();
        assert_eq!(
            names,
            [
                "l1-single",
                "l1-median",
                "l1-mode",
                "l1-mode-exact",
                "l1-joint",
                "xcorr-sum",
                "xcorr-max",
                "xcorr-median",
                "xcorr-mode",
                "zncc-sum",
                "zncc-mode"
            ]
        );
        for m in Method::ALL {
            assert_eq!(Method::parse(m.name()), Some(m));
            assert_eq!(
                serde_json::to_string(&m).unwrap(),
                format!("\"{}\"", m.name())
            );
        }
        assert_eq!(Method::parse("l1_single"), None);
    }

    #[test]
    fn sides_split_the_array_at_its_middle() {
        // Eleven elements: 1-6 left (the middle one too), 7-11 right.
        let sides: Vec<Side> = (0..11).map(|i| Side::of(i, 11)).collect();
        assert!(sides[..6].iter().all(|s| *s == Side::Left));
        assert!(sides[6..].iter().all(|s| *s == Side::Right));
        assert_eq!(serde_json::to_string(&Side::Right).unwrap(), "\"right\"");
    }
}
