//! The simulated array: 11 elements with a PNI and a KMX each, the Xsens on the IMU element.

use msas_wire::ArrayConfig;
use rand::RngExt as _;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::capture::ElementReading;
use crate::geometry::{Mat3, Vec3};
use crate::sensors::{Family, Sensor};

/// One element's sensors.
#[derive(Debug, Clone)]
pub struct Element {
    /// Element number.
    pub element: u8,
    /// Lateral position on the pole, m (right positive).
    pub lateral_m: f64,
    /// The PNI.
    pub pni: Sensor,
    /// The KMX62.
    pub kmx: Sensor,
}

/// The array's sensors.
#[derive(Debug, Clone)]
pub struct SimArray {
    /// Elements, left to right.
    pub elements: Vec<Element>,
    /// The element with the Xsens.
    pub imu_element: Option<u8>,
}

/// Xsens MTi-1 acceleration noise, m/s² (noise density about 120 µg/√Hz over 100 Hz).
const ACCEL_NOISE_MPS2: f64 = 0.01;

/// The truth of one magnetometer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorTruth {
    /// Calibration matrix, row-major: m_real = A·m_sensor + b.
    #[serde(rename = "A")]
    pub a: Mat3,
    /// Calibration offset, µT.
    pub b: Vec3,
    /// White noise of one sample, µT.
    pub noise_ut: f64,
}

impl SimArray {
    /// The array of a configuration, with random sensor distortions.
    pub fn new(config: &ArrayConfig, rng: &mut ChaCha8Rng) -> Self {
        let elements = (1..=config.elements)
            .map(|element| Element {
                element,
                lateral_m: config.lateral_position_m(element).unwrap_or_default(),
                pni: Sensor::random(Family::Pni, Family::Pni.ut_per_count(&config.scales), rng),
                kmx: Sensor::random(Family::Kmx, Family::Kmx.ut_per_count(&config.scales), rng),
            })
            .collect();
        SimArray {
            elements,
            imu_element: config.imu_element,
        }
    }

    /// Every sensor's truth, keyed `eNN/pni`, `eNN/kmx`.
    pub fn truth(&self) -> std::collections::BTreeMap<String, SensorTruth> {
        let mut out = std::collections::BTreeMap::new();
        for e in &self.elements {
            for (name, s) in [("pni", &e.pni), ("kmx", &e.kmx)] {
                out.insert(
                    format!("e{:02}/{name}", e.element),
                    SensorTruth {
                        a: s.a,
                        b: s.b,
                        noise_ut: s.family.noise_ut(),
                    },
                );
            }
        }
        out
    }

    /// The readings of every element for the true body-frame fields (µT, one per element in
    /// order) and the IMU's specific force (m/s²).
    pub fn read(
        &self,
        field_body_ut: &[Vec3],
        specific_force_mps2: Vec3,
        rng: &mut ChaCha8Rng,
    ) -> Vec<ElementReading> {
        self.read_each(field_body_ut, field_body_ut, specific_force_mps2, rng)
    }

    /// Like [`SimArray::read`], with the field each family's sensor sees given apart (what
    /// one sensor adds of its own, its drift, comes on top of the element's field).
    pub fn read_each(
        &self,
        pni_field_ut: &[Vec3],
        kmx_field_ut: &[Vec3],
        specific_force_mps2: Vec3,
        rng: &mut ChaCha8Rng,
    ) -> Vec<ElementReading> {
        self.elements
            .iter()
            .zip(pni_field_ut.iter().zip(kmx_field_ut))
            .map(|(e, (&bp, &bk))| {
                let kmx = e.kmx.measure_counts(bk, rng).map(|c| c as i16);
                let pni = e.pni.measure_counts(bp, rng);
                let xsens_accel = (self.imu_element == Some(e.element)).then(|| {
                    specific_force_mps2.map(|v| {
                        let z: f64 = rng.sample(StandardNormal);
                        (v + ACCEL_NOISE_MPS2 * z) as f32
                    })
                });
                ElementReading {
                    element: e.element,
                    pni: Some(pni),
                    kmx: Some(kmx),
                    xsens_accel,
                }
            })
            .collect()
    }
}
