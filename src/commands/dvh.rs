//! `medxr dvh`: cumulative dose-volume histograms of a structure set on an RTDOSE grid.

use crate::cli::DvhArgs;
use medxr_radiotherapy::dvh::Dvh;
use medxr_radiotherapy::structures::PlanarStructure;
use medxr_volume::rt::{DoseInfo, check_frame_of_reference, read_dose_info, read_structure_set};
use medxr_volume::{Modality, Volume};
use serde_json::json;
use std::path::Path;

/// The step of the cumulative curves (Gy): 1 cGy, as planning systems and dicompyler-core bin.
const CURVE_STEP_GY: f64 = 0.01;

/// An RTDOSE file's grid in Gy with what it says of its values; refused when its dose is not
/// absolute (DoseUnits other than GY) or it is not a dose grid.
pub fn open_dose(path: &Path) -> Result<(DoseInfo, Volume), String> {
    let info = read_dose_info(path).map_err(String::from)?;
    if !info.units.eq_ignore_ascii_case("GY") {
        return Err(format!(
            "{}: dose units are {:?}, not GY: absolute dose in Gy is needed",
            path.display(),
            info.units
        ));
    }
    let dose = medxr_volume::open(path, &Default::default()).map_err(String::from)?;
    if dose.modality != Modality::Dose {
        return Err(format!("{}: not an RT dose grid", path.display()));
    }
    Ok((info, dose))
}

pub fn run(args: &DvhArgs) -> Result<String, String> {
    let (info, dose) = open_dose(&args.dose)?;
    let set = read_structure_set(&args.structures).map_err(String::from)?;
    if !args.ignore_frame_of_reference {
        check_frame_of_reference(
            "structure set",
            set.frame_of_reference.as_deref(),
            "dose",
            info.frame_of_reference.as_deref(),
        )
        .map_err(|e| format!("{}: {e}", args.structures.display()))?;
    }
    let rois: Vec<_> = match &args.roi {
        Some(wanted) => vec![
            set.roi(wanted)
                .map_err(|e| format!("{}: {e}", args.structures.display()))?,
        ],
        None => set.rois.iter().filter(|r| !r.contours.is_empty()).collect(),
    };
    let mut dvhs = Vec::new();
    for roi in rois {
        let result = PlanarStructure::from_roi(roi)
            .map_err(String::from)
            .and_then(|s| {
                super::rt::warn_contour_issues(&args.structures, &s);
                Dvh::compute(&s, &dose, args.subdivide).map_err(String::from)
            });
        match result {
            Ok(dvh) => {
                if dvh.outside_fraction > 0.0 {
                    eprintln!(
                        "medxr: warning: ROI {:?}: {:.1} % of it lies outside the dose grid; its dose statistics describe the rest",
                        roi.name,
                        100.0 * dvh.outside_fraction
                    );
                }
                dvhs.push(dvh);
            }
            // One ROI that cannot be computed leaves the others; asked for by name, it fails.
            Err(e) if args.roi.is_none() => {
                eprintln!(
                    "medxr: warning: {}: {e}; skipped",
                    args.structures.display()
                );
            }
            Err(e) => return Err(format!("{}: {e}", args.structures.display())),
        }
    }
    if dvhs.is_empty() {
        return Err(format!("{}: no ROI gives a DVH", args.structures.display()));
    }
    let mut percents = vec![95.0, 50.0, 2.0];
    for &p in &args.dose_at {
        if !percents.contains(&p) {
            percents.push(p);
        }
    }
    let label = |x: f64| format!("{x}").replace('.', "_");
    if args.json {
        let list: Vec<_> = dvhs
            .iter()
            .map(|d| {
                let mut stats = serde_json::Map::new();
                for &p in &percents {
                    stats.insert(format!("D{}_gy", label(p)), json!(d.dose_to_percent(p)));
                }
                for &gy in &args.volume_at {
                    stats.insert(
                        format!("V{}Gy_cm3", label(gy)),
                        json!(d.volume_at_least(gy) / 1000.0),
                    );
                }
                let curve = d.cumulative(CURVE_STEP_GY);
                json!({
                    "name": d.name,
                    "color": d.color,
                    "volume_cm3": d.volume_mm3 / 1000.0,
                    "outside_dose_grid_fraction": d.outside_fraction,
                    "min_gy": d.min(),
                    "max_gy": d.max(),
                    "mean_gy": d.mean(),
                    "statistics": stats,
                    "cumulative": {
                        "dose_gy": curve.iter().map(|(g, _)| g).collect::<Vec<_>>(),
                        "volume_cm3": curve.iter().map(|(_, v)| v / 1000.0).collect::<Vec<_>>(),
                    },
                })
            })
            .collect();
        return serde_json::to_string_pretty(&json!({
            "dose_units": "GY",
            "dose_summation_type": info.summation_type,
            "rois": list,
        }))
        .map_err(|e| e.to_string());
    }
    if args.csv {
        let max = dvhs.iter().map(Dvh::max).fold(0.0, f64::max);
        let steps = (max / CURVE_STEP_GY).floor() as usize + 2;
        let mut table = csv::Writer::from_writer(Vec::new());
        let header = std::iter::once("dose_gy".to_string())
            .chain(dvhs.iter().map(|d| format!("{} cm3", d.name)));
        let in_memory = |e: csv::Error| format!("cannot write the CSV: {e}");
        table.write_record(header).map_err(in_memory)?;
        for s in 0..steps {
            let gy = s as f64 * CURVE_STEP_GY;
            let volumes = dvhs
                .iter()
                .map(|d| format!("{:.4}", d.volume_at_least(gy) / 1000.0));
            table
                .write_record(std::iter::once(format!("{gy:.2}")).chain(volumes))
                .map_err(in_memory)?;
        }
        let bytes = table.into_inner().map_err(|e| e.to_string())?;
        let text = String::from_utf8(bytes).expect("written from strings");
        return Ok(text.trim_end().to_string());
    }
    let mut header = format!(
        "{:<18} {:>11} {:>8} {:>8} {:>8}",
        "ROI", "volume cm3", "min Gy", "max Gy", "mean Gy"
    );
    for &p in &percents {
        header += &format!(" {:>8}", format!("D{p} Gy"));
    }
    for &gy in &args.volume_at {
        header += &format!(" {:>11}", format!("V{gy}Gy cm3"));
    }
    let mut out = format!(
        "dose {} ({}, {})\n{header}",
        args.dose.display(),
        info.units,
        info.summation_type
    );
    for d in &dvhs {
        out += &format!(
            "\n{:<18} {:>11.3} {:>8.3} {:>8.3} {:>8.3}",
            d.name,
            d.volume_mm3 / 1000.0,
            d.min(),
            d.max(),
            d.mean()
        );
        for &p in &percents {
            out += &format!(" {:>8.3}", d.dose_to_percent(p));
        }
        for &gy in &args.volume_at {
            out += &format!(" {:>11.3}", d.volume_at_least(gy) / 1000.0);
        }
    }
    Ok(out)
}
