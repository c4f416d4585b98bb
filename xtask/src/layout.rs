//! `foxglove/msas.layout.json`, the Foxglove layout shipped with the toolkit, generated from
//! the default array so that it names every element's topics and nothing else.
//!
//! Foxglove's layout format: `configById` maps panel ids (`TYPE!id`, the type as Foxglove
//! registers its panels: `map`, `Plot`, `RawMessages`, `RosOut` for the Log) to their settings,
//! and `layout` is the tree of splits (`first`, `second`, `direction`, `splitPercentage`) whose
//! leaves are panel ids. A panel's title is its `foxglovePanelTitle` (`lichtblickPanelTitle` in
//! Lichtblick, Foxglove Studio's open-source continuation, which reads the same layouts). The Map shows every `foxglove.LocationFix` topic; `topicColors` names
//! the two it is for: the receiver's `/gnss/fix` (blue) and the tracker's
//! `/msas/localization` (red, in `track.mcap` or served by `msas-analyze track --foxglove`).

use serde_json::{json, Value};

/// The layout for an array of `elements` elements with the IMU on `imu_element`.
pub fn layout(elements: u8, imu_element: Option<u8>) -> Value {
    let centre = elements.div_ceil(2);
    let imu = imu_element.unwrap_or(centre);
    let series = |path: String, label: String| json!({ "value": path, "enabled": true, "timestampMethod": "receiveTime", "label": label });
    let norms = |family: &str| -> Vec<Value> {
        (1..=elements)
            .map(|e| series(format!("/msas/e{e:02}/{family}.norm"), format!("e{e:02}")))
            .collect()
    };
    let plot = |title: &str, unit: &str, paths: Vec<Value>| {
        json!({
            "foxglovePanelTitle": title,
            "lichtblickPanelTitle": title,
            "paths": paths,
            "showXAxisLabels": true,
            "showYAxisLabels": true,
            "showLegend": true,
            "legendDisplay": "left",
            "yAxisLabel": unit,
            "showPlotValuesInLegend": false,
            "isSynced": true,
            "xAxisVal": "timestamp",
            "followingViewWidth": 30
        })
    };
    let axes = |topic: String, fields: &[&str]| -> Vec<Value> {
        fields
            .iter()
            .map(|f| series(format!("{topic}.{f}"), (*f).to_owned()))
            .collect()
    };
    let element_topic = |kind: &str| format!("/msas/e{centre:02}/{kind}");
    let imu_topic = format!("/msas/e{imu:02}/imu");
    json!({
        "configById": {
            "map!msas-map": {
                "foxglovePanelTitle": "GNSS (blue) and the tracker (red)",
                "lichtblickPanelTitle": "GNSS (blue) and the tracker (red)",
                "center": { "lat": 48.0867, "lon": 11.28 },
                "customTileUrl": "",
                "disabledTopics": [],
                "followTopic": "/gnss/fix",
                "layer": "map",
                "topicColors": { "/gnss/fix": "#1f77b4", "/msas/localization": "#d62728" },
                "zoomLevel": 17,
                "maxNativeZoom": 18
            },
            "Plot!msas-pni-norm": plot("PNI |B| of every element", "µT", norms("pni")),
            "Plot!msas-kmx-norm": plot("KMX |B| of every element", "µT", norms("kmx")),
            "Plot!msas-element-axes": plot(
                &format!("e{centre:02} PNI axes (change the topic for another element)"),
                "µT",
                axes(element_topic("pni"), &["x", "y", "z"])
            ),
            "Plot!msas-imu": plot(
                &format!("e{imu:02} IMU: specific force and rate of turn"),
                "m/s², rad/s",
                axes(imu_topic.clone(), &["accel.x", "accel.y", "accel.z", "gyro.x", "gyro.y", "gyro.z"])
            ),
            "RawMessages!msas-diagnostics": {
                "foxglovePanelTitle": "Recorder diagnostics",
                "lichtblickPanelTitle": "Recorder diagnostics",
                "topicPath": "/msas/diagnostics",
                "diffTopicPath": "",
                "diffMethod": "custom",
                "diffEnabled": false,
                "showFullMessageForDiff": false,
                "expansion": "all"
            },
            "RosOut!msas-log": {
                "foxglovePanelTitle": "Recorder log",
                "lichtblickPanelTitle": "Recorder log",
                "searchTerms": [],
                "minLogLevel": 1,
                "topicToRender": "/msas/log"
            }
        },
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": { "speed": 1 },
        "layout": {
            "direction": "row",
            "splitPercentage": 30,
            "first": {
                "direction": "column",
                "splitPercentage": 50,
                "first": "map!msas-map",
                "second": {
                    "direction": "column",
                    "splitPercentage": 50,
                    "first": "RawMessages!msas-diagnostics",
                    "second": "RosOut!msas-log"
                }
            },
            "second": {
                "direction": "column",
                "splitPercentage": 50,
                "first": {
                    "direction": "row",
                    "splitPercentage": 50,
                    "first": "Plot!msas-pni-norm",
                    "second": "Plot!msas-kmx-norm"
                },
                "second": {
                    "direction": "row",
                    "splitPercentage": 50,
                    "first": "Plot!msas-element-axes",
                    "second": "Plot!msas-imu"
                }
            }
        }
    })
}
