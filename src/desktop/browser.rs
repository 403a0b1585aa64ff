//! The DICOM browser: a folder's patients, studies and series (description, modality, date,
//! images, size, a thumbnail of the middle image), as Slicer's DICOM browser lists them, from
//! the headers-only scan. One click loads a series; a series that cannot be stacked says why in
//! its row. Patients are numbered unless the user turned on showing names and IDs.

use crate::Source;
use crate::desktop::loading::Loading;
use crate::desktop::settings::Settings;
use bevy::prelude::*;
use bevy::tasks::{AsyncComputeTaskPool, Task, futures::check_ready};
use bevy_egui::{EguiContexts, EguiPrimaryContextPass, egui};
use medxr_volume::dicom::{PatientIdentity, Series, Study};
use std::path::{Path, PathBuf};

/// The browser window and the scan behind it.
pub struct BrowserPlugin;

impl Plugin for BrowserPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<DicomBrowser>()
            .add_systems(Update, finish_scan)
            .add_systems(EguiPrimaryContextPass, browser_window);
    }
}

/// Thumbnails' longest side, in pixels.
const THUMBNAIL: usize = 64;

/// One series as the browser lists it.
#[derive(Clone, Debug)]
pub struct Row {
    pub patient: PatientIdentity,
    pub study: Study,
    pub series: String,
    pub description: String,
    pub modality: String,
    pub date: String,
    pub images: usize,
    /// The grid it stacks into and its size in MB, or why it cannot be stacked.
    pub stacks: Result<([usize; 3], f64), String>,
    pub warnings: Vec<String>,
    /// The middle image, window/levelled to its own range, as RGBA.
    pub thumbnail: Option<([usize; 2], Vec<u8>)>,
}

/// Every series under `folder` (a folder, a DICOMDIR or a file) with how it stacks, from the
/// headers; the middle image of each series that stacks is decoded for its thumbnail.
pub fn browse(folder: &Path) -> Result<Vec<Row>, String> {
    let all = medxr_volume::dicom::scan(folder).map_err(String::from)?;
    let rows: Vec<Row> = all.iter().map(row).collect();
    // Each patient's studies together, patients and studies in the order first met: a row's
    // key is where its patient, and its patient's study, first appear.
    let keys: Vec<(usize, usize)> = rows
        .iter()
        .map(|r| {
            let first =
                |same: &dyn Fn(&Row) -> bool| rows.iter().position(same).expect("r is a row");
            (
                first(&|o| o.patient == r.patient),
                first(&|o| o.patient == r.patient && o.study == r.study),
            )
        })
        .collect();
    let mut keyed: Vec<((usize, usize), Row)> = keys.into_iter().zip(rows).collect();
    keyed.sort_by_key(|(key, _)| *key);
    Ok(keyed.into_iter().map(|(_, row)| row).collect())
}

fn row(series: &Series) -> Row {
    let stacked = medxr_volume::dicom::stack_geometry(series);
    let (stacks, warnings) = match stacked {
        Ok((g, warnings)) => {
            let bytes = g.voxel_count() as f64 * f64::from(series.layout.bits_allocated) / 8.0;
            (Ok((g.size, bytes / 1e6)), warnings)
        }
        Err(e) => (
            Err(medxr_volume::error::error_line(&WithoutPath(e))),
            Vec::new(),
        ),
    };
    // The middle image decoded: where that fails, so would loading the series.
    let (stacks, thumbnail) = match stacks.is_ok().then(|| thumbnail(series)).transpose() {
        Ok(picture) => (stacks, picture),
        Err(why) => (Err(why), None),
    };
    Row {
        patient: series.patient.clone(),
        study: series.study.clone(),
        series: series.id.clone(),
        description: series.description.clone(),
        modality: series.modality.clone(),
        date: series.date.clone(),
        images: series.slices.len(),
        stacks,
        warnings,
        thumbnail,
    }
}

/// The middle plane of `series`, decoded alone and shrunk to [`THUMBNAIL`] pixels; why it
/// cannot be decoded otherwise.
fn thumbnail(series: &Series) -> Result<([usize; 2], Vec<u8>), String> {
    let mut middle = series.clone();
    let mut planes = series.slices.clone();
    planes.sort_by_key(|s| (s.instance_number, s.frame));
    let plane = planes.get(planes.len() / 2).ok_or("no images")?;
    middle.slices = vec![plane.clone()];
    let image = medxr_volume::dicom::read_series(&middle, None)
        .map_err(|e| medxr_volume::error::error_line(&WithoutPath(e)))?
        .volume;
    let [w, h, _] = image.geometry.size;
    let stats = image.stats();
    let span = (stats.max - stats.min).max(f64::EPSILON);
    let step = (w.max(h) as f64 / THUMBNAIL as f64).max(1.0);
    let (tw, th) = ((w as f64 / step) as usize, (h as f64 / step) as usize);
    let mut rgba = Vec::with_capacity(tw * th * 4);
    for y in 0..th {
        for x in 0..tw {
            let value = image.value((x as f64 * step) as usize, (y as f64 * step) as usize, 0);
            let mut grey = ((value - stats.min) / span * 255.0) as u8;
            if image.inverted_display {
                grey = 255 - grey;
            }
            rgba.extend([grey, grey, grey, 255]);
        }
    }
    Ok(([tw, th], rgba))
}

