//! The MSAS CAN messages (CONTRACT §2, thesis Figure 2.6): identifier layout and payloads.

use crate::slcan::SlcanFrame;

/// Identifier bit 10: 0 for sensor elements, 1 for the array controller.
pub const ORIGIN_CONTROLLER: u16 = 1 << 10;

/// Message ids of sensor-element frames.
pub mod msg {
    /// KMX62 magnetometer.
    pub const KMX_MAG: u8 = 1;
    /// KMX62 accelerometer.
    pub const KMX_ACC: u8 = 2;
    /// PNI RM3100, X and Y.
    pub const PNI_XY: u8 = 3;
    /// PNI RM3100, Z.
    pub const PNI_Z: u8 = 4;
    /// Xsens acceleration, X and the high half of Y.
    pub const XSENS_ACC_A: u8 = 5;
    /// Xsens acceleration, the low half of Y and Z.
    pub const XSENS_ACC_B: u8 = 6;
    /// Xsens angular rate, X and the high half of Y.
    pub const XSENS_GYRO_A: u8 = 7;
    /// Xsens angular rate, the low half of Y and Z.
    pub const XSENS_GYRO_B: u8 = 8;
}

/// Controller message ids on the bus (thesis Figure 2.6, identifier column).
pub mod controller_msg {
    /// CAN test: blink the element's LED (payload 1 byte, on/off).
    pub const CAN_TEST: u8 = 1;
    /// Configuration instruction (payload 1 byte). Figure 2.6 numbers it Msg ID 2 but its
    /// identifier bits read `1 00011 XXXXX`; the bits on the bus are what counts.
    pub const CONFIGURATION: u8 = 3;
}

/// The 11-bit identifier of a frame: `origin(1) | msg(5) | element(5)`.
///
/// ```
/// use msas_wire::can::can_id;
/// assert_eq!(can_id(false, 3, 6), 0x066);
/// assert_eq!(can_id(true, 1, 11), 0x42B);
/// ```
pub fn can_id(controller: bool, msg: u8, element: u8) -> u16 {
    (u16::from(controller) << 10) | (u16::from(msg & 0x1F) << 5) | u16::from(element & 0x1F)
}

/// Splits an 11-bit identifier into (controller, msg, element).
pub fn split_id(id: u16) -> (bool, u8, u8) {
    (
        id & ORIGIN_CONTROLLER != 0,
        ((id >> 5) & 0x1F) as u8,
        (id & 0x1F) as u8,
    )
}

/// The data of one decoded sensor-element frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Payload {
    /// KMX62 magnetometer X, Y, Z counts (little-endian int16 on the bus).
    KmxMag([i16; 3]),
    /// KMX62 accelerometer X, Y, Z counts (big-endian int16 on the bus).
    KmxAcc([i16; 3]),
    /// PNI X and Y counts (big-endian int24).
    PniXy([i32; 2]),
    /// PNI Z counts (big-endian int24).
    PniZ(i32),
    /// First half of an Xsens vector: X bits, and the high 16 bits of Y.
    XsensA {
        /// Which vector (acceleration or angular rate).
        vector: XsensVector,
        /// X as IEEE-754 bits.
        x_bits: u32,
        /// The high two bytes of Y.
        y_high: u16,
    },
    /// Second half of an Xsens vector: the low 16 bits of Y, and Z bits.
    XsensB {
        /// Which vector.
        vector: XsensVector,
        /// The low two bytes of Y.
        y_low: u16,
        /// Z as IEEE-754 bits.
        z_bits: u32,
    },
}

/// The two Xsens vectors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum XsensVector {
    /// Acceleration, m/s² (messages 5, 6).
    Accel,
    /// Angular rate, rad/s (messages 7, 8).
    Gyro,
}

/// A decoded sensor-element frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorFrame {
    /// Element number from the identifier.
    pub element: u8,
    /// Message id from the identifier.
    pub msg: u8,
    /// The 16-bit big-endian sample counter.
    pub counter: u16,
    /// The data after the counter.
    pub payload: Payload,
}

/// Why a frame is not decoded as sensor data (it is then kept raw).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum NotSensor {
    /// A 29-bit identifier (`T`/`R`): not MSAS traffic.
    Extended,
    /// A remote frame (`r`/`R`): not MSAS traffic.
    Remote,
    /// A frame from the array controller (origin bit 1).
    Controller,
    /// A sensor-element message id this recorder does not know.
    UnknownMsg,
    /// Element number 0.
    NoElement,
    /// A sensor message whose DLC is not 8.
    WrongDlc,
}

