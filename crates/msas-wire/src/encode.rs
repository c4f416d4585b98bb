//! The controller's side of the wire: building SLCAN lines for MSAS frames, the inverse of
//! [`crate::slcan`] and [`crate::can`]. The simulator and the tests write captures with it.

use crate::can::{can_id, msg};

/// An SLCAN standard-frame line for an identifier and payload, upper-case hex, without line
/// end.
///
/// ```
/// use msas_wire::encode::frame_line;
/// assert_eq!(frame_line(0x066, &[0, 7, 0xff, 0xff, 0xff, 0, 0, 0x26]), "t0668 0007FFFFFF000026".replace(' ', ""));
/// ```
pub fn frame_line(id: u16, data: &[u8]) -> String {
    const HEX: &[u8; 16] = b"0123456789ABCDEF";
    let mut s = String::with_capacity(5 + 2 * data.len());
    s.push('t');
    s.push(char::from(HEX[usize::from((id >> 8) & 0x7)]));
    s.push(char::from(HEX[usize::from((id >> 4) & 0xF)]));
    s.push(char::from(HEX[usize::from(id & 0xF)]));
    s.push(char::from(b'0' + data.len().min(8) as u8));
    for b in data.iter().take(8) {
        s.push(char::from(HEX[usize::from(b >> 4)]));
        s.push(char::from(HEX[usize::from(b & 0xF)]));
    }
    s
}

fn int24_be(v: i32) -> [u8; 3] {
    let b = v.to_be_bytes();
    [b[1], b[2], b[3]]
}

/// The payload of a KMX62 magnetometer frame (msg 1): counter, X, Y, Z little-endian.
pub fn kmx_mag_payload(counter: u16, raw: [i16; 3]) -> [u8; 8] {
    let c = counter.to_be_bytes();
    let [x, y, z] = raw.map(i16::to_le_bytes);
    [c[0], c[1], x[0], x[1], y[0], y[1], z[0], z[1]]
}

/// The payload of a KMX62 accelerometer frame (msg 2): counter, X, Y, Z big-endian.
pub fn kmx_acc_payload(counter: u16, raw: [i16; 3]) -> [u8; 8] {
    let c = counter.to_be_bytes();
    let [x, y, z] = raw.map(i16::to_be_bytes);
    [c[0], c[1], x[0], x[1], y[0], y[1], z[0], z[1]]
}

/// The two PNI payloads (msgs 3 and 4): X, Y int24 big-endian, then Z and three zero bytes.
///
/// Counts must fit 24 bits (±8 388 607).
pub fn pni_payloads(counter: u16, raw: [i32; 3]) -> [[u8; 8]; 2] {
    let c = counter.to_be_bytes();
    let [x, y, z] = raw.map(int24_be);
    [
        [c[0], c[1], x[0], x[1], x[2], y[0], y[1], y[2]],
        [c[0], c[1], z[0], z[1], z[2], 0, 0, 0],
    ]
}

/// The two Xsens payloads (msgs 5, 6 or 7, 8): float32 big-endian with Y split across them.
pub fn xsens_payloads(counter: u16, v: [f32; 3]) -> [[u8; 8]; 2] {
    let c = counter.to_be_bytes();
    let [x, y, z] = v.map(|f| f.to_bits().to_be_bytes());
    [
        [c[0], c[1], x[0], x[1], x[2], x[3], y[0], y[1]],
        [c[0], c[1], y[2], y[3], z[0], z[1], z[2], z[3]],
    ]
}

/// One SYNC's frames of one element, in the firmware's order.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ElementSample {
    /// KMX62 magnetometer counts.
    pub kmx_mag: Option<[i16; 3]>,
    /// KMX62 accelerometer counts (not sent by today's default traffic).
    pub kmx_acc: Option<[i16; 3]>,
    /// PNI counts.
    pub pni: Option<[i32; 3]>,
    /// Xsens acceleration, m/s².
    pub xsens_accel: Option<[f32; 3]>,
    /// Xsens angular rate, rad/s.
    pub xsens_gyro: Option<[f32; 3]>,
}

