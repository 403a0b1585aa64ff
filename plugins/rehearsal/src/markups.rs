//! Paths as 3D Slicer markups lines (`.mrk.json`, the Markups JSON format Slicer 5 reads and
//! writes, schema v1.0.3): one Line markup per path, its two control points (entry, target) in
//! LPS mm, its diameter kept in the markup's description so a path reads back whole.

use crate::trajectory::Trajectory;
use glam::DVec3;
use serde_json::{Value, json};

const SCHEMA: &str = "https://raw.githubusercontent.com/slicer/slicer/master/Modules/Loadable/Markups/Resources/Schema/markups-schema-v1.0.3.json#";
const DIAMETER_PREFIX: &str = "diameter_mm=";

/// Why a markups file gives no paths.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MarkupsError {
    #[error("not JSON: {0}")]
    Json(String),
    #[error("no `markups` list")]
    NoMarkups,
    #[error("markup {0} is a {1}, not a Line")]
    NotALine(usize, String),
    #[error("markup {0} has {1} control points; a line has 2")]
    Points(usize, usize),
    #[error("markup {0}: control point {1} has no position of three numbers")]
    Position(usize, usize),
    #[error("markup {0}: coordinate system {1:?} is neither LPS nor RAS")]
    CoordinateSystem(usize, String),
    #[error("markup {0}: {1}")]
    Path(usize, crate::trajectory::TrajectoryError),
}

/// The markups JSON of `paths` (one Line each).
pub fn to_markups_json(paths: &[Trajectory]) -> String {
    let markups: Vec<Value> = paths
        .iter()
        .map(|p| {
            let point = |id: &str, label: &str, at: DVec3| {
                json!({
                    "id": id,
                    "label": label,
                    "description": "",
                    "associatedNodeID": "",
                    "position": [at.x, at.y, at.z],
                    "orientation": [-1.0, -0.0, -0.0, -0.0, -1.0, -0.0, 0.0, 0.0, 1.0],
                    "selected": true,
                    "locked": false,
                    "visibility": true,
                    "positionStatus": "defined"
                })
            };
            json!({
                "type": "Line",
                "coordinateSystem": "LPS",
                "coordinateUnits": "mm",
                "locked": false,
                "fixedNumberOfControlPoints": false,
                "labelFormat": "%N-%d",
                "lastUsedControlPointNumber": 2,
                "name": p.name,
                "description": format!("{DIAMETER_PREFIX}{}", p.diameter_mm),
                "controlPoints": [point("1", "entry", p.entry), point("2", "target", p.target)],
                "measurements": [{
                    "name": "length",
                    "enabled": true,
                    "value": p.length_mm(),
                    "units": "mm",
                    "printFormat": "%-#4.4g%s"
                }]
            })
        })
        .collect();
    serde_json::to_string_pretty(&json!({ "@schema": SCHEMA, "markups": markups }))
        .expect("JSON values serialise")
}

/// The paths of a markups JSON file's Line markups, in LPS (RAS files are converted); a line
/// without medxr's diameter gets `default_diameter_mm`.
pub fn from_markups_json(
    text: &str,
    default_diameter_mm: f64,
) -> Result<Vec<Trajectory>, MarkupsError> {
    let root: Value = serde_json::from_str(text).map_err(|e| MarkupsError::Json(e.to_string()))?;
    let markups = root["markups"].as_array().ok_or(MarkupsError::NoMarkups)?;
    markups
        .iter()
        .enumerate()
        .map(|(n, markup)| {
            let kind = markup["type"].as_str().unwrap_or("markup without a type");
            if kind != "Line" {
                return Err(MarkupsError::NotALine(n, kind.to_string()));
            }
            let flip = match markup["coordinateSystem"].as_str().unwrap_or("LPS") {
                "LPS" => DVec3::ONE,
                "RAS" => DVec3::new(-1.0, -1.0, 1.0),
                other => return Err(MarkupsError::CoordinateSystem(n, other.to_string())),
            };
            let points = markup["controlPoints"]
                .as_array()
                .map_or(&[][..], Vec::as_slice);
            if points.len() != 2 {
                return Err(MarkupsError::Points(n, points.len()));
            }
            let position = |i: usize| -> Result<DVec3, MarkupsError> {
                let xyz: Vec<f64> = points[i]["position"]
                    .as_array()
                    .map(|a| a.iter().filter_map(Value::as_f64).collect())
                    .unwrap_or_default();
                match xyz[..] {
                    [x, y, z] => Ok(DVec3::new(x, y, z) * flip),
                    _ => Err(MarkupsError::Position(n, i)),
                }
            };
            let diameter = markup["description"]
                .as_str()
                .and_then(|d| d.strip_prefix(DIAMETER_PREFIX))
                .and_then(|d| d.parse().ok())
                .unwrap_or(default_diameter_mm);
            let name = markup["name"].as_str().unwrap_or("path").to_string();
            Trajectory::new(name, position(0)?, position(1)?, diameter)
                .map_err(|e| MarkupsError::Path(n, e))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_read_back_from_the_markups_they_are_written_to() {
        let paths = vec![
            Trajectory::new(
                "biopsy",
                DVec3::new(-80.0, -97.0, 40.0),
                DVec3::new(-80.0, 0.0, 40.0),
                2.0,
            )
            .unwrap(),
            Trajectory::new(
                "drill",
                DVec3::new(1.5, 2.25, -3.0),
                DVec3::new(4.0, 5.0, 6.0),
                4.5,
            )
            .unwrap(),
        ];
        let text = to_markups_json(&paths);
        let root: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(root["markups"][0]["type"], "Line");
        assert_eq!(root["markups"][0]["coordinateSystem"], "LPS");
        assert_eq!(root["markups"][0]["measurements"][0]["value"], 97.0);
        assert_eq!(from_markups_json(&text, 1.0).unwrap(), paths);
    }

    #[test]
    fn a_slicer_line_in_ras_is_converted_and_other_markups_are_refused_by_number() {
        let ras = r#"{"markups": [{"type": "Line", "coordinateSystem": "RAS", "name": "L",
            "controlPoints": [{"position": [10.0, 20.0, 30.0]}, {"position": [-1.0, 2.0, 3.0]}]}]}"#;
        let paths = from_markups_json(ras, 1.5).unwrap();
        assert_eq!(paths[0].entry, DVec3::new(-10.0, -20.0, 30.0));
        assert_eq!(paths[0].target, DVec3::new(1.0, -2.0, 3.0));
        assert_eq!(paths[0].diameter_mm, 1.5);
        let fiducials = r#"{"markups": [{"type": "Fiducial", "controlPoints": []}]}"#;
        assert_eq!(
            from_markups_json(fiducials, 1.0).unwrap_err().to_string(),
            "markup 0 is a Fiducial, not a Line"
        );
        let one_point =
            r#"{"markups": [{"type": "Line", "controlPoints": [{"position": [0, 0, 0]}]}]}"#;
        assert_eq!(
            from_markups_json(one_point, 1.0).unwrap_err().to_string(),
            "markup 0 has 1 control points; a line has 2"
        );
        assert!(matches!(
            from_markups_json("{", 1.0),
            Err(MarkupsError::Json(_))
        ));
    }
}
