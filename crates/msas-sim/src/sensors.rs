//! The array's sensors: per-sensor calibration distortion, white noise and quantisation to the
//! counts the firmware sends (thesis Table 2.1 and chapter 3).

use rand::RngExt as _;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use msas_wire::Scales;

use crate::geometry::{inverse, mat_vec, sub, Mat3, Vec3};

/// The two magnetometer families.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Family {
    /// PNI RM3100.
    Pni,
    /// Kionix KMX62.
    Kmx,
}

impl Family {
    /// White noise of one sample, µT (the "noise level" of thesis Table 2.1, taken as 1 σ).
    pub fn noise_ut(self) -> f64 {
        match self {
            Family::Pni => 0.020,
            Family::Kmx => 0.500,
        }
    }

    /// Largest calibration offset, µT (thesis chapter 3: ±4.6 µT PNI, ±112 µT KMX in norm).
    pub fn max_offset_ut(self) -> f64 {
        match self {
            Family::Pni => 5.0,
            Family::Kmx => 110.0,
        }
    }

    /// Counts of the firmware's output, µT per count, as the array configuration states them
    /// (CONTRACT §4).
    pub fn ut_per_count(self, scales: &Scales) -> f64 {
        match self {
            Family::Pni => scales.pni_mag_ut_per_count,
            Family::Kmx => scales.kmx_mag_ut_per_count,
        }
    }

    /// The largest count the frame can carry.
    pub fn max_count(self) -> f64 {
        match self {
            Family::Pni => 8_388_607.0,
            Family::Kmx => 32_767.0,
        }
    }
}

/// One magnetometer: what it reports for a true field.
#[derive(Debug, Clone, PartialEq)]
pub struct Sensor {
    /// Family.
    pub family: Family,
    /// The calibration that undoes the distortion: m_real = A·m_sensor + b.
    pub a: Mat3,
    /// Offset of that calibration, µT.
    pub b: Vec3,
    /// The size of one count of its output, µT.
    pub ut_per_count: f64,
    a_inverse: Mat3,
}

impl Sensor {
    /// A sensor with a random distortion: A within ±0.05 of identity, offsets uniform within
    /// the family's range; its counts are `ut_per_count` µT.
    pub fn random(family: Family, ut_per_count: f64, rng: &mut ChaCha8Rng) -> Self {
        loop {
            let mut a = [[0.0; 3]; 3];
            for (i, row) in a.iter_mut().enumerate() {
                for (j, v) in row.iter_mut().enumerate() {
                    *v = f64::from(u8::from(i == j)) + rng.random_range(-0.05..0.05);
                }
            }
            let m = family.max_offset_ut() / 3f64.sqrt();
            let b = [
                rng.random_range(-m..m),
                rng.random_range(-m..m),
                rng.random_range(-m..m),
            ];
            if let Some(s) = Sensor::new(family, ut_per_count, a, b) {
                return s;
            }
        }
    }

    /// A sensor with the given calibration and count size; `None` if A is singular.
    pub fn new(family: Family, ut_per_count: f64, a: Mat3, b: Vec3) -> Option<Self> {
        Some(Sensor {
            family,
            a,
            b,
            ut_per_count,
            a_inverse: inverse(&a)?,
        })
    }

    /// What the sensor would read without noise, µT: A⁻¹(m_real − b).
    pub fn distorted_ut(&self, real_ut: Vec3) -> Vec3 {
        mat_vec(&self.a_inverse, sub(real_ut, self.b))
    }

    /// The counts the sensor sends for a true field: distorted, noisy, quantised, clamped.
    pub fn measure_counts(&self, real_ut: Vec3, rng: &mut ChaCha8Rng) -> [i32; 3] {
        let m = self.distorted_ut(real_ut);
        let max = self.family.max_count();
        m.map(|v| {
            let z: f64 = rng.sample(StandardNormal);
            let noisy = v + self.family.noise_ut() * z;
            (noisy / self.ut_per_count).round().clamp(-max - 1.0, max) as i32
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn distortions_stay_within_the_thesis_ranges() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for family in [Family::Pni, Family::Kmx] {
            for _ in 0..50 {
                let s = Sensor::random(family, family.ut_per_count(&Scales::default()), &mut rng);
                for (i, row) in s.a.iter().enumerate() {
                    for (j, v) in row.iter().enumerate() {
                        let ideal = f64::from(u8::from(i == j));
                        assert!((v - ideal).abs() <= 0.05);
                    }
                }
                assert!(crate::geometry::norm(s.b) <= family.max_offset_ut() + 1e-9);
                // Applying the calibration to the noise-free reading gives the truth back.
                let real = [20.0, -3.0, -44.0];
                let back = crate::geometry::add(mat_vec(&s.a, s.distorted_ut(real)), s.b);
                assert!(crate::geometry::norm(sub(back, real)) < 1e-9);
            }
        }
    }
}
