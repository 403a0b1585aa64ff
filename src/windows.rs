//! Where the viewer's floating windows start: the collapsed ones stacked at the 3D view's right
//! edge, the open-by-default ones in columns left of the stack, re-docked when the area they
//! dock in changes (the window's size, the layout).

use bevy_egui::egui;

/// A floating window where it hides no control at start: stacked down the window's right edge,
/// over the 3D view, clear of the side panel. egui remembers where the user moves it.
pub fn floating_window(
    ctx: &egui::Context,
    title: &'static str,
    slot: u8,
) -> egui::Window<'static> {
    let area = area(ctx);
    let corner = egui::pos2(area.right() - 10.0, area.top() + 10.0);
    docked(ctx, title, corner + egui::vec2(0.0, 34.0 * f32::from(slot)))
}

fn area_id() -> egui::Id {
    egui::Id::new("medxr-windows-area")
}

/// Floating windows dock in `area` (the 3D view's part of the window, under the menu bar and
/// clear of the 2D views), so they cover neither menus nor images.
pub fn set_area(ctx: &egui::Context, area: egui::Rect) {
    ctx.data_mut(|d| d.insert_temp(area_id(), area));
}

fn area(ctx: &egui::Context) -> egui::Rect {
    ctx.data(|d| d.get_temp(area_id()))
        .unwrap_or_else(|| ctx.viewport_rect())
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
    let area = area(ctx);
    let right = area.right() - 10.0 - STACK_WIDTH - COLUMN_WIDTH * f32::from(column);
    docked(ctx, title, egui::pos2(right, area.top() + 10.0))
}

/// A window whose top-right corner starts at `corner`, and goes back there whenever the area it
/// docks in changes (the first frames run before the window is fitted to its monitor, a resized
/// window should keep its panels at its edge, and a new layout moves the 3D view); in between
/// the user may move it.
fn docked(ctx: &egui::Context, title: &'static str, corner: egui::Pos2) -> egui::Window<'static> {
    let area = area(ctx);
    let frame = ctx.cumulative_frame_nr();
    let id = egui::Id::new(("medxr-docked", title));
    // Kept for a few frames after the change: egui may lay a frame out more than once.
    let moved = ctx.data_mut(|d| {
        let (last, since) = d
            .get_temp::<(egui::Rect, u64)>(id)
            .unwrap_or((egui::Rect::NOTHING, 0));
        let since = if last == area { since } else { frame };
        d.insert_temp(id, (area, since));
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