/// The SLCAN lines of one element's sample: (message id, line).
pub fn element_lines(element: u8, counter: u16, sample: &ElementSample) -> Vec<(u8, String)> {
    let id = |m| can_id(false, m, element);
    let mut lines = Vec::with_capacity(8);
    if let Some(raw) = sample.kmx_mag {
        lines.push((
            msg::KMX_MAG,
            frame_line(id(msg::KMX_MAG), &kmx_mag_payload(counter, raw)),
        ));
    }
    if let Some(raw) = sample.kmx_acc {
        lines.push((
            msg::KMX_ACC,
            frame_line(id(msg::KMX_ACC), &kmx_acc_payload(counter, raw)),
        ));
    }
    if let Some(raw) = sample.pni {
        let [a, b] = pni_payloads(counter, raw);
        lines.push((msg::PNI_XY, frame_line(id(msg::PNI_XY), &a)));
        lines.push((msg::PNI_Z, frame_line(id(msg::PNI_Z), &b)));
    }
    if let Some(v) = sample.xsens_accel {
        let [a, b] = xsens_payloads(counter, v);
        lines.push((msg::XSENS_ACC_A, frame_line(id(msg::XSENS_ACC_A), &a)));
        lines.push((msg::XSENS_ACC_B, frame_line(id(msg::XSENS_ACC_B), &b)));
    }
    if let Some(v) = sample.xsens_gyro {
        let [a, b] = xsens_payloads(counter, v);
        lines.push((msg::XSENS_GYRO_A, frame_line(id(msg::XSENS_GYRO_A), &a)));
        lines.push((msg::XSENS_GYRO_B, frame_line(id(msg::XSENS_GYRO_B), &b)));
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::{decode, join_xsens, Payload};
    use crate::slcan::parse;

    fn decoded(line: &str) -> crate::can::SensorFrame {
        decode(&parse(line.as_bytes()).expect("a valid SLCAN line")).expect("a sensor frame")
    }

    #[test]
    fn every_encoded_frame_decodes_to_its_values() {
        // Extremes of every field, and ordinary values.
        let counters = [0u16, 1, 0x7FFF, 0xFFFF];
        let kmx = [[0i16, 1, -1], [i16::MAX, i16::MIN, 12345]];
        let pni = [[0i32, 1, -1], [8_388_607, -8_388_608, 760]];
        let xsens = [[0.0f32, -9.81, 1e-7], [f32::MAX, f32::MIN_POSITIVE, -0.0]];
        for counter in counters {
            for element in [1u8, 6, 31] {
                for raw in kmx {
                    let f = decoded(&frame_line(
                        can_id(false, msg::KMX_MAG, element),
                        &kmx_mag_payload(counter, raw),
                    ));
                    assert_eq!((f.element, f.counter), (element, counter));
                    assert_eq!(f.payload, Payload::KmxMag(raw));
                    let f = decoded(&frame_line(
                        can_id(false, msg::KMX_ACC, element),
                        &kmx_acc_payload(counter, raw),
                    ));
                    assert_eq!(f.payload, Payload::KmxAcc(raw));
                }
                for raw in pni {
                    let [xy, z] = pni_payloads(counter, raw);
                    let a = decoded(&frame_line(can_id(false, msg::PNI_XY, element), &xy));
                    let b = decoded(&frame_line(can_id(false, msg::PNI_Z, element), &z));
                    assert_eq!(a.payload, Payload::PniXy([raw[0], raw[1]]));
                    assert_eq!(b.payload, Payload::PniZ(raw[2]));
                }
                for v in xsens {
                    let [a, b] = xsens_payloads(counter, v);
                    let a = decoded(&frame_line(can_id(false, msg::XSENS_ACC_A, element), &a));
                    let b = decoded(&frame_line(can_id(false, msg::XSENS_ACC_B, element), &b));
                    let (
                        Payload::XsensA { x_bits, y_high, .. },
                        Payload::XsensB { y_low, z_bits, .. },
                    ) = (a.payload, b.payload)
                    else {
                        panic!("Xsens halves expected, got {a:?} and {b:?}");
                    };
                    let joined = join_xsens(x_bits, y_high, y_low, z_bits);
                    assert_eq!(joined.map(f32::to_bits), v.map(f32::to_bits));
                }
            }
        }
    }
}
