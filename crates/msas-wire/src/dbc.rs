//! A DBC description of the MSAS CAN frames, so that CAN tools (cantools, SavvyCAN, Vector
//! tools) decode the bus the same way the recorder does. `schemas/msas.dbc` is generated from
//! the default array by `cargo xtask codegen`, and a test keeps it from drifting.
//!
//! Two things a DBC cannot say are documented in the file's comments: the Xsens Y component
//! straddles two frames (the DBC gives its two halves as raw 16-bit signals, to be joined as
//! the big-endian bytes of a float32), and a PNI sample needs both of its frames.

use std::fmt::Write as _;

use crate::can::{can_id, controller_msg, msg};
use crate::Scales;

struct Signal {
    name: &'static str,
    start_bit: u32,
    size: u32,
    big_endian: bool,
    signed: bool,
    factor: f64,
    unit: &'static str,
    float: bool,
}

fn int_signal(
    name: &'static str,
    byte: u32,
    size: u32,
    big_endian: bool,
    factor: f64,
    unit: &'static str,
) -> Signal {
    // DBC numbers a big-endian (Motorola) signal by its most significant bit, a little-endian
    // (Intel) one by its least significant bit.
    let start_bit = if big_endian { byte * 8 + 7 } else { byte * 8 };
    Signal {
        name,
        start_bit,
        size,
        big_endian,
        signed: true,
        factor,
        unit,
        float: false,
    }
}

fn counter() -> Signal {
    Signal {
        signed: false,
        ..int_signal("Counter", 0, 16, true, 1.0, "")
    }
}

fn raw_half(name: &'static str, byte: u32) -> Signal {
    Signal {
        signed: false,
        ..int_signal(name, byte, 16, true, 1.0, "")
    }
}

fn float_signal(name: &'static str, byte: u32, unit: &'static str) -> Signal {
    Signal {
        float: true,
        ..int_signal(name, byte, 32, true, 1.0, unit)
    }
}

fn range(s: &Signal) -> (f64, f64) {
    if s.float {
        return (0.0, 0.0);
    }
    let (lo, hi) = if s.signed {
        (
            -(2f64.powi(s.size as i32 - 1)),
            2f64.powi(s.size as i32 - 1) - 1.0,
        )
    } else {
        (0.0, 2f64.powi(s.size as i32) - 1.0)
    };
    (lo * s.factor, hi * s.factor)
}