impl NotSensor {
    /// Every reason, in report order.
    pub const ALL: [NotSensor; 6] = [
        NotSensor::Extended,
        NotSensor::Remote,
        NotSensor::Controller,
        NotSensor::UnknownMsg,
        NotSensor::NoElement,
        NotSensor::WrongDlc,
    ];

    /// A stable snake_case name.
    pub fn name(self) -> &'static str {
        match self {
            NotSensor::Extended => "extended",
            NotSensor::Remote => "remote",
            NotSensor::Controller => "controller",
            NotSensor::UnknownMsg => "unknown_msg",
            NotSensor::NoElement => "no_element",
            NotSensor::WrongDlc => "wrong_dlc",
        }
    }
}

fn be_i24(b: &[u8]) -> i32 {
    // Place the 24 bits at the top of an i32 and shift back down: arithmetic shift extends the
    // sign bit.
    (i32::from_be_bytes([b[0], b[1], b[2], 0])) >> 8
}

fn be_u32(b: &[u8]) -> u32 {
    u32::from_be_bytes([b[0], b[1], b[2], b[3]])
}

/// Decodes a frame as MSAS sensor data.
///
/// ```
/// use msas_wire::{can, slcan};
/// // PNI part 1 of element 6, counter 7: X = -1 (FFFFFF), Y = 38 (000026).
/// let frame = slcan::parse(b"t06680007FFFFFF000026").unwrap();
/// let decoded = can::decode(&frame).unwrap();
/// assert_eq!(decoded.element, 6);
/// assert_eq!(decoded.counter, 7);
/// assert_eq!(decoded.payload, can::Payload::PniXy([-1, 38]));
/// ```
pub fn decode(frame: &SlcanFrame) -> Result<SensorFrame, NotSensor> {
    if frame.extended {
        return Err(NotSensor::Extended);
    }
    if frame.remote {
        return Err(NotSensor::Remote);
    }
    // An 11-bit identifier was checked by the SLCAN parser.
    let (controller, msg, element) = split_id(frame.id as u16);
    if controller {
        return Err(NotSensor::Controller);
    }
    if !(msg::KMX_MAG..=msg::XSENS_GYRO_B).contains(&msg) {
        return Err(NotSensor::UnknownMsg);
    }
    if element == 0 {
        return Err(NotSensor::NoElement);
    }
    if frame.dlc != 8 {
        return Err(NotSensor::WrongDlc);
    }
    let d = &frame.data;
    let counter = u16::from_be_bytes([d[0], d[1]]);
    let le16 = |i: usize| i16::from_le_bytes([d[i], d[i + 1]]);
    let be16 = |i: usize| i16::from_be_bytes([d[i], d[i + 1]]);
    let vector = if msg <= msg::XSENS_ACC_B {
        XsensVector::Accel
    } else {
        XsensVector::Gyro
    };
    let payload = match msg {
        msg::KMX_MAG => Payload::KmxMag([le16(2), le16(4), le16(6)]),
        msg::KMX_ACC => Payload::KmxAcc([be16(2), be16(4), be16(6)]),
        msg::PNI_XY => Payload::PniXy([be_i24(&d[2..5]), be_i24(&d[5..8])]),
        msg::PNI_Z => Payload::PniZ(be_i24(&d[2..5])),
        msg::XSENS_ACC_A | msg::XSENS_GYRO_A => Payload::XsensA {
            vector,
            x_bits: be_u32(&d[2..6]),
            y_high: u16::from_be_bytes([d[6], d[7]]),
        },
        _ => Payload::XsensB {
            vector,
            y_low: u16::from_be_bytes([d[2], d[3]]),
            z_bits: be_u32(&d[4..8]),
        },
    };
    Ok(SensorFrame {
        element,
        msg,
        counter,
        payload,
    })
}