/// A load error's problem and causes, without the file's path (it may name the patient).
#[derive(Debug)]
struct WithoutPath(medxr_volume::LoadError);

impl std::fmt::Display for WithoutPath {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0.problem)
    }
}

impl std::error::Error for WithoutPath {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        std::error::Error::source(&self.0)
    }
}

/// The browser window: the folder scanned, its rows, their thumbnails once made into textures.
#[derive(Resource, Default)]
pub struct DicomBrowser {
    pub shown: bool,
    folder: PathBuf,
    task: Option<Task<Result<Vec<Row>, String>>>,
    started: Option<std::time::Instant>,
    took: f64,
    rows: Vec<Row>,
    textures: Vec<Option<egui::TextureHandle>>,
    problem: Option<String>,
}

impl DicomBrowser {
    /// Scan `folder` in the background and show what it holds.
    pub fn scan(&mut self, folder: PathBuf) {
        self.shown = true;
        self.rows.clear();
        self.textures.clear();
        self.problem = None;
        self.started = Some(std::time::Instant::now());
        self.folder = folder.clone();
        self.task = Some(AsyncComputeTaskPool::get().spawn(async move { browse(&folder) }));
    }
}

fn finish_scan(mut browser: ResMut<DicomBrowser>) {
    let Some(task) = browser.task.as_mut() else {
        return;
    };
    let Some(result) = check_ready(task) else {
        return;
    };
    browser.task = None;
    browser.took = browser.started.map_or(0.0, |t| t.elapsed().as_secs_f64());
    // Counts only: the folder's name may name the patient.
    match result {
        Ok(rows) => {
            info!(
                "DICOM browser: {} series in {:.2} s",
                rows.len(),
                browser.took
            );
            browser.rows = rows;
        }
        Err(e) => browser.problem = Some(e),
    }
}

fn browser_window(
    mut contexts: EguiContexts,
    mut browser: ResMut<DicomBrowser>,
    mut loading: ResMut<Loading>,
    settings: Option<Res<Settings>>,
) {
    if !browser.shown {
        return;
    }
    let Ok(ctx) = contexts.ctx_mut() else { return };
    if browser.textures.len() != browser.rows.len() {
        let textures = browser
            .rows
            .iter()
            .enumerate()
            .map(|(n, row)| {
                let ([w, h], rgba) = row.thumbnail.as_ref()?;
                let image = egui::ColorImage::from_rgba_unmultiplied([*w, *h], rgba);
                Some(ctx.load_texture(format!("medxr-thumbnail-{n}"), image, Default::default()))
            })
            .collect();
        browser.textures = textures;
    }
    let show_phi = settings.is_some_and(|s| s.show_phi);
    let mut shown = true;
    let mut chosen = None;
    egui::Window::new("DICOM browser")
        .open(&mut shown)
        .default_width(760.0)
        .default_height(480.0)
        .anchor(egui::Align2::CENTER_CENTER, egui::Vec2::ZERO)
        .show(ctx, |ui| {
            ui.label(browser.folder.display().to_string());
            if browser.task.is_some() {
                ui.horizontal(|ui| {
                    ui.spinner();
                    ui.label("reading the headers …");
                });
            }
            if let Some(problem) = &browser.problem {
                ui.colored_label(egui::Color32::from_rgb(240, 110, 100), problem);
            }
            if browser.task.is_none() && browser.problem.is_none() {
                ui.small(format!(
                    "{} series, headers read in {:.2} s. Click Load to open a series.",
                    browser.rows.len(),
                    browser.took
                ));
            }
            egui::ScrollArea::vertical().show(ui, |ui| {
                chosen = series_table(ui, &browser.rows, &browser.textures, show_phi);
            });
        });
    if let Some(series) = chosen {
        loading.start(Source {
            path: Some(browser.folder.clone()),
            series: Some(series),
            ..Source::default()
        });
        shown = false;
    }
    browser.shown = shown;
}