/// The DBC text for an array of `elements` elements, the Xsens on `imu_element`, and the
/// scales given (CONTRACT §4's array configuration).
pub fn generate(elements: u8, imu_element: Option<u8>, s: &Scales) -> String {
    let acc_mps2_per_count = s.kmx_acc_g_per_count * s.standard_gravity_mps2;
    let mut out = String::new();
    out.push_str("VERSION \"msas 1\"\n\nNS_ :\n\tCM_\n\tSIG_VALTYPE_\n\nBS_:\n\n");
    let nodes: Vec<String> = (1..=elements).map(|e| format!("E{e:02}")).collect();
    let _ = writeln!(out, "BU_: CONTROLLER {}\n", nodes.join(" "));
    let mut floats = Vec::new();
    let mut comments = Vec::new();
    for element in 1..=elements {
        let node = format!("E{element:02}");
        let mut messages: Vec<(u16, String, Vec<Signal>, u8, &str)> = vec![
            (
                can_id(false, msg::KMX_MAG, element),
                format!("{node}_KMX_MAG"),
                vec![
                    counter(),
                    int_signal("MagX", 2, 16, false, s.kmx_mag_ut_per_count, "uT"),
                    int_signal("MagY", 4, 16, false, s.kmx_mag_ut_per_count, "uT"),
                    int_signal("MagZ", 6, 16, false, s.kmx_mag_ut_per_count, "uT"),
                ],
                8,
                &node,
            ),
            (
                can_id(false, msg::KMX_ACC, element),
                format!("{node}_KMX_ACC"),
                vec![
                    counter(),
                    int_signal("AccX", 2, 16, true, acc_mps2_per_count, "m/s2"),
                    int_signal("AccY", 4, 16, true, acc_mps2_per_count, "m/s2"),
                    int_signal("AccZ", 6, 16, true, acc_mps2_per_count, "m/s2"),
                ],
                8,
                &node,
            ),
            (
                can_id(false, msg::PNI_XY, element),
                format!("{node}_PNI_XY"),
                vec![
                    counter(),
                    int_signal("MagX", 2, 24, true, s.pni_mag_ut_per_count, "uT"),
                    int_signal("MagY", 5, 24, true, s.pni_mag_ut_per_count, "uT"),
                ],
                8,
                &node,
            ),
            (
                can_id(false, msg::PNI_Z, element),
                format!("{node}_PNI_Z"),
                vec![
                    counter(),
                    int_signal("MagZ", 2, 24, true, s.pni_mag_ut_per_count, "uT"),
                ],
                8,
                &node,
            ),
        ];
        if imu_element == Some(element) {
            for (a, b, what, unit) in [
                (msg::XSENS_ACC_A, msg::XSENS_ACC_B, "ACC", "m/s2"),
                (msg::XSENS_GYRO_A, msg::XSENS_GYRO_B, "GYR", "rad/s"),
            ] {
                messages.push((
                    can_id(false, a, element),
                    format!("{node}_XSENS_{what}_A"),
                    vec![counter(), float_signal("X", 2, unit), raw_half("Y_High", 6)],
                    8,
                    &node,
                ));
                messages.push((
                    can_id(false, b, element),
                    format!("{node}_XSENS_{what}_B"),
                    vec![counter(), raw_half("Y_Low", 2), float_signal("Z", 4, unit)],
                    8,
                    &node,
                ));
            }
        }
        messages.push((
            can_id(true, controller_msg::CAN_TEST, element),
            format!("{node}_CAN_TEST"),
            vec![Signal {
                signed: false,
                ..int_signal("Led", 0, 8, true, 1.0, "")
            }],
            1,
            "CONTROLLER",
        ));
        messages.push((
            can_id(true, controller_msg::CONFIGURATION, element),
            format!("{node}_CONFIGURATION"),
            vec![Signal {
                signed: false,
                ..int_signal("Instruction", 0, 8, true, 1.0, "")
            }],
            1,
            "CONTROLLER",
        ));
        for (id, name, signals, dlc, sender) in messages {
            let receiver = if sender == "CONTROLLER" {
                node.as_str()
            } else {
                "CONTROLLER"
            };
            let _ = writeln!(out, "BO_ {id} {name}: {dlc} {sender}");
            for sig in &signals {
                let (lo, hi) = range(sig);
                let _ = writeln!(
                    out,
                    " SG_ {} : {}|{}@{}{} ({},0) [{}|{}] \"{}\" {}",
                    sig.name,
                    sig.start_bit,
                    sig.size,
                    if sig.big_endian { 0 } else { 1 },
                    if sig.signed { '-' } else { '+' },
                    sig.factor,
                    lo,
                    hi,
                    sig.unit,
                    receiver
                );
                if sig.float {
                    floats.push((id, sig.name));
                }
            }
            out.push('\n');
            if name.contains("XSENS") && name.ends_with("_A") {
                comments.push(format!(
                    "CM_ BO_ {id} \"Y straddles two frames: Y_High here and Y_Low in the _B frame are the high and low big-endian halves of an IEEE-754 float32.\";"
                ));
            }
            if name.ends_with("_PNI_XY") {
                comments.push(format!(
                    "CM_ BO_ {id} \"A PNI RM3100 sample needs this frame and the _PNI_Z frame with the same Counter.\";"
                ));
            }
        }
    }
    out.push_str(
        "CM_ \"MSAS CAN bus (thesis Figure 2.6): identifier = origin(1) | msg(5) | element(5); every sensor-element payload starts with a 16-bit big-endian sample counter. Generated by cargo xtask codegen from schemas/array.default.json.\";\n",
    );
    for c in comments {
        out.push_str(&c);
        out.push('\n');
    }
    out.push('\n');
    for (id, name) in floats {
        let _ = writeln!(out, "SIG_VALTYPE_ {id} {name} : 1;");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_committed_dbc_is_the_generated_one() {
        let committed = include_str!("../../../schemas/msas.dbc");
        let generated = generate(11, Some(6), &Scales::default());
        assert!(
            committed == generated,
            "schemas/msas.dbc is out of date: run `cargo xtask codegen`"
        );
    }

    #[test]
    fn signals_sit_where_figure_2_6_puts_them() {
        let dbc = generate(11, Some(6), &Scales::default());
        // Element 1, KMX magnetometer: id 0 00001 00001 = 33, X little-endian from byte 2.
        assert!(dbc.contains("BO_ 33 E01_KMX_MAG: 8 E01\n SG_ Counter : 7|16@0+ (1,0)"));
        assert!(dbc.contains(" SG_ MagX : 16|16@1- (0.03662109375,0)"));
        // PNI Y is big-endian int24 starting at byte 5.
        assert!(dbc.contains(" SG_ MagY : 47|24@0- (0.02631578947368421,0)"));
        // Xsens only on element 6: 0 00101 00110 = 166.
        assert!(dbc.contains("BO_ 166 E06_XSENS_ACC_A: 8 E06"));
        assert!(!dbc.contains("E05_XSENS"));
        assert!(dbc.contains("SIG_VALTYPE_ 166 X : 1;"));
        // Controller configuration of element 11: 1 00011 01011 = 1131.
        assert!(dbc.contains("BO_ 1131 E11_CONFIGURATION: 1 CONTROLLER"));
    }
}
