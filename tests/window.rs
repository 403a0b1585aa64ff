//! The real desktop window, as a person sees it: the viewer on the embedded phantom on a private
//! X server (Xvfb) with a window manager (openbox), read back with `xwd`. Each check names the
//! screenshot it looked at (kept on failure) and what was wrong.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// egui's panel fill in its dark theme, and the 3D view's clear colour (sRGB).
const PANEL: [u8; 3] = [27, 27, 27];
const BACKGROUND_3D: [u8; 3] = [18, 20, 26];

/// An X server, its window manager and the viewer; all stopped when dropped.
struct Desktop {
    display: String,
    processes: Vec<Child>,
}

impl Drop for Desktop {
    fn drop(&mut self) {
        for child in self.processes.iter_mut().rev() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

fn installed(program: &str, package: &str) -> bool {
    let found = Command::new("sh")
        .args(["-c", &format!("command -v {program}")])
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !found {
        assert!(
            std::env::var_os("CI").is_none(),
            "{program} is missing, and CI is set: scripts/test.sh installs {package}"
        );
        println!("skipped: {program} is not installed (Debian package {package})");
    }
    found
}

/// The viewer on a `width`x`height` screen with openbox, or `None` (saying why) where the
/// programs are missing.
fn desktop(width: u32, height: u32, env: &[(&str, &str)]) -> Option<Desktop> {
    use std::io::BufRead;
    let tools = [
        ("Xvfb", "xvfb"),
        ("openbox", "openbox"),
        ("xdotool", "xdotool"),
        ("xwd", "x11-apps"),
    ];
    if !tools
        .iter()
        .all(|(program, package)| installed(program, package))
    {
        return None;
    }
    let mut xvfb = Command::new("Xvfb")
        .args(["-displayfd", "1", "-screen", "0"])
        .arg(format!("{width}x{height}x24"))
        .args(["-nolisten", "tcp"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("start Xvfb");
    let mut number = String::new();
    std::io::BufReader::new(xvfb.stdout.take().unwrap())
        .read_line(&mut number)
        .unwrap();
    let display = format!(":{}", number.trim());
    let mut desktop = Desktop {
        display: display.clone(),
        processes: vec![xvfb],
    };
    desktop.processes.push(
        Command::new("openbox")
            .env("DISPLAY", &display)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start openbox"),
    );
    std::thread::sleep(Duration::from_millis(500));
    let runtime = std::env::temp_dir().join(format!("medxr-window-xdg-{}", number.trim()));
    // A display number is used again by later runs: the settings an earlier run saved go.
    let _ = std::fs::remove_dir_all(runtime.join("config"));
    std::fs::create_dir_all(&runtime).unwrap();
    let mut viewer = Command::new(env!("CARGO_BIN_EXE_medxr"));
    viewer
        .env("DISPLAY", &display)
        .env("XDG_RUNTIME_DIR", &runtime)
        // Settings go to the test's folder, never the user's, and start from the defaults.
        .env("XDG_CONFIG_HOME", runtime.join("config"))
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    for (key, value) in env {
        viewer.env(key, value);
    }
    desktop
        .processes
        .push(viewer.spawn().expect("start the viewer"));
    Some(desktop)
}

/// An RGB screenshot of one window, top row first.
struct Shot {
    width: usize,
    height: usize,
    rgb: Vec<u8>,
}

impl Shot {
    fn at(&self, x: usize, y: usize) -> [u8; 3] {
        let n = 3 * (y * self.width + x);
        [self.rgb[n], self.rgb[n + 1], self.rgb[n + 2]]
    }

    fn share(
        &self,
        xs: std::ops::Range<usize>,
        ys: std::ops::Range<usize>,
        colour: [u8; 3],
    ) -> f64 {
        let total = xs.len() * ys.len();
        let hits = ys
            .flat_map(|y| xs.clone().map(move |x| (x, y)))
            .filter(|&(x, y)| self.at(x, y) == colour)
            .count();
        hits as f64 / total.max(1) as f64
    }

    fn write_png(&self, path: &Path) {
        let file = std::fs::File::create(path).unwrap();
        let mut encoder = png::Encoder::new(file, self.width as u32, self.height as u32);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder
            .write_header()
            .unwrap()
            .write_image_data(&self.rgb)
            .unwrap();
    }
}

/// An `xwd` dump (ZPixmap, 32 bits a pixel, the masks it names) as RGB.
fn parse_xwd(bytes: &[u8]) -> Option<Shot> {
    let field = |n: usize| {
        bytes
            .get(4 * n..4 * n + 4)
            .map(|b| u32::from_be_bytes([b[0], b[1], b[2], b[3]]) as usize)
    };
    let (header, format, width, height) = (field(0)?, field(2)?, field(4)?, field(5)?);
    let (byte_order, bits, line) = (field(7)?, field(11)?, field(12)?);
    let masks = [field(14)?, field(15)?, field(16)?];
    let colours = field(19)?;
    if format != 2 || bits != 32 {
        return None;
    }
    let pixels = bytes.get(header + 12 * colours..)?;
    let mut rgb = Vec::with_capacity(3 * width * height);
    for y in 0..height {
        for x in 0..width {
            let b = pixels.get(y * line + 4 * x..y * line + 4 * x + 4)?;
            let word = if byte_order == 0 {
                u32::from_le_bytes([b[0], b[1], b[2], b[3]])
            } else {
                u32::from_be_bytes([b[0], b[1], b[2], b[3]])
            } as usize;
            for mask in masks {
                rgb.push(((word & mask) >> mask.trailing_zeros()) as u8);
            }
        }
    }
    Some(Shot { width, height, rgb })
}

/// The X window id of the viewer's window, once it is shown.
fn window_id(desktop: &Desktop) -> Option<String> {
    let search = Command::new("xdotool")
        .args(["search", "--onlyvisible", "--name", "^medxr$"])
        .env("DISPLAY", &desktop.display)
        .output()
        .ok()?;
    let id = String::from_utf8_lossy(&search.stdout)
        .lines()
        .next()?
        .to_string();
    Some(id)
}

/// `xdotool` with `args` on the desktop (the window id where an argument is "ID").
fn xdotool(desktop: &Desktop, args: &[&str]) {
    let id = window_id(desktop).expect("the viewer's window");
    let args: Vec<&str> = args
        .iter()
        .map(|a| if *a == "ID" { id.as_str() } else { a })
        .collect();
    let status = Command::new("xdotool")
        .args(&args)
        .env("DISPLAY", &desktop.display)
        .status()
        .expect("xdotool");
    assert!(status.success(), "xdotool {args:?} failed");
}

/// A left click at (`x`, `y`) of the viewer's window, and time for the viewer to redraw.
fn click_at(desktop: &Desktop, x: usize, y: usize) {
    let (x, y) = (x.to_string(), y.to_string());
    xdotool(desktop, &["mousemove", "--window", "ID", &x, &y]);
    // As a hand does: the pointer rests over the spot for a few frames before the press.
    std::thread::sleep(Duration::from_millis(700));
    xdotool(desktop, &["click", "1"]);
    std::thread::sleep(Duration::from_secs(3));
}

/// The viewer's window once it has drawn its panel and 3D view and stopped changing size,
/// saved as `name.png` in the test's folder.
fn settled_shot(desktop: &Desktop, name: &str) -> (Shot, PathBuf) {
    let dir = std::env::temp_dir().join(format!("medxr-window-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.png"));
    let capture = || -> Option<Shot> {
        let id = window_id(desktop)?;
        let dump = Command::new("xwd")
            .args(["-silent", "-id", &id])
            .env("DISPLAY", &desktop.display)
            .output()
            .ok()?;
        parse_xwd(&dump.stdout)
    };
    let start = Instant::now();
    let mut last: Option<Shot> = None;
    let mut steady = 0;
    while start.elapsed() < Duration::from_secs(120) {
        std::thread::sleep(Duration::from_secs(1));
        let Some(shot) = capture() else { continue };
        let drawn = shot.share(0..shot.width, 0..shot.height, PANEL) > 0.05
            && shot.share(0..shot.width, 0..shot.height, BACKGROUND_3D) > 0.05;
        let same_size = last
            .as_ref()
            .is_some_and(|l| (l.width, l.height) == (shot.width, shot.height));
        steady = if drawn && same_size { steady + 1 } else { 0 };
        last = Some(shot);
        // A few identical-size frames: the window has its final size and the layout has run.
        if steady >= 3 {
            break;
        }
    }
    let shot = last.unwrap_or_else(|| panic!("{name}: the viewer's window never appeared"));
    shot.write_png(&path);
    (shot, path)
}

/// The layout checks of a settled window: the menu bar along the top with its File menu, the
/// panel from the left edge with its first line in the window, the 3D view filling the rest
/// above the 2D row, the 2D views on screen.
fn check_layout(shot: &Shot, path: &Path, scale: usize) -> Layout {
    let fail = |what: String| -> ! { panic!("{}: {what}", path.display()) };
    let (w, h) = (shot.width, shot.height);
    // The menu bar spans the top; the 3D view begins under it at the window's right edge.
    let top = (0..h / 4)
        .find(|&y| shot.at(w - 4 * scale, y) == BACKGROUND_3D)
        .unwrap_or_else(|| fail("no 3D view under the menu bar".into()));
    if !(14 * scale..=40 * scale).contains(&top) {
        fail(format!("the menu bar is {top} px tall"));
    }
    if !(0..top).any(|y| (0..60 * scale).any(|x| shot.at(x, y).iter().all(|&c| c > 120))) {
        fail("the menu bar has no File menu at its left".into());
    }
    let upper = top..h * 2 / 5;
    if shot.share(0..3, h / 4..h * 3 / 4, PANEL) < 0.9 {
        fail("the side panel's background does not begin at the window's left edge".into());
    }
    // The panel ends where the columns of the window's upper part stop being panel-coloured.
    let panel_right = (0..w)
        .find(|&x| shot.share(x..x + 1, upper.clone(), PANEL) < 0.1)
        .unwrap_or_else(|| fail("no 3D view right of the side panel".into()));
    if panel_right < 150 * scale || panel_right > w / 2 {
        fail(format!("the side panel is {panel_right} px wide"));
    }
    let bright = |x: usize, y: usize| shot.at(x, y).iter().all(|&c| c > 120);
    if !(top + 4 * scale..top + 30 * scale).any(|y| (0..panel_right).any(|x| bright(x, y))) {
        fail("the side panel's first line (its heading) is not inside the window".into());
    }
    let row_top = row_top(shot, panel_right, scale)
        .unwrap_or_else(|| fail("no row of 2D views under the 3D view".into()));
    if row_top < h / 3 || row_top > h * 9 / 10 {
        fail(format!("the 3D view ends at row {row_top} of {h}"));
    }
    let inset = 4 * scale;
    for (x, y) in [
        (panel_right + inset, top + inset),
        (panel_right + inset, row_top - inset),
        (w - inset, row_top - inset),
    ] {
        if shot.at(x, y) != BACKGROUND_3D {
            fail(format!(
                "the 3D view does not reach ({x}, {y}) of the rectangle right of the panel and above the 2D row ({:?} there)",
                shot.at(x, y)
            ));
        }
    }
    let centre = ((panel_right + w) / 2, row_top / 2);
    let volume = shot.share(
        centre.0 - 20..centre.0 + 20,
        centre.1 - 20..centre.1 + 20,
        BACKGROUND_3D,
    );
    if volume > 0.5 {
        fail(format!(
            "the volume is not drawn at the 3D view's centre {centre:?}"
        ));
    }
    // The three slice images (black outside the body) each show in a third of the row.
    let third = (w - panel_right) / 3;
    for n in 0..3 {
        let xs = panel_right + n * third..panel_right + (n + 1) * third;
        if shot.share(xs, row_top..h, [0, 0, 0]) < 0.02 {
            fail(format!("2D view {} is not on screen", n + 1));
        }
    }
    Layout {
        panel_right,
        row_top,
        third,
    }
}

/// Where the 2D row starts: the first row right of the panel that is mostly panel-coloured.
fn row_top(shot: &Shot, panel_right: usize, scale: usize) -> Option<usize> {
    (40 * scale..shot.height)
        .find(|&y| shot.share(panel_right + 1..shot.width, y..y + 1, PANEL) > 0.6)
}

/// Where the layout check found the parts of the window.
struct Layout {
    panel_right: usize,
    row_top: usize,
    /// The width of each 2D view's share of the row.
    third: usize,
}

/// How much of a region differs between two shots of one size.
fn changed(a: &Shot, b: &Shot, xs: std::ops::Range<usize>, ys: std::ops::Range<usize>) -> f64 {
    let total = xs.len() * ys.len();
    let differ = ys
        .flat_map(|y| xs.clone().map(move |x| (x, y)))
        .filter(|&(x, y)| a.at(x, y) != b.at(x, y))
        .count();
    differ as f64 / total.max(1) as f64
}

fn laid_out_correctly(width: u32, height: u32, env: &[(&str, &str)], scale: usize, name: &str) {
    let Some(desktop) = desktop(width, height, env) else {
        return;
    };
    let (shot, path) = settled_shot(&desktop, name);
    if shot.width > width as usize || shot.height > height as usize {
        panic!(
            "{}: the window ({}x{}) is larger than the {width}x{height} screen",
            path.display(),
            shot.width,
            shot.height
        );
    }
    check_layout(&shot, &path, scale);
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn the_viewer_is_laid_out_on_a_laptop_screen() {
    laid_out_correctly(1366, 768, &[], 1, "laptop-1366x768");
}

#[test]
fn the_viewer_is_laid_out_on_a_desktop_screen() {
    laid_out_correctly(1920, 1080, &[], 1, "desktop-1920x1080");
}

#[test]
fn the_viewer_is_laid_out_at_twice_the_scale() {
    laid_out_correctly(
        1920,
        1080,
        &[("WINIT_X11_SCALE_FACTOR", "2")],
        2,
        "scale-2-1920x1080",
    );
}

/// egui's fill of a selected button (the rendering mode on show).
const SELECTED: [u8; 3] = [0, 92, 128];

/// Driven input on the real window: clicking MIP changes the 3D view, a click in the axial view
/// moves the crosshair (the sagittal view changes), and F11 goes full screen and back, laid out
/// right each time.
#[test]
fn mip_a_click_in_the_axial_view_and_f11_work_in_the_real_window() {
    let Some(desktop) = desktop(1366, 768, &[]) else {
        return;
    };
    let (start, path) = settled_shot(&desktop, "driven-start");
    let layout = check_layout(&start, &path, 1);
    let (w, h) = (start.width, start.height);
    // The first selected button down the panel is the rendering mode, dvr; mip is right of it.
    let (dvr_y, dvr_right) = (0..h)
        .find_map(|y| {
            let run: Vec<usize> = (0..layout.panel_right)
                .filter(|&x| start.at(x, y) == SELECTED)
                .collect();
            (run.len() >= 10).then(|| (y, *run.last().expect("a run")))
        })
        .unwrap_or_else(|| {
            panic!(
                "{}: no selected rendering mode in the panel",
                path.display()
            )
        });
    let (x, y) = (dvr_right + 20, dvr_y + 6);
    click_at(&desktop, x, y);
    let (before, mip_path) = settled_shot(&desktop, "driven-mip");
    let view_3d = layout.panel_right + 8..w - 8;
    let redrawn = changed(&start, &before, view_3d, 60..layout.row_top - 8);
    if redrawn < 0.02 {
        panic!(
            "{}: clicking mip at ({x}, {y}) left the 3D view as it was ({redrawn:.4} of it changed)",
            mip_path.display()
        );
    }
    // Right of the axial image's centre: the sagittal plane moves to the patient's left. Aimed
    // at the 2D row as it is drawn now: switching to MIP lays it out again, lower.
    let row_top = row_top(&before, layout.panel_right, 1)
        .unwrap_or_else(|| panic!("{}: no row of 2D views", mip_path.display()));
    let row_middle = (row_top + h) / 2;
    let axial = layout.panel_right + layout.third / 2;
    let (x, y) = (axial + layout.third / 8, row_middle);
    click_at(&desktop, x, y);
    let (after, after_path) = settled_shot(&desktop, "driven-clicked");
    let sagittal = layout.panel_right + 2 * layout.third..w;
    let moved = changed(&before, &after, sagittal, row_top..h);
    if moved < 0.01 {
        panic!(
            "{}: a click in the axial view left the sagittal view as it was ({:.4} of it changed)",
            after_path.display(),
            moved
        );
    }
    xdotool(&desktop, &["windowactivate", "--sync", "ID"]);
    xdotool(&desktop, &["key", "--window", "ID", "F11"]);
    std::thread::sleep(Duration::from_secs(2));
    let (full, full_path) = settled_shot(&desktop, "driven-full-screen");
    if (full.width, full.height) != (1366, 768) {
        panic!(
            "{}: F11 gave a {}x{} window on the 1366x768 screen",
            full_path.display(),
            full.width,
            full.height
        );
    }
    check_layout(&full, &full_path, 1);
    xdotool(&desktop, &["key", "--window", "ID", "F11"]);
    std::thread::sleep(Duration::from_secs(2));
    let (back, back_path) = settled_shot(&desktop, "driven-windowed");
    if (back.width, back.height) != (w, h) {
        panic!(
            "{}: F11 again gave {}x{}, not the {w}x{h} window it was",
            back_path.display(),
            back.width,
            back.height
        );
    }
    check_layout(&back, &back_path, 1);
    for p in [path, mip_path, after_path, full_path, back_path] {
        std::fs::remove_file(p).unwrap();
    }
}
