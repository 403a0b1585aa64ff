//! The side panel's sections and the menu bar's menus: each desktop feature adds its own with
//! [`AddPanelSection::add_panel_section`] or [`AddPanelSection::add_menu`], a system drawing into
//! the panel's (or the bar's) `Ui`, and the layout runs them in order of their place. Taking a
//! feature's plugin out takes its section and its menu out.

use bevy::ecs::system::SystemId;
use bevy::prelude::*;
use bevy_egui::egui;
use std::marker::PhantomData;

/// A section or a menu: a system given a `Ui` to draw into.
pub type SectionSystem = SystemId<InMut<'static, egui::Ui>>;

/// Where the core sections sit; a feature's section goes between them.
pub mod place {
    pub const LOADED: u32 = 0;
    pub const VIEW: u32 = 10;
    pub const RENDERING: u32 = 20;
    pub const SURFACES: u32 = 30;
    pub const SEGMENTATION: u32 = 40;
    pub const SLICES: u32 = 50;
    pub const WINDOW_LEVEL: u32 = 60;
    pub const FRAME_TIME: u32 = 100;
}

/// Systems drawn in order of their place, in the side panel or in the menu bar.
#[derive(Resource)]
pub struct Slots<Where> {
    systems: Vec<(u32, SectionSystem)>,
    at: PhantomData<fn() -> Where>,
}

impl<Where> Default for Slots<Where> {
    fn default() -> Self {
        Self {
            systems: Vec::new(),
            at: PhantomData,
        }
    }
}

impl<Where> Slots<Where> {
    pub fn in_order(&self) -> Vec<SectionSystem> {
        self.systems.iter().map(|&(_, id)| id).collect()
    }
}

/// The side panel's sections.
pub struct Panel;
/// The menu bar's menus (File, View, ...).
pub struct Menus;

pub type PanelSections = Slots<Panel>;
pub type MenuBar = Slots<Menus>;

pub trait AddPanelSection {
    /// Draw `section` in the side panel at `place` (see [`place`]).
    fn add_panel_section<M>(
        &mut self,
        place: u32,
        section: impl IntoSystem<InMut<'static, egui::Ui>, (), M> + 'static,
    ) -> &mut Self;

    /// Draw `menu` (a system calling `ui.menu_button`) in the menu bar at `place`, left to right.
    fn add_menu<M>(
        &mut self,
        place: u32,
        menu: impl IntoSystem<InMut<'static, egui::Ui>, (), M> + 'static,
    ) -> &mut Self;
}

fn add_slot<Where: 'static, M>(
    app: &mut App,
    place: u32,
    system: impl IntoSystem<InMut<'static, egui::Ui>, (), M> + 'static,
) {
    let id = app.world_mut().register_system(system);
    let mut slots = app.world_mut().get_resource_or_init::<Slots<Where>>();
    slots.systems.push((place, id));
    // Stable: slots at one place keep the order they were added in.
    slots.systems.sort_by_key(|&(place, _)| place);
}

impl AddPanelSection for App {
    fn add_panel_section<M>(
        &mut self,
        place: u32,
        section: impl IntoSystem<InMut<'static, egui::Ui>, (), M> + 'static,
    ) -> &mut Self {
        add_slot::<Panel, M>(self, place, section);
        self
    }

    fn add_menu<M>(
        &mut self,
        place: u32,
        menu: impl IntoSystem<InMut<'static, egui::Ui>, (), M> + 'static,
    ) -> &mut Self {
        add_slot::<Menus, M>(self, place, menu);
        self
    }
}