/// Joins the two halves of an Xsens vector into X, Y, Z.
pub fn join_xsens(x_bits: u32, y_high: u16, y_low: u16, z_bits: u32) -> [f32; 3] {
    [
        f32::from_bits(x_bits),
        f32::from_bits((u32::from(y_high) << 16) | u32::from(y_low)),
        f32::from_bits(z_bits),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::slcan;

    fn frame(id: u16, data: &[u8]) -> SlcanFrame {
        let mut bytes = [0u8; 8];
        bytes[..data.len()].copy_from_slice(data);
        SlcanFrame {
            id: u32::from(id),
            extended: false,
            remote: false,
            dlc: data.len() as u8,
            data: bytes,
            slcan_time_ms: None,
        }
    }

    #[test]
    fn identifier_bits_are_origin_msg_element() {
        assert_eq!(split_id(0b0_00001_00001), (false, 1, 1));
        assert_eq!(split_id(0b0_00110_00110), (false, 6, 6));
        assert_eq!(split_id(0b1_00011_01011), (true, 3, 11));
        for e in 1..=11 {
            for m in 1..=8 {
                assert_eq!(split_id(can_id(false, m, e)), (false, m, e));
            }
        }
    }

    #[test]
    fn kmx_magnetometer_is_little_endian() {
        // Counter 0x0102; X = 0x1234 sent as 34 12; Y = -2 sent as FE FF; Z = -32768 as 00 80.
        let f = decode(&frame(
            can_id(false, 1, 4),
            &[0x01, 0x02, 0x34, 0x12, 0xFE, 0xFF, 0x00, 0x80],
        ))
        .unwrap();
        assert_eq!((f.element, f.msg, f.counter), (4, 1, 0x0102));
        assert_eq!(f.payload, Payload::KmxMag([0x1234, -2, -32768]));
    }

    #[test]
    fn kmx_accelerometer_is_big_endian() {
        let f = decode(&frame(
            can_id(false, 2, 4),
            &[0x00, 0xC7, 0x40, 0x00, 0xFF, 0xFE, 0x80, 0x00],
        ))
        .unwrap();
        assert_eq!(f.counter, 199);
        assert_eq!(f.payload, Payload::KmxAcc([16384, -2, -32768]));
    }

    #[test]
    fn pni_int24_sign_extends() {
        // X = 0x800000 = -8388608, Y = 0x7FFFFF = 8388607.
        let f = decode(&frame(
            can_id(false, 3, 11),
            &[0, 0, 0x80, 0x00, 0x00, 0x7F, 0xFF, 0xFF],
        ))
        .unwrap();
        assert_eq!(f.payload, Payload::PniXy([-8_388_608, 8_388_607]));
        // Z = 0xFFF8AD = -1875 (the Earth's Z of about -49 µT), then three zero bytes.
        let f = decode(&frame(
            can_id(false, 4, 11),
            &[0, 5, 0xFF, 0xF8, 0xAD, 0, 0, 0],
        ))
        .unwrap();
        assert_eq!((f.counter, f.payload), (5, Payload::PniZ(-1875)));
    }

    #[test]
    fn xsens_float32_straddles_two_frames() {
        // X = 1.5 (3FC00000), Y = -9.81 (C11CF5C3), Z = 0.25 (3E800000).
        let a = decode(&frame(
            can_id(false, 5, 6),
            &[0, 9, 0x3F, 0xC0, 0x00, 0x00, 0xC1, 0x1C],
        ))
        .unwrap();
        let b = decode(&frame(
            can_id(false, 6, 6),
            &[0, 9, 0xF5, 0xC3, 0x3E, 0x80, 0x00, 0x00],
        ))
        .unwrap();
        let (
            Payload::XsensA {
                vector: XsensVector::Accel,
                x_bits,
                y_high,
            },
            Payload::XsensB {
                vector: XsensVector::Accel,
                y_low,
                z_bits,
            },
        ) = (a.payload, b.payload)
        else {
            panic!("{a:?} {b:?}");
        };
        assert_eq!(
            join_xsens(x_bits, y_high, y_low, z_bits),
            [1.5, -9.81, 0.25]
        );
        let g = decode(&frame(can_id(false, 7, 6), &[0; 8])).unwrap();
        assert!(matches!(
            g.payload,
            Payload::XsensA {
                vector: XsensVector::Gyro,
                ..
            }
        ));
    }

    #[test]
    fn frames_that_are_not_sensor_data_say_why() {
        let check = |f: SlcanFrame, why: NotSensor| assert_eq!(decode(&f), Err(why));
        check(frame(can_id(false, 1, 3), &[0; 6]), NotSensor::WrongDlc);
        check(frame(can_id(false, 3, 3), &[]), NotSensor::WrongDlc);
        check(frame(can_id(true, 1, 3), &[1]), NotSensor::Controller);
        check(frame(can_id(false, 9, 3), &[0; 8]), NotSensor::UnknownMsg);
        check(frame(can_id(false, 0, 3), &[0; 8]), NotSensor::UnknownMsg);
        check(frame(can_id(false, 1, 0), &[0; 8]), NotSensor::NoElement);
        check(
            slcan::parse(b"T0000002180011223344556677").unwrap(),
            NotSensor::Extended,
        );
        check(slcan::parse(b"r0218").unwrap(), NotSensor::Remote);
    }
}
