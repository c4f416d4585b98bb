//! Scales from sensor counts to physical units (CONTRACT §2, §4).

use serde::{Deserialize, Serialize};

/// Scales from sensor counts to physical units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Scales {
    /// KMX62 magnetometer, µT per count (default 1200/32768).
    pub kmx_mag_ut_per_count: f64,
    /// KMX62 accelerometer, g per count (default 1/16384, ±2 g).
    pub kmx_acc_g_per_count: f64,
    /// PNI RM3100, µT per count (default 1/38, cycle count 100).
    pub pni_mag_ut_per_count: f64,
    /// Value of 1 g in m/s² (default 9.80665).
    pub standard_gravity_mps2: f64,
}

impl Default for Scales {
    /// The datasheet scales: KMX62 ±1200 µT and ±2 g in 16 bits, RM3100 at cycle count 100.
    fn default() -> Self {
        Scales {
            kmx_mag_ut_per_count: 1200.0 / 32768.0,
            kmx_acc_g_per_count: 1.0 / 16384.0,
            pni_mag_ut_per_count: 1.0 / 38.0,
            standard_gravity_mps2: 9.80665,
        }
    }
}