/// The rows grouped by patient and study (in scan order), each series with its Load button;
/// the series id clicked, if any.
fn series_table(
    ui: &mut egui::Ui,
    rows: &[Row],
    textures: &[Option<egui::TextureHandle>],
    show_phi: bool,
) -> Option<String> {
    let mut patients: Vec<&PatientIdentity> = Vec::new();
    let mut chosen = None;
    let mut n = 0;
    while n < rows.len() {
        let patient = &rows[n].patient;
        let number = match patients.iter().position(|p| *p == patient) {
            Some(k) => k + 1,
            None => {
                patients.push(patient);
                patients.len()
            }
        };
        let study = &rows[n].study;
        let end = (n..rows.len())
            .find(|&m| rows[m].patient != *patient || rows[m].study != *study)
            .unwrap_or(rows.len());
        let who = if show_phi {
            format!("{} ({})", patient.name, patient.id)
        } else {
            format!("Patient {number}")
        };
        let when = rows[n].date.clone();
        let what = if study.description.is_empty() {
            "study".to_string()
        } else {
            study.description.clone()
        };
        ui.strong(format!("{who} · {what} · {}", readable_date(&when)));
        egui::Grid::new(("medxr-series", n))
            .striped(true)
            .num_columns(7)
            .show(ui, |ui| {
                for (row, texture) in rows[n..end].iter().zip(&textures[n..end]) {
                    match texture {
                        Some(t) => {
                            ui.image((t.id(), t.size_vec2()));
                        }
                        None => {
                            ui.label("");
                        }
                    }
                    ui.label(if row.description.is_empty() {
                        "(no description)"
                    } else {
                        &row.description
                    });
                    ui.label(&row.modality);
                    ui.label(readable_date(&row.date));
                    ui.label(match row.images {
                        1 => "1 image".to_string(),
                        n => format!("{n} images"),
                    });
                    match &row.stacks {
                        Ok(([w, h, d], mb)) => {
                            let bytes = if *mb >= 1.0 {
                                format!("{mb:.0} MB")
                            } else {
                                format!("{:.0} kB", mb * 1000.0)
                            };
                            let size = ui.label(format!("{w}x{h}x{d}, {bytes}"));
                            if !row.warnings.is_empty() {
                                size.on_hover_text(row.warnings.join("\n"));
                            }
                            if ui.button("Load").clicked() {
                                chosen = Some(row.series.clone());
                            }
                        }
                        Err(why) => {
                            ui.colored_label(egui::Color32::from_rgb(230, 190, 90), why);
                            ui.label("");
                        }
                    }
                    ui.end_row();
                }
            });
        ui.separator();
        n = end;
    }
    chosen
}

/// YYYYMMDD as YYYY-MM-DD; anything else as it is.
fn readable_date(date: &str) -> String {
    match (date.get(0..4), date.get(4..6), date.get(6..8)) {
        (Some(y), Some(m), Some(d))
            if date.len() == 8 && date.bytes().all(|b| b.is_ascii_digit()) =>
        {
            format!("{y}-{m}-{d}")
        }
        _ => date.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_browser_lists_a_real_series_with_its_grid_and_thumbnail() {
        let Some(folder) = medxr_volume::shared_data("dicom-cbct-catphan") else {
            return;
        };
        let rows = browse(&folder).unwrap();
        assert_eq!(rows.len(), 1);
        let row = &rows[0];
        assert_eq!(row.modality, "CT");
        assert_eq!(row.images, 64);
        let (size, mb) = row.stacks.clone().unwrap();
        assert_eq!(size, [512, 512, 64]);
        assert!((mb - 33.554432).abs() < 1e-6, "{mb}");
        let ([w, h], rgba) = row.thumbnail.clone().expect("a thumbnail");
        assert_eq!((w, h), (64, 64));
        // The phantom's disc is brighter than the air around it.
        let grey = |x: usize, y: usize| rgba[(y * w + x) * 4];
        assert!(
            grey(32, 32) > grey(1, 1) + 50,
            "{} {}",
            grey(32, 32),
            grey(1, 1)
        );
    }

    #[test]
    fn a_series_that_cannot_be_stacked_says_why_in_its_row() {
        let Some(folder) = medxr_volume::shared_data("malformed") else {
            return;
        };
        let rows = browse(&folder).unwrap();
        let refused: Vec<&String> = rows
            .iter()
            .filter_map(|r| r.stacks.as_ref().err())
            .collect();
        assert!(!refused.is_empty(), "{rows:?}");
        assert!(
            refused.iter().all(|why| !why.contains('/')),
            "no paths: {refused:?}"
        );
    }

    #[test]
    fn each_patients_studies_are_listed_together() {
        let Some(folder) = medxr_volume::shared_data("dicom-small-series") else {
            return;
        };
        let rows = browse(&folder).unwrap();
        assert!(rows.len() > 10, "{}", rows.len());
        let groups: Vec<(&PatientIdentity, &Study)> =
            rows.iter().map(|r| (&r.patient, &r.study)).collect();
        for (n, group) in groups.iter().enumerate() {
            if let Some(last) = groups[..n].iter().rposition(|g| g == group) {
                assert!(
                    groups[last..n].iter().all(|g| g == group),
                    "study {:?} split",
                    group.1.id
                );
            }
        }
        let refused = rows.iter().filter(|r| r.stacks.is_err()).count();
        assert!(refused >= 1, "the brain CT with a 202.5 mm gap is refused");
    }

    #[test]
    fn dates_read_as_dates() {
        assert_eq!(readable_date("20061012"), "2006-10-12");
        assert_eq!(readable_date(""), "");
        assert_eq!(readable_date("2006"), "2006");
    }
}
