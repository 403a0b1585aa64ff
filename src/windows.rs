//! Where the viewer's floating windows start: the collapsed ones stacked at the window's right
//! edge, the open-by-default ones in columns left of the stack, re-docked when the window's size
//! changes.

use bevy_egui::egui;

/// A floating window where it hides no control at start: stacked down the window's right edge,
/// over the 3D view, clear of the side panel. egui remembers where the user moves it.
pub fn floating_window(
    ctx: &egui::Context,
    title: &'static str,
    slot: u8,
) -> egui::Window<'static> {
    let right = ctx.viewport_rect().right() - 10.0;
    let top = top(ctx) + 10.0;
    docked(ctx, title, egui::pos2(right, top + 34.0 * f32::from(slot)))
}

fn top_id() -> egui::Id {
    egui::Id::new("medxr-windows-top")
}

/// Floating windows start below `y` (the menu bar's bottom), so they cover none of its menus.
pub fn set_top(ctx: &egui::Context, y: f32) {
    ctx.data_mut(|d| d.insert_temp(top_id(), y));
}

fn top(ctx: &egui::Context) -> f32 {
    ctx.data(|d| d.get_temp(top_id())).unwrap_or(0.0)
}

/// Width kept at the window's right edge for the stack of collapsed floating windows, and the
/// width of each column an open-by-default window gets to the left of it (two columns and the
/// stack fit beside the side panel on a 1366x768 laptop).
const STACK_WIDTH: f32 = 135.0;
const COLUMN_WIDTH: f32 = 350.0;

/// A floating window that opens expanded: in its own column left of the collapsed stack (column 0
/// next to the stack), so it covers neither the stack nor another open window.
pub fn column_window(
    ctx: &egui::Context,
    title: &'static str,
    column: u8,
) -> egui::Window<'static> {
    let right = ctx.viewport_rect().right() - 10.0 - STACK_WIDTH - COLUMN_WIDTH * f32::from(column);
    docked(ctx, title, egui::pos2(right, top(ctx) + 10.0))
}

/// A window whose top-right corner starts at `corner`, and goes back there whenever the viewport's
/// size changes (the first frames run before the window is fitted to its monitor, and a resized
/// window should keep its panels at its edge); in between the user may move it.
fn docked(ctx: &egui::Context, title: &'static str, corner: egui::Pos2) -> egui::Window<'static> {
    let size = ctx.viewport_rect().size();
    let frame = ctx.cumulative_frame_nr();
    let id = egui::Id::new(("medxr-docked", title));
    // Kept for a few frames after the change: egui may lay a frame out more than once.
    let moved = ctx.data_mut(|d| {
        let (last, since) = d
            .get_temp::<(egui::Vec2, u64)>(id)
            .unwrap_or((egui::Vec2::ZERO, 0));
        let since = if last == size { since } else { frame };
        d.insert_temp(id, (size, since));
        frame - since < 3
    });
    let window = egui::Window::new(title).pivot(egui::Align2::RIGHT_TOP);
    if moved {
        // Not draggable for those frames: egui 0.36 restores a title-bar-draggable window's
        // stored position over `current_pos`.
        window
            .drag_area(egui::containers::WindowDrag::Off)
            .current_pos(corner)
    } else {
        window.default_pos(corner)
    }
}

/// A top-level egui `Ui` over the whole viewport, for panels drawn into it.
pub fn root_ui(ctx: &egui::Context, id: &'static str) -> egui::Ui {
    egui::Ui::new(
        ctx.clone(),
        id.into(),
        egui::UiBuilder::new()
            .layer_id(egui::LayerId::background())
            .max_rect(ctx.viewport_rect()),
    )
}
